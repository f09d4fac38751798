"""Which module implements each solver: the runner knows no solver by name.

The registry is the contract's (:mod:`granbench.cases.solvers`: each solver package's descriptor,
entry points ``granbench.solvers``); the descriptor names the model module
(``make_model(case, log) -> model``, the protocol of :mod:`granbench.cases.driver`). The runner never
imports that module itself: a worker process does.

Test seam: ``$GRANBENCH_SOLVER_MODULE_DEM`` (``_MPM``, …) names another module for
that solver (the runner tests use ``tests.fakes.fake_solver``).
"""

from __future__ import annotations

import os

from granbench.cases import solvers as registry
from granbench.cases.solvers import GROUP, ROOT  # noqa: F401  (re-exported: the registry's group and checkout)

SOLVER_MODULE_ENV = "GRANBENCH_SOLVER_MODULE_{}"


def registered() -> dict[str, str]:
    """{solver name: its model module}, from the registered descriptors."""
    return {n: d.module for n, d in registry.descriptors().items()}


def solver_names() -> tuple[str, ...]:
    return registry.names()


def solver_module_name(solver: str) -> str:
    """The module a worker imports for ``solver`` (the registry's, unless overridden by env)."""
    env = os.environ.get(SOLVER_MODULE_ENV.format(solver.upper()))
    if env:
        return env
    return registry.descriptor(solver).module
