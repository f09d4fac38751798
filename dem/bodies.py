"""Prescribed motion of boundary primitives, stepped inside the compiled loop (numba).

The same formulas as :mod:`cases.bodies` (speed factor, travel, Rodrigues rotation), written
for numba; tests/unit/test_bodies.py checks them against those. Arrays, per primitive w:

* ``m_ref[w]`` (5, 3): the t = 0 pose — point, normal, u, v, centre;
* ``m_par[w]`` (10,): motion code (0 fixed, 1 rotation, 2 translation), unit axis (3),
  ω (rad/s), velocity V (3, m/s), start time (s), ramp time (s);
* outputs: the current pose ``w_point``, ``w_normal``, ``w_u``, ``w_v`` (nw, 3) and
  ``w_kin[w]`` (3, 3) = linear velocity, angular velocity vector, current centre.
"""

from __future__ import annotations

from numba import njit

from granbench.cases import detmath

# sin and cos of a body's angle every step: cases.detmath.sin_cos compiled (binary64 operations only,
# the same bits as the Python twin cases.bodies.rotate on every machine — libm's cos and sin are not)
sin_cos = njit(cache=True, inline="always")(detmath.sin_cos)


@njit(cache=True, inline="always")
def speed_factor(t, start, ramp):
    """s(t): 0 before ``start``, (t − start)/ramp during the ramp, 1 after (cases.bodies.speed_factor)."""
    if t <= start:
        return 0.0
    if ramp <= 0.0 or t >= start + ramp:
        return 1.0
    return (t - start) / ramp


@njit(cache=True, inline="always")
def travel(t, start, ramp):
    """∫₀ᵗ s dt (s): angle/ω or displacement/|V| (cases.bodies.travel)."""
    if t <= start:
        return 0.0
    if ramp <= 0.0:
        return t - start
    if t <= start + ramp:
        return 0.5 * (t - start) * (t - start) / ramp
    return 0.5 * ramp + (t - start - ramp)


@njit(cache=True, inline="always")
def _rot(x, y, z, ax, ay, az, c, s):
    """Rodrigues: rotate the vector (x, y, z) by the angle (cos c, sin s) about the unit axis a."""
    d = x * ax + y * ay + z * az
    return (x * c + (ay * z - az * y) * s + d * ax * (1.0 - c),
            y * c + (az * x - ax * z) * s + d * ay * (1.0 - c),
            z * c + (ax * y - ay * x) * s + d * az * (1.0 - c))


@njit(cache=True)
def update_poses(t, m_ref, m_par, w_point, w_normal, w_u, w_v, w_kin):
    """Set every moving primitive's pose and velocities at time ``t`` (s); fixed ones are left alone."""
    for w in range(m_par.shape[0]):
        code = int(m_par[w, 0])
        if code == 0:
            continue
        sf = speed_factor(t, m_par[w, 8], m_par[w, 9])
        tr = travel(t, m_par[w, 8], m_par[w, 9])
        if code == 1:
            ax, ay, az, om = m_par[w, 1], m_par[w, 2], m_par[w, 3], m_par[w, 4]
            th = om * tr
            s, c = sin_cos(th)
            cx, cy, cz = m_ref[w, 4, 0], m_ref[w, 4, 1], m_ref[w, 4, 2]
            x, y, z = _rot(m_ref[w, 0, 0] - cx, m_ref[w, 0, 1] - cy, m_ref[w, 0, 2] - cz, ax, ay, az, c, s)
            w_point[w, 0], w_point[w, 1], w_point[w, 2] = cx + x, cy + y, cz + z
            w_normal[w, 0], w_normal[w, 1], w_normal[w, 2] = _rot(m_ref[w, 1, 0], m_ref[w, 1, 1], m_ref[w, 1, 2],
                                                                  ax, ay, az, c, s)
            w_u[w, 0], w_u[w, 1], w_u[w, 2] = _rot(m_ref[w, 2, 0], m_ref[w, 2, 1], m_ref[w, 2, 2], ax, ay, az, c, s)
            w_v[w, 0], w_v[w, 1], w_v[w, 2] = _rot(m_ref[w, 3, 0], m_ref[w, 3, 1], m_ref[w, 3, 2], ax, ay, az, c, s)
            for k in range(3):
                w_kin[w, 0, k] = 0.0
                w_kin[w, 1, k] = sf * om * m_par[w, 1 + k]
                w_kin[w, 2, k] = m_ref[w, 4, k]
        else:
            for k in range(3):
                d = m_par[w, 5 + k] * tr
                w_point[w, k] = m_ref[w, 0, k] + d
                w_kin[w, 0, k] = sf * m_par[w, 5 + k]
                w_kin[w, 1, k] = 0.0
                w_kin[w, 2, k] = m_ref[w, 4, k] + d
