"""Velocity-Verlet integration of translation and rotation: the only place grains move (numba).

One step: ``kick_drift`` (v += ½dt F/m, ω += ½dt T/I, x += dt v), then the forces at the new
positions (evaluated with the half-step velocities, the usual DEM choice for the dashpots), then the
second half kick. Inside the compiled loop the second half kick of one step, the first of the next
and its drift are done in one pass right after each grain's force (:func:`kick_one` with h = dt and
:func:`drift_one`, called from :func:`dem.accumulate.gather`); :func:`kick` is the stand-alone second
half kick. Spheres are isotropic (I = 2/5 m r²), so no orientation is needed; ``inv_inertia = 0``
locks the rotation of a grain. Inactive (removed) grains are left untouched. Arguments are
:class:`dem.records.Grains`; dt in s.
"""

from __future__ import annotations

import math

from numba import njit, prange


@njit(cache=True, inline="always")
def kick_one(vel, omega, inv_mass, inv_inertia, i, f, t, h):
    """v_i += h F/m, ω_i += h T/I for the force ``f`` (N) and torque ``t`` (N·m) tuples, h in s
    (arrays, not the record: see :mod:`dem.records` on writes inside parallel loops)."""
    a = h * inv_mass[i]
    b = h * inv_inertia[i]
    vel[i, 0] += a * f[0]
    vel[i, 1] += a * f[1]
    vel[i, 2] += a * f[2]
    omega[i, 0] += b * t[0]
    omega[i, 1] += b * t[1]
    omega[i, 2] += b * t[2]


@njit(cache=True, inline="always")
def drift_one(pos, vel, pb, i, dt):
    """x_i += dt v_i; returns |x_i − x_build|² (m²), ``pb`` the positions at the last neighbour rebuild."""
    pos[i, 0] += dt * vel[i, 0]
    pos[i, 1] += dt * vel[i, 1]
    pos[i, 2] += dt * vel[i, 2]
    dx = pos[i, 0] - pb[i, 0]
    dy = pos[i, 1] - pb[i, 1]
    dz = pos[i, 2] - pb[i, 2]
    return dx * dx + dy * dy + dz * dz


@njit(cache=True, parallel=True)
def kick_drift(grains, dt, chunk_disp):
    """First half kick and drift of every active grain; ``chunk_disp[c]`` ← the largest |x − x_build|
    (m) in grain chunk c (the caller takes the maximum)."""
    n = grains.pos.shape[0]
    nchunk = chunk_disp.shape[0]
    csize = (n + nchunk - 1) // nchunk
    h = 0.5 * dt
    pos, vel, omega, force, torque, active = grains.pos, grains.vel, grains.omega, grains.force, grains.torque, grains.active
    inv_mass, inv_inertia, pb = grains.inv_mass, grains.inv_inertia, grains.pos_build
    for c in prange(nchunk):
        m = 0.0
        for i in range(c * csize, min(n, (c + 1) * csize)):
            if not active[i]:
                continue
            kick_one(vel, omega, inv_mass, inv_inertia, i, (force[i, 0], force[i, 1], force[i, 2]),
                     (torque[i, 0], torque[i, 1], torque[i, 2]), h)
            d2 = drift_one(pos, vel, pb, i, dt)
            if d2 > m:
                m = d2
        chunk_disp[c] = math.sqrt(m)


@njit(cache=True, parallel=True)
def kick(grains, dt, nchunk):
    """Second half kick of every active grain: v += ½dt F/m, ω += ½dt T/I."""
    n = grains.vel.shape[0]
    csize = (n + nchunk - 1) // nchunk
    h = 0.5 * dt
    vel, omega, force, torque, active = grains.vel, grains.omega, grains.force, grains.torque, grains.active
    inv_mass, inv_inertia = grains.inv_mass, grains.inv_inertia
    for c in prange(nchunk):
        for i in range(c * csize, min(n, (c + 1) * csize)):
            if not active[i]:
                continue
            kick_one(vel, omega, inv_mass, inv_inertia, i, (force[i, 0], force[i, 1], force[i, 2]),
                     (torque[i, 0], torque[i, 1], torque[i, 2]), h)
