"""Grid-node boundary conditions: Coulomb frictional contact with rigid planes.

Walls in the chute frame (DESIGN.md §2), each a half-space acting on the grid nodes that
lie on or beyond its face:

  id  wall             nodes constrained                          normal (into material)
  0   base             z <= 0                                     +z
  1   back wall        x <= 0                                     +x
  2   retaining wall   x_w <= x <= x_w + thickness, z <= h_w      -x
  3   gate             x >= x_gate  (preparation only)            -x
  4   lateral left     y <= -W/2   (3-D only)                     +y
  5   lateral right    y >= +W/2   (3-D only)                     -y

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
"""

import taichi as ti

N_WALLS = 6
BASE, BACK, RETAINING, GATE, LAT_LEFT, LAT_RIGHT = range(N_WALLS)
WALL_NAMES = ("base", "back", "retaining", "gate", "lateral_left", "lateral_right")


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
