"""Velocity-Verlet integration of translation and rotation (pure numba kernels).

One step: ``kick_drift`` (v += ½dt F/m, ω += ½dt T/I, x += dt v), then the forces
at the new positions (evaluated with the half-step velocities, the usual DEM
choice for the dashpots), then ``kick`` (v += ½dt F/m, ω += ½dt T/I). Spheres are
isotropic (I = 2/5 m r²), so no orientation is needed; ``inv_inertia = 0`` locks
the rotation of a particle. Inactive (removed) particles are left untouched.
"""

from __future__ import annotations

import math

from numba import njit, prange


@njit(cache=True, parallel=True)
def kick_drift(pos, vel, omega, force, torque, inv_mass, inv_inertia, active, dt, pos_build, chunk_disp):
    """First half kick and drift; ``chunk_disp[c]`` ← largest |x − x_build| in chunk c.

    Returns nothing; the caller takes ``chunk_disp.max()``.
    """
    n = pos.shape[0]
    nchunk = chunk_disp.shape[0]
    csize = (n + nchunk - 1) // nchunk
    h = 0.5 * dt
    for c in prange(nchunk):
        m = 0.0
        for i in range(c * csize, min(n, (c + 1) * csize)):
            if not active[i]:
                continue
            a = h * inv_mass[i]
            b = h * inv_inertia[i]
            for k in range(3):
                vel[i, k] += a * force[i, k]
                omega[i, k] += b * torque[i, k]
                pos[i, k] += dt * vel[i, k]
            dx = pos[i, 0] - pos_build[i, 0]
            dy = pos[i, 1] - pos_build[i, 1]
            dz = pos[i, 2] - pos_build[i, 2]
            d2 = dx * dx + dy * dy + dz * dz
            if d2 > m:
                m = d2
        chunk_disp[c] = math.sqrt(m)


@njit(cache=True, parallel=True)
def kick(vel, omega, force, torque, inv_mass, inv_inertia, active, dt, nchunk):
    """Second half kick: v += ½dt F/m, ω += ½dt T/I."""
    n = vel.shape[0]
    csize = (n + nchunk - 1) // nchunk
    h = 0.5 * dt
    for c in prange(nchunk):
        for i in range(c * csize, min(n, (c + 1) * csize)):
            if not active[i]:
                continue
            a = h * inv_mass[i]
            b = h * inv_inertia[i]
            for k in range(3):
                vel[i, k] += a * force[i, k]
                omega[i, k] += b * torque[i, k]
