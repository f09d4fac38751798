"""Prescribed motion of boundary primitives, stepped inside the compiled loop (numba).

The same formulas as :mod:`cases.bodies` (speed factor, travel, Rodrigues rotation), written
for numba; tests/unit/test_bodies.py checks them against those. Input: :class:`dem.records.Motion`
(the t = 0 pose and each primitive's motion, by name); output: the current pose and velocities in
:class:`dem.records.Walls`.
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
def update_poses(t, motion, walls):
    """Set every moving primitive's pose and velocities at time ``t`` (s): :class:`dem.records.Motion`
    (the t = 0 pose and the motion) → :class:`dem.records.Walls` (point, normal, u, v, lin_vel,
    ang_vel, centre); fixed ones are left alone."""
    for w in range(motion.code.shape[0]):
        code = motion.code[w]
        if code == 0:
            continue
        sf = speed_factor(t, motion.start[w], motion.ramp[w])
        tr = travel(t, motion.start[w], motion.ramp[w])
        if code == 1:
            ax, ay, az, om = motion.axis[w, 0], motion.axis[w, 1], motion.axis[w, 2], motion.omega[w]
            th = om * tr
            s, c = sin_cos(th)
            rc, rp, rn, ru, rv = motion.ref_centre, motion.ref_point, motion.ref_normal, motion.ref_u, motion.ref_v
            cx, cy, cz = rc[w, 0], rc[w, 1], rc[w, 2]
            x, y, z = _rot(rp[w, 0] - cx, rp[w, 1] - cy, rp[w, 2] - cz, ax, ay, az, c, s)
            walls.point[w, 0], walls.point[w, 1], walls.point[w, 2] = cx + x, cy + y, cz + z
            walls.normal[w, 0], walls.normal[w, 1], walls.normal[w, 2] = _rot(rn[w, 0], rn[w, 1], rn[w, 2],
                                                                              ax, ay, az, c, s)
            walls.u[w, 0], walls.u[w, 1], walls.u[w, 2] = _rot(ru[w, 0], ru[w, 1], ru[w, 2], ax, ay, az, c, s)
            walls.v[w, 0], walls.v[w, 1], walls.v[w, 2] = _rot(rv[w, 0], rv[w, 1], rv[w, 2], ax, ay, az, c, s)
            for k in range(3):
                walls.lin_vel[w, k] = 0.0
                walls.ang_vel[w, k] = sf * om * motion.axis[w, k]
                walls.centre[w, k] = rc[w, k]
        else:
            for k in range(3):
                d = motion.velocity[w, k] * tr
                walls.point[w, k] = motion.ref_point[w, k] + d
                walls.lin_vel[w, k] = sf * motion.velocity[w, k]
                walls.ang_vel[w, k] = 0.0
                walls.centre[w, k] = motion.ref_centre[w, k] + d
