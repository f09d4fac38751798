"""The descriptor of a third solver, "fake" (tests/unit/test_third_solver.py registers it through an
entry point it makes in a temporary folder): the toy model of :mod:`tests.fakes.fake_solver` under
its own name, numerics block, label, colours and ensemble, to show that a solver added outside the
production packages runs through run, status, report, sweep and baseline unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from granbench.cases.schema import spec
from granbench.cases.solvers import SolverDescriptor


@dataclass(frozen=True, kw_only=True)
class FakeNumerics:
    """The toy's numerics (it steps at $GRANBENCH_FAKE_DT; these keys exist to be validated and hashed)."""

    points: int = spec("1", "point masses of the toy", default=32, ge=1, le=10_000)
    threads: int = spec("1", "unused by the toy; an execution key every numerics block declares", default=0, ge=0)
    max_memory_GB: Optional[float] = spec("GB", "memory a run may need", default=None, gt=0)
    max_steps: Optional[float] = spec("1", "time steps a run may take", default=None, ge=1)
    max_hours: Optional[float] = spec("h", "wall hours a run may take", default=None, gt=0)


SEEDS = (2, 3)


def ensemble(case, n):
    return [(f"seed {s}", (f"run.seed={s}",)) for s in SEEDS[:n - 1]]


def variations(case):
    return [(f"run.seed={s}",) for s in SEEDS]


def describe_model(r):
    return f"the fake toy: sliding point masses, channel {r.channel_width_m:g} m wide"


DESCRIPTOR = SolverDescriptor(
    name="fake", label="FAKE", kind="discrete", method="a toy of sliding point masses (tests)",
    module="tests.fakes.fake_solver", numerics=FakeNumerics, reads=("contact",), families=("chute",), order=50,
    color="tab:green", variant_colors=("lime",), marker="^", linestyle=":",
    steps=lambda case: {"dt": 2e-3, "dt_reason": "fake: fixed", "run": case.run.end_time_s / 2e-3,
                        "preparation": 0.0, "total": case.run.end_time_s / 2e-3, "what": "the run",
                        "key": None, "value": None},
    step_cost=lambda case: (1e-5, "the toy"),
    ensemble=ensemble, nominal_label=lambda case: f"seed {case.run.seed} (nominal)", variations=variations,
    describe_model=describe_model, describe_resolution=lambda r: "32 points")
