"""Contact geometry of one grain against each kind of partner (pure numba, inlined into the kernels).

Each function takes the grain's centre (its branch vector to the partner) and radius and returns
``(hit, delta, dist, n)``: whether they touch, the overlap δ (m), the distance from the grain's
centre to the contact point (m), and the unit normal n = (nx, ny, nz) from the grain's centre
towards the contact point (the direction the grain pushes its partner). The slow twins are in
:mod:`dem.reference` (same names, NumPy vectors); the loader's t = 0 overlap check uses
:func:`cases.bodies.clearance`, the distance form of the same tests.

* :func:`sphere_sphere` — a pair of grains, or a grain and a sphere obstacle (shape 2);
* :func:`panel` — a plane or bounded rectangular panel (shape 0), one- or two-sided, edges included;
* :func:`cylinder_inside` — the inside of a cylinder shell (shape 1);
* :func:`sphere_outside` — the outside of a rigid sphere obstacle (shape 2).

They take the arrays of :class:`dem.records.Walls` they read, not the record: they are called inside
parallel loops, where a record's field costs a reference count per access (dem.records). A new
primitive shape is a function here, its name in ``SHAPES``, its branch in the shape dispatch of
:func:`dem.accumulate.gather`, and its twin in :mod:`dem.reference`.
"""

from __future__ import annotations

import math

from numba import njit

SHAPES = ("panel", "cylinder", "sphere")     # a primitive's shape code (dem.records.Walls.shape) = its index here

@njit(cache=True, inline="always")
def sphere_sphere(dx, dy, dz, rs):
    """Two spheres whose centres are ``(dx, dy, dz)`` apart (m, from the grain to its partner), radii
    summing to ``rs`` (m): overlap δ = rs − |d|, n = d/|d|, contact distance |d| (from the grain's
    centre to the partner's; the kernels use it for pairs only through δ). Coincident centres
    (|d| = 0) have no normal: no contact."""
    d2 = dx * dx + dy * dy + dz * dz
    if d2 >= rs * rs or d2 == 0.0:
        return False, 0.0, 0.0, (0.0, 0.0, 0.0)
    dist = math.sqrt(d2)
    return True, rs - dist, dist, (dx / dist, dy / dist, dz / dist)


@njit(cache=True, inline="always")
def panel(rx, ry, rz, ri, normal, u, v, umin, umax, vmin, vmax, two_sided, w):
    """A grain of radius ``ri`` whose centre is ``(rx, ry, rz)`` from the panel's point, against panel
    ``w`` (the :class:`dem.records.Walls` arrays of those names). Contact when the closest point of the rectangle
    lies within ri: on the face (one-sided: the centre on the normal's side, 0 < s < ri; two-sided:
    either side) or on an edge of a bounded panel (either side; n then from the edge point). Also
    returns ``bc``, the closest point's coordinate along v (m; the pressure bins use it):
    ``(hit, delta, dist, n, bc)``."""
    nrm = normal
    s = rx * nrm[w, 0] + ry * nrm[w, 1] + rz * nrm[w, 2]
    if s >= ri or s <= -ri:
        return False, 0.0, 0.0, (0.0, 0.0, 0.0), 0.0
    a = rx * u[w, 0] + ry * u[w, 1] + rz * u[w, 2]
    b = rx * v[w, 0] + ry * v[w, 1] + rz * v[w, 2]
    ac = min(max(a, umin[w]), umax[w])
    bc = min(max(b, vmin[w]), vmax[w])
    edge = ac != a or bc != b
    if not edge and s <= 0.0 and two_sided[w] == 0:  # one-sided faces: the grain side only
        return False, 0.0, 0.0, (0.0, 0.0, 0.0), bc
    # centre minus closest point: s n + (a − ac) u + (b − bc) v
    dx = s * nrm[w, 0] + (a - ac) * u[w, 0] + (b - bc) * v[w, 0]
    dy = s * nrm[w, 1] + (a - ac) * u[w, 1] + (b - bc) * v[w, 1]
    dz = s * nrm[w, 2] + (a - ac) * u[w, 2] + (b - bc) * v[w, 2]
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    if dist >= ri or dist == 0.0:
        return False, 0.0, 0.0, (0.0, 0.0, 0.0), bc
    return True, ri - dist, dist, (-dx / dist, -dy / dist, -dz / dist), bc


@njit(cache=True, inline="always")
def cylinder_inside(rx, ry, rz, ri, normal, umax, radius, w):
    """A grain of radius ``ri`` at ``(rx, ry, rz)`` from the axis point of cylinder shell ``w`` (axis
    ``normal[w]``, length ``umax[w]``, radius ``radius[w]``): s along the axis (0 ≤ s ≤ umax), ρ its
    distance from the axis; δ = ri − (R − ρ), n radial outwards."""
    nrm = normal
    s = rx * nrm[w, 0] + ry * nrm[w, 1] + rz * nrm[w, 2]
    if s < 0.0 or s > umax[w]:
        return False, 0.0, 0.0, (0.0, 0.0, 0.0)
    px = rx - s * nrm[w, 0]
    py = ry - s * nrm[w, 1]
    pz = rz - s * nrm[w, 2]
    rho = math.sqrt(px * px + py * py + pz * pz)
    gap = radius[w] - rho
    if gap >= ri or rho == 0.0:
        return False, 0.0, 0.0, (0.0, 0.0, 0.0)
    return True, ri - gap, gap, (px / rho, py / rho, pz / rho)


@njit(cache=True, inline="always")
def sphere_outside(rx, ry, rz, ri, radius, w):
    """A grain of radius ``ri`` at ``(rx, ry, rz)`` from the centre of sphere obstacle ``w`` (radius
    R = ``radius[w]``): :func:`sphere_sphere` with the branch vector −r and r_i + R; the contact
    point on the obstacle's surface, at ``dist`` = r_i − δ from the grain's centre."""
    hit, delta, _, n = sphere_sphere(-rx, -ry, -rz, ri + radius[w])
    return hit, delta, ri - delta, n
