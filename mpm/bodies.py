"""A bodies case (``geometry.kind = "bodies"``) as an MPM model: what it can run, the grid, the sample.

Pure NumPy/Python (no Taichi), used by :mod:`mpm.solver`.

What the MPM model of a bodies geometry is (:func:`plan` refuses everything else, naming the body):

* 2-D plane strain in the x–z plane of the lab frame (``numerics.mpm.dim = 2``), gravity (0, 0, −g);
  thickness w = ``numerics.mpm.slice_width_m`` or else the cylinder's ``length_m``; every force,
  torque and power is that of a slice of thickness w (the result's ``channel_width_m`` is w);
* exactly one ``cylinder`` with its axis along ±y (so that its cross-section is the circle of
  radius R about c = (x, z) of ``point_m``), fixed or rotating about its own axis; its end caps
  are irrelevant in plane strain (the slice has no y extent to close), so ``caps`` is ignored;
* up to ``MAX_PLANES`` fixed ``plane`` bodies whose normal lies in the x–z plane (frictional
  half-planes, the chute walls' rule);
* no panels, blades, translating bodies, rotating planes, a second cylinder or a cylinder
  rotating about a centre off its own axis.

The sample: the DEM grains of :func:`cases.bodies.sample` (at t = 0, before they fall) have the
mass M = Σ ρs π d³/6 over the free grains; the MPM sample is the same mass as a continuum at the
bulk density ρ = ρs (1 − n) lying at rest in the bottom of the drum: the circular segment of the
drum's cross-section below the chord at height h above its lowest point, with

    A(h) = R² acos(1 − h/R) − (R − h) √(2 R h − h²) = M / (ρ w)      (m²)

solved for h by bisection. Material points: the sub-cell centres o + (i + ½) dx/ppc (o the grid
origin, ppc = ``particles_per_cell``) that lie inside the segment; each gets the volume A w / N
(m³, so that the points carry exactly M) and the mass ρ A w / N.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from granbench.cases import bodies as case_bodies
from granbench.cases import detmath
from granbench.cases import derived

MAX_PLANES = 4          # fixed planes at most (mpm.kernels sizes its parameter and accumulator blocks by it)
_AXIS_TOL = 1e-9        # |a_x|, |a_z| of a unit axis along ±y; |n_y| of a plane normal in x–z


@dataclass(frozen=True)
class BodiesPlan:
    """How the MPM model represents a bodies case: the index of the cylinder in ``case.bodies``
    and those of the fixed planes (in file order)."""

    cylinder: int
    planes: tuple


def _tag(i, b) -> str:
    return f"bodies[{i}] {b.name!r}"


def plan(case) -> BodiesPlan:
    """Check that the MPM model can run the bodies case ``case`` (module docstring) and say how.

    Raises ValueError naming every body (``bodies[i] 'name': why``) and setting it cannot
    represent, so that a run is refused before anything is built."""
    n = case.numerics.mpm
    problems, planes, cyl = [], [], None
    for i, b in enumerate(case.bodies):
        tag = _tag(i, b)
        w = 0.0 if b.angular_velocity_rad_s is None else b.angular_velocity_rad_s   # None: not rotating
        if b.kind == "blades":
            problems.append(f"{tag}: the MPM model has no moving-panel (blade) contact")
        elif b.kind == "panel":
            problems.append(f"{tag}: the MPM model has no bounded-panel contact (it has one cylinder and "
                            f"fixed unbounded planes)")
        elif b.motion == "translation":
            problems.append(f"{tag}: the MPM model has no contact with a translating body")
        elif b.kind == "cylinder":
            a = case_bodies.unit(b.axis)
            if math.hypot(a[0], a[2]) > _AXIS_TOL:
                problems.append(f"{tag}: cylinder axis {list(b.axis)} is not along ±y (the MPM model is plane "
                                f"strain in x–z: the drum's cross-section must lie in that plane)")
            elif cyl is not None:
                problems.append(f"{tag}: a second cylinder (the MPM model has one: {_tag(cyl, case.bodies[cyl])})")
            elif b.motion == "rotation" and w != 0.0 and math.hypot(b.centre[0] - b.point_m[0],
                                                                    b.centre[2] - b.point_m[2]) > 1e-12 * b.radius_m:
                problems.append(f"{tag}: rotates about centre_m = {list(b.centre)}, off its own axis (the MPM "
                                f"model turns a cylinder about its axis only)")
            else:
                cyl = i
        elif b.kind == "plane":
            nrm = case_bodies.unit(b.normal)
            if b.motion == "rotation" and w != 0.0:
                problems.append(f"{tag}: a rotating plane (the MPM model has fixed planes only)")
            elif abs(nrm[1]) > _AXIS_TOL:
                problems.append(f"{tag}: plane normal {list(b.normal)} is not in the x–z plane (plane strain)")
            elif len(planes) >= MAX_PLANES:
                problems.append(f"{tag}: more than {MAX_PLANES} planes (the MPM model's limit)")
            else:
                planes.append(i)
        else:   # a kind the MPM model has no contact for (e.g. sphere)
            problems.append(f"{tag}: the MPM model has no contact with a {b.kind} body (it has one cylinder and "
                            f"fixed unbounded planes)")
    if n.dim != 2:
        which = f" ({_tag(cyl, case.bodies[cyl])})" if cyl is not None else ""
        problems.insert(0, f"numerics.mpm.dim = {n.dim}: the MPM model of a bodies geometry{which} is 2-D plane "
                           f"strain in x–z only (set numerics.mpm.dim = 2)")
    if cyl is None and not any(b.kind == "cylinder" for b in case.bodies):
        problems.append("no cylinder body: the MPM sample is the bed at the bottom of a cylinder (axis along ±y)")
    if case.continuum is None:
        problems.append("no [continuum] block (the MPM physics)")
    if case.preparation.mpm_stress is None:
        problems.append("preparation.mpm_stress is not given")
    if problems:
        if "mpm" not in case.run.solvers:
            problems.append(f"run.solvers = {list(case.run.solvers)} leaves mpm out: {case.run.solver_notes}")
        raise ValueError(f"the MPM model cannot run case {case.label}: " + "; ".join(problems))
    return BodiesPlan(cylinder=cyl, planes=tuple(planes))


def thickness(case, p: BodiesPlan) -> float:
    """Plane-strain thickness w, m: ``numerics.mpm.slice_width_m`` or the cylinder's length."""
    return float(case.numerics.mpm.slice_width_m or case.bodies[p.cylinder].length_m)


def mid_plane_y(case, p: BodiesPlan) -> float:
    """y (m) of the slice's mid-plane: the middle of the cylinder's length. The 2-D points are
    placed there in snapshots, and the plane-strain loads, uniform along y, act there: a body's
    torque about its centre c has the x and z components (y_m − c_y) F_z and −(y_m − c_y) F_x."""
    b = case.bodies[p.cylinder]
    a = case_bodies.unit(b.axis)
    return float(b.point_m[1] + 0.5 * b.length_m * a[1])


def grid_box(case) -> tuple[tuple, tuple]:
    """(lo, hi) of the 2-D grid and the point domain, (x, z) in m: the case's domain box (the
    grid adds the chute grid's padding of ``SimConfig.pad`` cells around it)."""
    g = case.geometry
    return (float(g.domain_lo_m[0]), float(g.domain_lo_m[2])), (float(g.domain_hi_m[0]), float(g.domain_hi_m[2]))


def dem_sample_mass(case) -> tuple[float, int]:
    """(M, N): the mass (kg) and number of the free grains of the DEM sample at t = 0
    (:func:`cases.bodies.sample`), M = Σ ρs (4/3) π r³."""
    smp = case_bodies.sample(case)
    free = ~np.asarray(smp.fixed, bool)
    r = np.asarray(smp.radius, float)[free]
    return float(np.sum(case.material.grain_density_kg_m3 * 4.0 / 3.0 * math.pi * (r * r * r))), int(free.sum())


def segment_area(h: float, R: float) -> float:
    """Area (m²) of the circular segment of depth h (0 ≤ h ≤ 2R) of a circle of radius R."""
    h = min(max(h, 0.0), 2.0 * R)
    return R * R * detmath.acos(1.0 - h / R) - (R - h) * math.sqrt(max(2.0 * R * h - h * h, 0.0))


def segment_depth(area: float, R: float) -> float:
    """Depth h (m) of the circular segment of area ``area`` (m², 0 < area < πR²): bisection of
    :func:`segment_area` (monotone in h) to 1e-14 R."""
    if not 0.0 < area < math.pi * R * R:
        raise ValueError(f"a segment of area {area:.4g} m² does not fit in a circle of radius {R:g} m "
                         f"(area {math.pi * R * R:.4g} m²)")
    lo, hi = 0.0, 2.0 * R
    while hi - lo > 1e-14 * R:
        mid = 0.5 * (lo + hi)
        if segment_area(mid, R) < area:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class Bed:
    """The MPM sample of a bodies case: points x (N, 2) in (x, z), m; each point's volume (m³,
    the thickness included) and the segment it fills."""

    x: np.ndarray
    vol: float
    mass_kg: float        # M, the DEM sample's mass
    grains: int           # N grains of the DEM sample
    area_m2: float        # A = M / (ρ w)
    depth_m: float        # h
    surface_z_m: float    # z of the bed's flat top, c_z − R + h
    spacing_m: float      # dx / ppc
    thickness_m: float    # w

    def describe(self) -> dict:
        """What a result file records about the bed (its numerics' ``bed``)."""
        return {"mass_kg": self.mass_kg, "dem_grains": self.grains, "area_m2": self.area_m2,
                "depth_m": self.depth_m, "surface_z_m": self.surface_z_m, "thickness_m": self.thickness_m,
                "points": len(self.x), "point_spacing_m": self.spacing_m, "point_volume_m3": self.vol,
                # the points' volume over that of their lattice cell (spacing² w): ≠ 1 by the
                # discretisation of the segment's curved edge
                "volume_over_lattice": self.vol / (self.spacing_m ** 2 * self.thickness_m)}


def bed(case, p: BodiesPlan, origin, dx: float, ppc: int, w: float) -> Bed:
    """The bed (module docstring) on the sub-cell lattice of the grid whose node 0 is ``origin``
    ((x, z), m), spacing dx (m), ``ppc`` points per cell per direction, thickness w (m)."""
    b = case.bodies[p.cylinder]
    m = case.material
    rho = derived.bulk_density(m.grain_density_kg_m3, m.porosity)
    M, N = dem_sample_mass(case)
    R = float(b.radius_m)
    cx, cz = float(b.point_m[0]), float(b.point_m[2])
    if M <= 0.0:
        raise ValueError(f"{_tag(p.cylinder, b)}: the DEM sample of case {case.label} has no free grains: "
                         f"nothing to fill the MPM bed with")
    A = M / (rho * w)
    try:
        h = segment_depth(A, R)
    except ValueError as e:
        raise ValueError(f"{_tag(p.cylinder, b)}: the sample (M = {M:.4g} kg at the bulk density {rho:.4g} "
                         f"kg/m³, thickness {w:g} m) does not fit in the drum: {e}") from None
    zs = cz - R + h
    hp = dx / ppc
    ox, oz = float(origin[0]), float(origin[1])
    i0, i1 = math.floor((cx - R - ox) / hp) - 1, math.ceil((cx + R - ox) / hp) + 1
    k0, k1 = math.floor((cz - R - oz) / hp) - 1, math.ceil((zs - oz) / hp) + 1
    xs = ox + (np.arange(i0, i1 + 1) + 0.5) * hp
    zz = oz + (np.arange(k0, k1 + 1) + 0.5) * hp
    X, Z = np.meshgrid(xs, zz, indexing="ij")
    inside = ((X - cx) ** 2 + (Z - cz) ** 2 < R * R) & (Z < zs)
    x = np.column_stack([X[inside], Z[inside]])
    if len(x) == 0:
        raise ValueError(f"{_tag(p.cylinder, b)}: the MPM bed (depth {h:.3g} m) holds no material point at "
                         f"spacing dx/ppc = {hp:.3g} m: refine numerics.mpm.cell_size_m or particles_per_cell")
    for i in p.planes:   # a fixed plane must not cut the bed at t = 0
        pl = case.bodies[i]
        nrm = case_bodies.unit(pl.normal)[[0, 2]]
        behind = (x - np.asarray(pl.point_m, float)[[0, 2]]) @ nrm < 0.0
        if behind.any():
            raise ValueError(f"{_tag(i, pl)}: the plane cuts the MPM bed at t = 0 ({int(behind.sum())} of its "
                             f"{len(x)} points lie behind it; the bed is the segment of depth {h:.4g} m at the "
                             f"bottom of {_tag(p.cylinder, b)})")
    lo, hi = grid_box(case)
    if (x[:, 0].min() < lo[0] or x[:, 0].max() > hi[0] or x[:, 1].min() < lo[1] or x[:, 1].max() > hi[1]):
        raise ValueError(f"{_tag(p.cylinder, b)}: the MPM bed reaches outside the domain box "
                         f"[{list(case.geometry.domain_lo_m)}, {list(case.geometry.domain_hi_m)}]")
    return Bed(x=x, vol=A * w / len(x), mass_kg=M, grains=N, area_m2=A, depth_m=h, surface_z_m=zs,
               spacing_m=hp, thickness_m=w)
