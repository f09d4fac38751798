"""What a solver's model can run, asked before any worker starts (issue 24 item 10).

A valid case may still hold something a solver's model cannot represent (an MPM run of a bodies
case with a panel: ``mpm/bodies.py`` ``plan`` refuses it, naming the body). The worker would find
out only after it started, and die with a traceback; here the front ends ask the solver first.

The check is the solver's descriptor's ``check`` (:mod:`granbench.cases.solvers`): ``check(case)``
returns None when the model can run the validated :class:`granbench.cases.schema.Case`, and raises
ValueError naming what it cannot run (``bodies[1] 'shelf': …``) otherwise. It is pure Python of the
contract (no compiled kernels, no Taichi, nothing started): it is called at validation time, in the
front end's process. A solver without one can run every valid case of the families it runs. The
test seam ``$GRANBENCH_SOLVER_MODULE_<SOLVER>`` does not change the check: the check describes the
registered solver's model.
"""

from __future__ import annotations

from granbench.cases import solvers


def solver_refusal(solver: str, case) -> str | None:
    """Why ``solver``'s model cannot run ``case`` (the message of its capability check), or None."""
    check = solvers.descriptor(solver).check
    if check is None:
        return None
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
