"""The MPM solver as the rest of granbench sees it: its descriptor (:mod:`granbench.cases.solvers`),
registered under the entry point ``granbench.solvers`` (pyproject.toml).

Pure Python over the contract (no Taichi is imported or started by importing it): its numerics
block, what a case that lists MPM must satisfy, what its model can run (:mod:`granbench.mpm.capability`),
its estimates (:mod:`granbench.mpm.estimates`), how an ensemble varies it, and how a report
describes its model.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from granbench.cases import derived
from granbench.cases.schema import spec
from granbench.cases.solvers import SolverDescriptor
from granbench.mpm import capability, estimates

CELL_FACTORS = (0.8, 1.25)
"""A baseline's and an ensemble's grid spacings besides the nominal one: the spacing × these."""


@dataclass(frozen=True, kw_only=True)
class MpmNumerics:
    """MPM numerics: grid, points, transfers, time step, backend."""

    dim: int = spec("1", "2 = plane strain in x–z, 3 = three-dimensional", default=2, choices=(2, 3))
    cell_size_m: float = spec("m", "background grid spacing", default=0.01, gt=0, ge=1e-7)
    particles_per_cell: int = spec("1", "material points per cell per direction", default=2, ge=1, le=6)
    shape: str = spec("1", "shape functions", default="quadratic_bspline", choices=("quadratic_bspline",))
    transfer: str = spec("1", "velocity transfer", default="apic", choices=("apic", "pic", "flip"))
    flip_blend: float = spec("1", "FLIP fraction when transfer = flip", default=0.95, ge=0, le=1)
    cfl: float = spec("1", "safety factor on the CFL bound dx/(c_p + |v|max)", default=0.4, gt=0, le=1)
    dt_s: Optional[float] = spec("s", "explicit time step (refused above the CFL bound)", default=None, gt=0)
    arch: str = spec("1", "Taichi backend", default="cpu", choices=("cpu", "gpu"))
    precision: str = spec("1", "floating-point precision", default="f64", choices=("f64", "f32"))
    fast_math: bool = spec("1", "Taichi's fast-math code generation (FMA contraction, reassociation; Taichi's own "
                           "default): the bits of a result then depend on the CPU's instruction set (FMA, AVX-512); "
                           "false = IEEE arithmetic, the same bits on every x86-64 machine, about 5-10 % slower "
                           "(docs/DECISIONS.md)", default=True)
    slice_width_m: Optional[float] = spec("m", "model width: plane-strain thickness (2-D) or slice width (3-D); "
                                          "none = the chute width", default=None, gt=0)
    lateral_boundary: str = spec("1", "lateral walls of the slice", default="smooth",
                                 choices=("smooth", "frictional"))
    max_speed_m_s: float = spec("m/s", "run stops if a point moves faster than this", default=50.0, gt=0)
    threads: int = spec("1", "Taichi CPU threads (0 = all cores); not part of the result key (results are "
                        "bitwise the same for any thread count)", default=0, ge=0, le=1024)
    max_memory_GB: Optional[float] = spec(
        "GB", "memory an MPM run may need (estimate: granbench show); none = half the machine's memory; "
        "granbench run --max-memory overrides it; not part of the result key", default=None, gt=0)
    max_steps: Optional[float] = spec(
        "1", "time steps an MPM run may take, settling included (estimate: granbench show); none = 1e8 "
        "(cases.limits); not part of the result key", default=None, ge=1)
    max_hours: Optional[float] = spec(
        "h", "estimated wall hours an MPM run may take (granbench show); none = 24; not part of the result key",
        default=None, gt=0)


def validate(case):
    """None, or (key, value, rule) for what a case that MPM runs must satisfy: its initial stress
    (preparation.mpm_stress), a sample two cells deep and long, a slice no wider than the chute, no
    periodic boundary (the model has none), no output interval shorter than an explicit dt."""
    g, n, p = case.geometry, case.numerics.mpm, case.preparation
    if p.mpm_stress is None:
        return ("preparation.mpm_stress", None, "required when run.solvers includes mpm (the MPM initial stress: "
                "geostatic or settle)")
    if g.is_chute and n.cell_size_m > 0.5 * min(g.gate_x_m, g.sample_height_m):
        return ("numerics.mpm.cell_size_m", n.cell_size_m, "the sample must span at least two cells in x and z")
    if n.slice_width_m is not None and g.is_chute and n.slice_width_m > g.chute_width_m:
        return ("numerics.mpm.slice_width_m", n.slice_width_m,
                f"must not exceed geometry.chute_width_m = {g.chute_width_m}")
    for k in ("periodic_x", "periodic_y"):
        if getattr(g, k):
            return (f"geometry.{k}", True, "the MPM model has no periodic boundaries: set run.solvers = ['dem'] "
                    "(and say why in run.solver_notes)")
    if n.dt_s is not None:
        for k in ("timeseries_interval_s", "snapshot_interval_s"):
            v = getattr(case.output, k)
            if v < n.dt_s:
                return (f"output.{k}", v, f"must not be shorter than numerics.mpm.dt_s ({n.dt_s:.4g} s)")
    return None


def ensemble(case, n: int) -> list:
    """[(label, overrides)] besides the nominal run: the grid spacing × :data:`CELL_FACTORS` (three
    spacings with the nominal one), whatever n ≥ 2."""
    if n < 2:
        return []
    dx = case.numerics.mpm.cell_size_m
    return [(f"cell {dx * f * 1e3:.4g} mm", (f"numerics.mpm.cell_size_m={dx * f:.6g}",)) for f in CELL_FACTORS]


def variations(case) -> list:
    dx = case.numerics.mpm.cell_size_m
    return [(f"numerics.mpm.cell_size_m={dx * f:.6g}",) for f in CELL_FACTORS]


def nominal_label(case) -> str:
    return f"cell {case.numerics.mpm.cell_size_m * 1e3:.4g} mm (nominal)"


def describe_model(r) -> str:
    """What the MPM modelled, in words (a report's set-up table), from a result ``r``."""
    dim = int(r.numerics.get("dim", 2))
    k, w = r.case.continuum, r.channel_width_m
    model = "Mohr-Coulomb"
    if k is not None and k.model == "mu_i":
        model = f"μ(I) (μs {k.mu_s:.4g}, μ2 {k.mu_2:.4g}, I0 {k.I0:.4g}, d {k.grain_diameter_m * 1e3:g} mm)"
    return (f"MPM, {'2-D plane strain' if dim == 2 else '3-D'} {model} continuum, "
            + (f"slice {w:g} m wide (forces per unit width)" if dim == 2 else f"channel {w:g} m wide"))


def describe_resolution(r) -> str:
    n = r.numerics
    if "cell_size_m" not in n:
        return "—"
    return (f"cell {float(n['cell_size_m']) * 1e3:.3g} mm, {n.get('particles_per_cell', '—')} points per cell "
            f"along each axis, {n.get('shape', '')} {n.get('transfer', '')}, {n.get('precision', '')}").strip()


DESCRIPTOR = SolverDescriptor(
    name="mpm", label="MPM", kind="continuum",
    method="material point method: Mohr-Coulomb elastic-perfectly-plastic or μ(I) continuum (Taichi), 2-D or 3-D",
    module="granbench.mpm.solver", numerics=MpmNumerics, reads=("continuum",), order=1,
    color="tab:red", variant_colors=("tab:orange", "tab:pink", "goldenrod"), marker="s", linestyle="--",
    check=capability.check, validate=validate,
    steps=estimates.steps, step_cost=estimates.step_cost, memory=derived.mpm_memory_estimate,
    speed_bounds=estimates.speed_bounds,
    ensemble=ensemble, nominal_label=nominal_label, variations=variations,
    describe_model=describe_model, describe_resolution=describe_resolution,
    # the run limits (issue 24) and fast_math (issue 23: Taichi's default, as every MPM result so far)
    # came after the stored results
    hash_neutral={"max_steps": None, "max_hours": None, "fast_math": True})
