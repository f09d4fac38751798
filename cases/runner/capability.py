"""What a solver's model can run, asked before any worker starts (issue 24 item 10).

A valid case may still hold something a solver's model cannot represent (an MPM run of a bodies
case with a panel: ``mpm/bodies.py`` ``plan`` refuses it, naming the body). The worker would find
out only after it started, and die with a traceback; here the front ends ask the solver first.

The hook: a solver's package registers a *capability check* under the entry-point group
``granbench.solver_checks`` (``pyproject.toml``; read like the solver registry
:mod:`granbench.cases.runner.solvers`: the installed entry points, else the repository's pyproject.toml)::

    [project.entry-points."granbench.solver_checks"]
    mpm = "granbench.mpm.capability:check"

``check(case)`` returns None when the model can run the validated :class:`granbench.cases.schema.Case`, and
raises ValueError naming what it cannot run (``bodies[1] 'shelf': …``) otherwise. It must be
pure Python of the contract (no compiled kernels, no Taichi, nothing started): it is called at
validation time, in the front end's process. A solver that registers none can run every valid
case. The test seam ``$GRANBENCH_SOLVER_MODULE_<SOLVER>`` does not change the check: the check
describes the registered solver's model.

This module lives in the runner, beside the solver registry it reads: it imports the check module
that an entry point names at run time (as the worker imports the solver module), never dem/ or
mpm/ by name, so the runner and everything above it (the command line, the Python API) may ask.
"""

from __future__ import annotations

import functools
import importlib
import tomllib
from importlib import metadata

from granbench.cases.runner.solvers import ROOT

GROUP = "granbench.solver_checks"


@functools.lru_cache(maxsize=1)
def registered_checks() -> dict[str, str]:
    """{solver name: "module:function"} of the capability checks (the installed distribution's
    entry points of :data:`GROUP`, else the repository's pyproject.toml)."""
    found = {ep.name: ep.value for ep in metadata.entry_points(group=GROUP)}
    if not found:
        py = ROOT / "pyproject.toml"
        if py.is_file():
            found = dict(tomllib.loads(py.read_text()).get("project", {}).get("entry-points", {}).get(GROUP, {}))
    return dict(sorted(found.items()))


def solver_refusal(solver: str, case) -> str | None:
    """Why ``solver``'s model cannot run ``case`` (the message of its capability check), or None."""
    spec = registered_checks().get(solver)
    if not spec:
        return None
    module, _, name = spec.partition(":")
    check = getattr(importlib.import_module(module), name or "check")
    try:
        check(case)
    except ValueError as e:
        return (f"{case.source}: {e} (leave {solver} out of run.solvers, saying why in run.solver_notes, or run "
                f"another solver)")
    return None


def unrunnable(targets) -> list[str]:
    """The refusals (:func:`solver_refusal`) of ``targets``, each once, in order: what every front end
    that runs targets (run, report, sweep, the Python API) says and exits 2 on before any worker starts."""
    return list(dict.fromkeys(why for t in targets if (why := solver_refusal(t.solver, t.case))))
