"""Which solvers exist and which module implements each: the runner knows no solver by name.

A solver registers itself in ``pyproject.toml`` under the entry-point group
``granbench.solvers`` (``dem = "granbench.dem.solver"``); the module exposes
``make_model(case, log) -> model`` (the protocol of :mod:`cases.driver`). The
runner reads the registry without importing the solver (a worker process does
the import), so the runner package never imports dem/ or mpm/.

Test seam: ``$GRANBENCH_SOLVER_MODULE_DEM`` (``_MPM``, …) names another module for
that solver (the runner tests use ``tests.fakes.fake_solver``).
"""

from __future__ import annotations

import functools
import os
import tomllib
from importlib import metadata
from pathlib import Path

GROUP = "granbench.solvers"
SOLVER_MODULE_ENV = "GRANBENCH_SOLVER_MODULE_{}"
ROOT = Path(__file__).resolve().parents[2]


@functools.lru_cache(maxsize=1)
def registered() -> dict[str, str]:
    """{solver name: module} from the installed distribution's entry points, else from
    the repository's pyproject.toml (a checkout used through PYTHONPATH only)."""
    found = {ep.name: ep.value.split(":")[0] for ep in metadata.entry_points(group=GROUP)}
    if not found:
        py = ROOT / "pyproject.toml"
        if py.is_file():
            data = tomllib.loads(py.read_text())
            found = dict(data.get("project", {}).get("entry-points", {}).get(GROUP, {}))
            found = {k: v.split(":")[0] for k, v in found.items()}
    return dict(sorted(found.items()))


def solver_names() -> tuple[str, ...]:
    return tuple(registered())


def solver_module_name(solver: str) -> str:
    """The module a worker imports for ``solver`` (the registry's, unless overridden by env)."""
    env = os.environ.get(SOLVER_MODULE_ENV.format(solver.upper()))
    if env:
        return env
    try:
        return registered()[solver]
    except KeyError:
        raise ValueError(f"unknown solver {solver!r}; registered: {', '.join(registered()) or 'none'} "
                         f"(entry points {GROUP!r} in pyproject.toml)") from None
