"""Grid-node boundary conditions: Coulomb frictional contact with rigid planes.

Walls in the chute frame (DESIGN.md §2), each a half-space acting on the grid nodes that
lie on or beyond its face. Their ids (the row of a wall in the per-wall impulse
accumulators, ``mpm.kernels``) come from the shared registry ``cases.walls``:

  wall             nodes constrained                          normal (into material)
  base             z <= 0                                     +z
  lateral_left     y <= -W/2   (3-D only)                     +y
  lateral_right    y >= +W/2   (3-D only)                     -y
  retaining        x_w <= x <= x_w + thickness, z <= h_w      -x
  gate             x >= x_gate  (preparation only)            -x
  back             x <= 0                                     +x

Contact at a node with velocity v (after the internal and body forces), outward unit
normal n of the material side:  v_n = v.n. If v_n < 0 (approaching the wall) the normal
component is removed and the tangential one reduced by Coulomb friction,
    v_t' = v_t max(0, 1 - mu |v_n| / |v_t|),
i.e. the tangential impulse is at most mu times the normal impulse (Bardenhagen-type
node contact against a rigid body). If v_n >= 0 the node separates freely.
The momentum m (v_before - v_after) removed at a node is the impulse the material exerts
ON the wall during the step; summed per wall it gives the wall force (force by the
material on the wall), and on the retaining wall it is binned by node height into the
pressure profile.

Bodies geometry (``geometry.kind = "bodies"``, 2-D plane strain in x-z, ``mpm.kernels``
``step_bodies``): the same node rule relative to a moving rigid wall,
:func:`moving_wall_contact`, on

  body             nodes constrained                          normal (into material)
  cylinder         |x - c| >= R (on or beyond the shell)      -(x - c)/|x - c|
  plane (fixed)    (x - p).n <= 0 (on or behind the face)     n

with the wall velocity at the node v_w = s(t) omega y_hat x (x - c) (cylinder; 0 for a
plane) and the impulse m (v - v') summed per body into force, torque and power.
"""

import taichi as ti

from granbench.cases.walls import CHUTE_WALLS, wall

N_WALLS = len(CHUTE_WALLS)
BASE = wall("base").id
LAT_LEFT = wall("lateral_left").id
LAT_RIGHT = wall("lateral_right").id
RETAINING = wall("retaining").id
GATE = wall("gate").id
BACK = wall("back").id
assert sorted(w.id for w in CHUTE_WALLS) == list(range(N_WALLS)), "wall ids must be 0..N-1"


@ti.func
def coulomb_contact(v, nrm, mu):
    """Velocity after frictional contact with a rigid wall of inward normal nrm."""
    vn = v.dot(nrm)
    out = v
    if vn < 0.0:
        vt = v - vn * nrm
        vtn = vt.norm()
        scale = 0.0
        if vtn > 1e-300:
            scale = ti.max(0.0, 1.0 - mu * (-vn) / vtn)
        out = vt * scale
    return out


@ti.func
def moving_wall_contact(v, vw, nrm, mu):
    """Velocity after frictional contact with a rigid wall moving at ``vw`` (inward normal
    nrm): the rule of :func:`coulomb_contact` applied to the relative velocity v − vw,
        v' = vw + coulomb_contact(v − vw, nrm, mu)   if (v − vw)·nrm < 0,
        v' = v                                       otherwise (exactly: no rounding),
    i.e. the normal part of the approach is removed and the tangential slip reduced by at
    most mu times the normal velocity change, relative to the wall."""
    vr = v - vw
    out = v
    if vr.dot(nrm) < 0.0:
        out = vw + coulomb_contact(vr, nrm, mu)
    return out
