"""Boundary bodies as geometry: primitives, prescribed motion and the sample of a bodies case.

Pure numpy/Python, shared by the DEM solver (which steps the same formulas in numba,
:mod:`dem.bodies`, checked against these in tests/unit/test_bodies.py), the MPM solver, the
loader's t = 0 overlap check and compare.

A body of the case (:class:`cases.schema.Body`) becomes one or more *primitives*:

* ``panel``: a rectangle (or an unbounded plane) — point, unit normal n, in-plane unit axes u, v
  with limits (umin, umax, vmin, vmax), one- or two-sided;
* ``cylinder``: the inside of a shell of radius R around the axis through ``point`` along the
  unit ``normal`` (the axis), over 0 ≤ s ≤ L along it.

A plane is a one-sided unbounded panel; a panel body a two-sided bounded one; a cylinder is a
shell plus a one-sided square end wall (side 2R) per closed end; blades are ``count`` two-sided
panels. Every primitive carries its body's index, so forces, torques and power sum per body.

Motion: the speed factor s(t) is 0 before ``start_time_s``, (t − t0)/t_r during the ramp and 1
after it; the body has turned by ω ∫₀ᵗ s dt (:func:`travel`) or moved by V ∫₀ᵗ s dt. The velocity
of a body point x is s(t) (V + ω â × (x − c)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import detmath
from .grading import diameters_from_uniform

MOTION_CODES = {"fixed": 0, "rotation": 1, "translation": 2}
"""The motion codes of the compiled loop (dem.bodies.update_poses, dem.system.Wall)."""


def unit(v) -> np.ndarray:
    """v / |v| for a 3-vector (|v| by cases.detmath.norm3: the same bits on every machine)."""
    v = np.asarray(v, float)
    return v / detmath.norm3(v)


def reference_direction(axis) -> np.ndarray:
    """e1 of a blade set: the unit part of x̂ perpendicular to the axis (ŷ's if the axis is along x)."""
    a = unit(axis)
    ref = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = ref - detmath.dot3(ref, a) * a
    return e1 / detmath.norm3(e1)


def plane_axes(normal) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(n, u, v): the unit normal and two in-plane unit axes: u = n × (x̂, or ŷ if n is near x̂),
    normalised, v = n × u (dem.system.Wall.axes uses this for a plane without given axes)."""
    n = unit(normal)
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(n, a)
    u /= detmath.norm3(u)
    return n, u, np.cross(n, u)


@dataclass(frozen=True)
class Primitive:
    """One contact primitive of a body (module docstring); vectors of shape (3,)."""

    body: int
    shape: str                 # "panel" | "cylinder" | "sphere" (dem.geometry.SHAPES)
    point: np.ndarray          # panel: a point of its plane; cylinder: the start of the axis; sphere: the centre
    normal: np.ndarray         # panel: unit normal (into the domain if one-sided); cylinder: unit axis; sphere: ẑ
    u: np.ndarray
    v: np.ndarray
    lim: tuple                 # panel: (umin, umax, vmin, vmax), ±inf unbounded; cylinder: (0, L, 0, 0)
    two_sided: bool = False
    radius: float = 0.0        # cylinder, sphere: R


def body_primitives(b, index: int) -> list[Primitive]:
    """The primitives of body ``b`` (index ``index`` in the case) in its t = 0 pose."""
    inf = math.inf
    p0 = np.asarray(b.point_m, float)
    if b.kind == "plane":
        n, u, v = plane_axes(b.normal)
        return [Primitive(index, "panel", p0, n, u, v, (-inf, inf, -inf, inf))]
    if b.kind == "panel":
        eu, ev = np.asarray(b.edge_u_m, float), np.asarray(b.edge_v_m, float)
        n = unit(np.cross(eu, ev))
        return [Primitive(index, "panel", p0, n, unit(eu), unit(ev), (0.0, float(np.linalg.norm(eu)), 0.0,
                                                                       float(np.linalg.norm(ev))), two_sided=True)]
    if b.kind == "sphere":     # grains outside; its axes only turn with it (the contact needs none)
        ez, ex, ey = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
        return [Primitive(index, "sphere", p0, ez, ex, ey, (0.0, 0.0, 0.0, 0.0), radius=float(b.radius_m))]
    a = unit(b.axis)
    e1 = reference_direction(a)
    e2 = np.cross(a, e1)
    if b.kind == "cylinder":
        R, L = float(b.radius_m), float(b.length_m)
        out = [Primitive(index, "cylinder", p0, a, e1, e2, (0.0, L, 0.0, 0.0), radius=R)]
        sq = (-R, R, -R, R)
        if b.caps in ("both", "start"):
            out.append(Primitive(index, "panel", p0, a, e1, e2, sq))
        if b.caps in ("both", "end"):
            out.append(Primitive(index, "panel", p0 + L * a, -a, e2, e1, sq))
        return out
    if b.kind == "blades":
        out = []
        for k in range(int(b.count)):
            phi = math.radians(b.phase_deg) + 2.0 * math.pi * k / b.count
            r = detmath.cos(phi) * e1 + detmath.sin(phi) * e2
            n = np.cross(r, a)
            out.append(Primitive(index, "panel", p0, n, r, a, (float(b.hub_radius_m), float(b.radius_m), 0.0,
                                                               float(b.length_m)), two_sided=True))
        return out
    raise ValueError(f"unknown body kind {b.kind!r}")


def primitives(case) -> list[Primitive]:
    """Every primitive of every body of ``case``, bodies in file order."""
    out = []
    for i, b in enumerate(case.bodies):
        out.extend(body_primitives(b, i))
    return out


# ------------------------------------------------------------------ motion
def speed_factor(t: float, start: float, ramp: float) -> float:
    """s(t): 0 before ``start``, linear over ``ramp``, then 1 (dimensionless)."""
    if t <= start:
        return 0.0
    if ramp <= 0.0 or t >= start + ramp:
        return 1.0
    return (t - start) / ramp


def travel(t: float, start: float, ramp: float) -> float:
    """∫₀ᵗ s dt, s: the body has turned by ω·travel (rad) or moved by V·travel (m)."""
    if t <= start:
        return 0.0
    if ramp <= 0.0:
        return t - start
    if t <= start + ramp:
        return 0.5 * (t - start) ** 2 / ramp
    return 0.5 * ramp + (t - start - ramp)


def rotate(x, centre, axis, angle):
    """Rodrigues rotation of points ``x`` (..., 3) by ``angle`` (rad) about the axis through ``centre``."""
    a = unit(axis)
    r = np.asarray(x, float) - centre
    s, c = detmath.sin_cos(float(angle))     # the kernel's own (dem.bodies.update_poses)
    ra = (r[..., 0] * a[0] + r[..., 1] * a[1]) + r[..., 2] * a[2]
    return centre + r * c + np.cross(a, r) * s + np.outer(ra, a).reshape(r.shape) * (1.0 - c)


def body_velocity(b, x, t: float) -> np.ndarray:
    """Velocity (m/s) of the points ``x`` (N, 3) of body ``b`` at time ``t`` (current positions)."""
    x = np.atleast_2d(np.asarray(x, float))
    s = speed_factor(t, b.start_time_s, b.ramp_time_s)
    if b.motion == "rotation":
        return s * b.angular_velocity_rad_s * np.cross(unit(b.axis), x - np.asarray(b.centre, float))
    if b.motion == "translation":
        return np.broadcast_to(s * np.asarray(b.velocity_m_s, float), x.shape).copy()
    return np.zeros_like(x)


# ------------------------------------------------------------------ distances
def clearance(prim: Primitive, pos) -> np.ndarray:
    """Distance (m) from the points ``pos`` (N, 3) to the primitive's surface on the grains' side:
    a sphere of radius r at a point overlaps the primitive when clearance < r. One-sided panels
    give the signed distance (negative: behind the face); a cylinder R − ρ inside its span
    (+inf outside it); a sphere |x − c| − R (negative: inside it)."""
    pos = np.atleast_2d(np.asarray(pos, float))
    d = pos - prim.point
    if prim.shape == "sphere":
        return np.linalg.norm(d, axis=1) - prim.radius
    if prim.shape == "cylinder":
        s = d @ prim.normal
        rho = np.linalg.norm(d - np.outer(s, prim.normal), axis=1)
        out = prim.radius - rho
        return np.where((s >= 0.0) & (s <= prim.lim[1]), out, np.inf)
    s = d @ prim.normal
    a, b = d @ prim.u, d @ prim.v
    ac = np.clip(a, prim.lim[0], prim.lim[1])
    bc = np.clip(b, prim.lim[2], prim.lim[3])
    dist = np.sqrt(s * s + (a - ac) ** 2 + (b - bc) ** 2)
    if prim.two_sided:
        return dist
    on_face = (ac == a) & (bc == b)
    return np.where(on_face, s, dist)


# ------------------------------------------------------------------ the sample
def _lattice_spacing(d: float, gap: float) -> tuple[float, float, float, float]:
    """(r, a, dy, dz) of the lattice of :func:`lattice_sites`, m: radius, centre spacing a = d + gap,
    row spacing a √3/2 and layer spacing a √(2/3)."""
    a = d + gap
    return 0.5 * d, a, a * math.sqrt(3.0) / 2.0, a * math.sqrt(2.0 / 3.0)


def _count_steps(start: float, step: float, limit: float) -> int:
    """How many k ≥ 0 have ``start + k * step <= limit`` (the loop test of :func:`lattice_sites`,
    evaluated the same way), without looping: floor, then corrected by the exact test."""
    if not start <= limit:
        return 0
    q = (limit - start) / step
    if not math.isfinite(q):
        return 2 ** 62          # more than any bound (a case's lengths are bounded: cases.limits)
    k = int(math.floor(q))
    while k >= 0 and not start + k * step <= limit:
        k -= 1
    while start + (k + 1) * step <= limit:
        k += 1
    return k + 1


def lattice_count(lo, hi, d: float, gap: float) -> int:
    """The number of sites :func:`lattice_sites` returns for the box [lo, hi] (m), sphere diameter
    ``d`` and surface gap ``gap`` (m), counted in O(1) without building them: the loader bounds a
    lattice by this count before anything is allocated (cases.limits.MAX_LATTICE_GRAINS)."""
    lo, hi = [float(v) for v in lo], [float(v) for v in hi]
    r, a, dy, dz = _lattice_spacing(d, gap)
    layers = _count_steps(lo[2] + r, dz, hi[2] - r + 1e-12)
    total = 0
    for parity, nlayers in ((0, (layers + 1) // 2), (1, layers // 2)):
        if not nlayers:
            continue
        ox, oy = (0.5 * a, a * math.sqrt(3.0) / 6.0) if parity else (0.0, 0.0)
        rows = _count_steps(lo[1] + r + oy, dy, hi[1] - r + 1e-12)
        per_layer = 0
        for j, nrows in ((0, (rows + 1) // 2), (1, rows // 2)):
            x0 = lo[0] + r + ox + (0.5 * a if j % 2 else 0.0)
            q = (hi[0] - r - x0) / a + 1e-9
            nx = max(0, int(math.floor(q)) + 1) if math.isfinite(q) else 2 ** 62
            per_layer += nrows * nx
        total += nlayers * per_layer
    return total


def lattice_sites(lo, hi, d: float, gap: float) -> np.ndarray:
    """Centres of a regular hexagonal close-packed lattice (ABAB layers) of spheres of diameter
    ``d`` with surface gap ``gap`` (centre spacing a = d + gap) filling the box [lo, hi]: every
    sphere lies wholly inside the box. Shape (N, 3), m, layer by layer from the bottom."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    r, a, dy, dz = _lattice_spacing(d, gap)
    out = []
    k = 0
    while lo[2] + r + k * dz <= hi[2] - r + 1e-12:
        z = lo[2] + r + k * dz
        ox, oy = (0.5 * a, a * math.sqrt(3.0) / 6.0) if k % 2 else (0.0, 0.0)
        j = 0
        while lo[1] + r + oy + j * dy <= hi[1] - r + 1e-12:
            y = lo[1] + r + oy + j * dy
            x0 = lo[0] + r + ox + (0.5 * a if j % 2 else 0.0)
            x = x0 + a * np.arange(max(0, int(math.floor((hi[0] - r - x0) / a + 1e-9)) + 1))
            out.append(np.column_stack([x, np.full(len(x), y), np.full(len(x), z)]))
            j += 1
        k += 1
    return np.concatenate(out) if out else np.zeros((0, 3))


@dataclass(frozen=True)
class Sample:
    """The grains of a bodies case at t = 0: position (N, 3) m, radius (N,) m, fixed (N,) bool,
    grain material index (N,) (0 = the contact block), colour (N,) int (−1: none)."""

    pos: np.ndarray
    radius: np.ndarray
    fixed: np.ndarray
    material: np.ndarray
    colour: np.ndarray


def sample_count(case) -> int:
    """The number of grains :func:`sample` makes, counted without making them (O(1))."""
    p, m = case.preparation, case.material
    if p.dem == "sphere_pairs":
        return 2 * p.pairs
    if p.dem == "lattice":
        d = m.d_max_m if p.lattice_sizes == "distribution" else m.d50_m
        return lattice_count(p.lattice_lo_m, p.lattice_hi_m, d, p.lattice_gap_m)
    raise ValueError(f"preparation.dem = {p.dem!r} has no bodies-case sample")


def sample(case) -> Sample:
    """The t = 0 grains of ``preparation.dem`` = lattice | sphere_pairs (bodies geometry)."""
    p, m = case.preparation, case.material
    r = 0.5 * m.d50_m
    if p.dem == "sphere_pairs":
        k = np.arange(p.pairs)
        x = k * (p.pair_spacing_m or 0.0)
        fixed_pos = np.column_stack([x, np.zeros(p.pairs), np.zeros(p.pairs)])
        free_pos = fixed_pos + np.array([0.0, 0.0, 2.0 * r + p.drop_height_m])
        pos = np.empty((2 * p.pairs, 3))
        pos[0::2], pos[1::2] = fixed_pos, free_pos
        n = len(pos)
        return Sample(pos, np.full(n, r), np.tile([True, False], p.pairs), np.repeat(k, 2).astype(np.int64),
                      np.full(n, -1, np.int64))
    if p.dem == "lattice":
        # lattice_sizes = "distribution": the sites are spaced for the largest grain (d_max + gap), so no
        # two grains overlap whatever their drawn sizes; the diameters are drawn i.i.d. from the case's
        # size distribution (as dem.packing.draw_diameters: uniform_number d ~ U[d_min, d_max];
        # uniform_volume by the inverse CDF on d⁻²) with run.seed, site by site in lattice order.
        # Polydisperse grains do not crystallise in a sheared periodic flow as equal ones do.
        poly = p.lattice_sizes == "distribution"
        pos = lattice_sites(p.lattice_lo_m, p.lattice_hi_m, m.d_max_m if poly else m.d50_m, p.lattice_gap_m)
        n = len(pos)
        if poly:
            u = np.random.default_rng(case.run.seed).random(n)
            radius = 0.5 * diameters_from_uniform(u, m.d_min_m, m.d_max_m, m.size_distribution)
        else:
            radius = np.full(n, r)
        # lattice_fixed_below_m: the grains whose centre is below it are glued (fixed) — a rough base;
        # with drawn sizes the tops of a fixed layer lie at random heights (centre + r), not on a plane
        fixed = (pos[:, 2] < p.lattice_fixed_below_m) if p.lattice_fixed_below_m is not None else np.zeros(n, bool)
        colour = np.full(n, -1, np.int64)
        if p.colour_axis != "none":
            ax = "xyz".index(p.colour_axis)
            mid = 0.5 * (p.lattice_lo_m[ax] + p.lattice_hi_m[ax])
            colour = (pos[:, ax] > mid).astype(np.int64)
        return Sample(pos, radius, fixed, np.zeros(n, np.int64), colour)
    raise ValueError(f"preparation.dem = {p.dem!r} has no bodies-case sample")


def overlap_at_start(case):
    """None, or (body index, why) for the first body that a grain of the t = 0 sample touches
    (clearance below its radius) — checked by the loader for every bodies case."""
    if case.geometry.is_chute or case.preparation.dem not in ("lattice", "sphere_pairs"):
        return None
    smp = sample(case)
    if len(smp.pos) == 0:
        return None
    for prim in primitives(case):
        c = clearance(prim, smp.pos)
        bad = np.flatnonzero(c < smp.radius)
        if len(bad):
            i = int(bad[0])
            return prim.body, (f"{len(bad)} of the {len(smp.pos)} grains touch it (the first at "
                               f"{np.round(smp.pos[i], 6).tolist()} m, clearance {c[i]:.4g} m < radius "
                               f"{smp.radius[i]:.4g} m)")
    return None


# ------------------------------------------------------------------ descriptions
def _shape_cylinder(b) -> str:
    return f"cylinder R {b.radius_m:g} m, length {b.length_m:g} m, axis {tuple(b.axis)}, caps {b.caps}"


def _shape_blades(b) -> str:
    return f"{b.count} blades, radius {b.hub_radius_m:g}–{b.radius_m:g} m, height {b.length_m:g} m, axis {tuple(b.axis)}"


def _shape_plane(b) -> str:
    return f"plane through {tuple(b.point_m)} m, normal {tuple(b.normal)}"


def _shape_panel(b) -> str:
    return f"panel at {tuple(b.point_m)} m, edges {tuple(b.edge_u_m)}, {tuple(b.edge_v_m)} m"


def _shape_sphere(b) -> str:
    return f"sphere R {b.radius_m:g} m centred at {tuple(b.point_m)} m"


SHAPE_TEXT = {"cylinder": _shape_cylinder, "blades": _shape_blades, "plane": _shape_plane, "panel": _shape_panel,
              "sphere": _shape_sphere}
"""Body kind → its one-line description (every kind of cases.schema.BODY_KINDS has one: a test checks)."""


def describe_body(b) -> str:
    """One line of what a body is (its kind's own description, its friction) and how it moves, with
    units, for a report's case table. A kind without a description is a ValueError naming it."""
    try:
        s = SHAPE_TEXT[b.kind](b)
    except KeyError:
        raise ValueError(f"body {b.name!r}: no description for kind {b.kind!r} (cases.bodies.SHAPE_TEXT)") from None
    s += f", friction {b.friction:g}"
    if b.motion == "rotation":
        w = b.angular_velocity_rad_s
        s += (f"; turns at {w:.4g} rad/s ({w * 60 / (2 * math.pi):.4g} rpm) about {tuple(b.axis)} through "
              f"{b.centre} m from {b.start_time_s:g} s, ramp {b.ramp_time_s:g} s")
    elif b.motion == "translation":
        s += f"; moves at {tuple(b.velocity_m_s)} m/s from {b.start_time_s:g} s"
    else:
        s += "; fixed"
    return s
