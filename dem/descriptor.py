"""The DEM solver as the rest of granbench sees it: its descriptor (:mod:`granbench.cases.solvers`),
registered under the entry point ``granbench.solvers`` (pyproject.toml).

Pure Python over the contract (no numba kernels are compiled by importing it): its numerics block,
what a case that lists DEM must satisfy, its estimates (:mod:`granbench.dem.estimates`), how an
ensemble varies it, and how a report describes its model.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from granbench.cases import derived
from granbench.cases.schema import spec
from granbench.cases.solvers import SolverDescriptor
from granbench.dem import estimates

SEEDS = tuple(range(2, 13))
"""A baseline's and an ensemble's packing seeds besides the nominal one (n = 12 with it)."""
DT_FACTORS = (0.8, 0.85, 0.9, 0.95, 1.05, 1.1, 1.15, 1.2)
"""A lattice sample does not depend on the seed: its ensemble varies dt_safety × these instead (n = 9):
the flows are chaotic, so a different step gives a different trajectory of the same physics."""


@dataclass(frozen=True, kw_only=True)
class DemNumerics:
    """DEM numerics: change accuracy and cost, not the physics."""

    dt_safety: float = spec("1", "dt = dt_safety × the smallest damped contact duration (0.1: about YADE/LIGGGHTS practice, "
                            "0.1 of the undamped one; docs/DECISIONS.md)", default=0.1, gt=0, le=0.2)
    dt_s: Optional[float] = spec("s", "explicit time step (refused above the stability bound)", default=None, gt=0)
    skin_fraction: float = spec("1", "Verlet skin as a fraction of d_max", default=0.2, gt=0, le=2)
    threads: int = spec("1", "numba threads (0 = all cores); not part of the result key (results are bitwise "
                        "the same for any thread count)", default=0, ge=0, le=1024)
    max_overlap_fraction: float = spec("1", "run stops if an overlap exceeds this fraction of the smaller diameter",
                                       default=0.2, gt=0, lt=1)
    max_speed_m_s: float = spec("m/s", "run stops if a grain moves faster than this", default=100.0, gt=0)
    max_memory_GB: Optional[float] = spec(
        "GB", "memory a DEM run may need (estimate: granbench show); none = half the machine's memory; "
        "granbench run --max-memory overrides it; not part of the result key", default=None, gt=0)
    max_steps: Optional[float] = spec(
        "1", "time steps a DEM run may take, settling included (estimate: granbench show); none = 1e8 "
        "(cases.limits); not part of the result key", default=None, ge=1)
    max_hours: Optional[float] = spec(
        "h", "estimated wall hours a DEM run may take (granbench show); none = 24; not part of the result key",
        default=None, gt=0)


def validate(case):
    """None, or (key, value, rule) for what a case that DEM runs must satisfy: no output interval
    shorter than the DEM step (each output time costs at least a step), and a periodic length that
    holds three neighbour cells."""
    nd = case.numerics.dem
    try:
        dt, _, _ = derived.dem_time_step(case.material, case.contact, nd.dt_safety, nd.dt_s)
    except ValueError:  # a configured dt above the stability bound: the DEM solver refuses it, naming it
        dt = None
    except ArithmeticError as e:  # an overflow or a zero stiffness from values far outside any physical range
        return ("contact", None, f"the DEM time step cannot be computed from these contact and material values "
                f"({type(e).__name__}: {e}): a value is far outside any physical range")
    if dt is not None:
        for k in ("timeseries_interval_s", "snapshot_interval_s"):
            v = getattr(case.output, k)
            if v < dt:
                return (f"output.{k}", v, f"must not be shorter than the DEM time step ({dt:.4g} s)")
    g = case.geometry
    for ax, on in ((0, g.periodic_x), (1, g.periodic_y)):
        lo, hi = g.domain_lo_m, g.domain_hi_m
        cut = 3.0 * case.material.d_max_m * (1.0 + nd.skin_fraction)
        if on and not hi[ax] - lo[ax] >= cut:
            return ("geometry.domain_hi_m", list(hi), f"the periodic length along {'xy'[ax]}, {hi[ax] - lo[ax]:g} m, "
                    f"must hold 3 neighbour cells: at least {cut:.4g} m (3 × (d_max + skin))")
    return None


def _lattice(case) -> bool:
    return case.preparation.dem == "lattice"


def ensemble(case, n: int) -> list:
    """[(label, overrides)] of n − 1 members besides the nominal run: other packing seeds, the
    baseline's first (2, 3, …, so the runs a baseline made are reused), or for a lattice sample
    dt_safety × :data:`DT_FACTORS`."""
    if n < 2:
        return []
    if _lattice(case):
        f0 = case.numerics.dem.dt_safety
        return [(f"dt_safety {f0 * f:.4g}", (f"numerics.dem.dt_safety={f0 * f:.6g}",)) for f in DT_FACTORS[:n - 1]]
    seeds, k = [s for s in SEEDS if s != case.run.seed], max(SEEDS) + 1
    while len(seeds) < n - 1:
        if k != case.run.seed:
            seeds.append(k)
        k += 1
    return [(f"seed {s}", (f"run.seed={s}",)) for s in seeds[:n - 1]]


def variations(case) -> list:
    """A baseline's variability runs: every seed of :data:`SEEDS` but the nominal one, or for a lattice
    sample every factor of :data:`DT_FACTORS`."""
    if _lattice(case):
        f0 = case.numerics.dem.dt_safety
        return [(f"numerics.dem.dt_safety={f0 * f:.6g}",) for f in DT_FACTORS]
    return [(f"run.seed={s}",) for s in SEEDS if s != case.run.seed]


def nominal_label(case) -> str:
    if _lattice(case):
        return f"dt_safety {case.numerics.dem.dt_safety:.4g} (nominal)"
    return f"seed {case.run.seed} (nominal)"


def describe_model(r) -> str:
    """What the DEM modelled, in words (a report's set-up table), from a result ``r``."""
    c = r.case.contact
    law = "Hertz–Mindlin" if getattr(c, "model", "linear") == "hertz_mindlin" else "linear spring-dashpot"
    roll = getattr(c, "rolling_model", "none")
    roll = f", rolling resistance {roll.replace('_', '-')} μ_r {c.rolling_friction:g}" if roll != "none" else ""
    return (f"DEM, 3-D spheres ({law}, Coulomb friction{roll}), channel {r.channel_width_m:g} m wide between "
            "side walls")


def describe_resolution(r) -> str:
    m = r.case.material
    return f"d50 {m.d50_m * 1e3:g} mm ({m.d_min_m * 1e3:g}–{m.d_max_m * 1e3:g} mm)"


DESCRIPTOR = SolverDescriptor(
    name="dem", label="DEM", kind="discrete",
    method="discrete element method: 3-D spheres, linear spring-dashpot or Hertz-Mindlin contacts, Coulomb friction",
    module="granbench.dem.solver", numerics=DemNumerics, reads=("contact",), order=0,
    color="tab:blue", variant_colors=("tab:cyan", "teal", "slateblue"), marker="o", linestyle="-",
    validate=validate,
    # the back wall behind the sample is frictionless in DEM (cases/walls.py's docstring)
    frictionless_walls=("back",),
    steps=estimates.steps, step_cost=estimates.step_cost, memory=derived.dem_memory_estimate,
    speed_bounds=estimates.speed_bounds, threads_error=estimates.threads_error,
    ensemble=ensemble, nominal_label=nominal_label, variations=variations,
    describe_model=describe_model, describe_resolution=describe_resolution,
    # the run limits (issue 24) came after the stored results: execution resources, in no hash
    hash_neutral={"max_steps": None, "max_hours": None})
