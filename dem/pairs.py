"""Grain–grain contact forces: one slot per listed pair (pure numba, prange over pair chunks).

Each pair writes only its own slot (force, torque lever, rolling couple, springs), so there are no
atomics and no races; :mod:`dem.accumulate` gathers the slots per grain in a fixed order, so the
result does not depend on the thread count.
"""

from __future__ import annotations

import math

from numba import njit, prange

from .geometry import sphere_sphere
from .law import contact_law, hertz_stiffness, pair_constants, rolling_inertia, rolling_torque


@njit(cache=True, inline="always")
def release_pair(hist, force, torque, rtorque, rhist, p, rolling):
    """Pair ``p`` out of contact: its force slots and springs (the :class:`dem.records.Pairs` arrays) to zero."""
    for k in range(3):
        hist[p, k] = 0.0
        force[p, k] = 0.0
        torque[p, k] = 0.0
    if rolling != 0:
        for k in range(3):
            rtorque[p, k] = 0.0
        if rolling == 2:
            for k in range(3):
                rhist[p, k] = 0.0


@njit(cache=True, parallel=True)
def pair_forces(grains, pairs, law, dt_hist, dt_step, chunk_ovl, period):
    """Force of every listed pair of :class:`dem.records.Pairs` on its first grain.

    ``pairs.force[p]`` is the force on ``pairs.i[p]`` (on ``pairs.j[p]`` its negative);
    ``pairs.torque[p] = n × F`` so that the torque on i is ``r_i·torque`` and on j ``r_j·torque``;
    ``pairs.hist`` (tangential springs) is updated in place (zeroed out of contact). Constants per
    pair of grain materials (:class:`dem.records.Law`, :func:`dem.law.pair_constants`); Hertz–Mindlin
    with R* = r_i r_j/(r_i + r_j). Rolling resistance (``law.rolling`` 1 or 2,
    :func:`dem.law.rolling_torque`): the couple on i in ``pairs.rtorque[p]``, the type-C spring in
    ``pairs.rhist[p]`` (k_r = k_t R*², C_r = 2 η_r √(I_r k_r)); with ``rolling`` 0 neither is touched.

    ``dt_hist`` (s): the springs' increment time (0: evaluate without stepping); ``dt_step`` (s): the
    integration step (type A's cap). ``chunk_ovl[c]`` ← the largest overlap / smaller diameter of
    pair chunk c. ``period`` = (L_x, L_y) (:class:`dem.records.Step`'s period_x, period_y): an L > 0
    makes that axis periodic, the branch vector by minimum image (dx − L·⌊dx / L + ½⌋), as
    :func:`dem.neighbours.build_pairs` found the pair; 0: not periodic.
    """
    period_x, period_y = period
    pos, vel, omega, radius, mass, mat = grains.pos, grains.vel, grains.omega, grains.radius, grains.mass, grains.mat
    # every array used inside the parallel loop is bound to a local here (dem.records: no record inside prange)
    pi, pj, hist, rhist = pairs.i, pairs.j, pairs.hist, pairs.rhist
    pforce, ptorque, prtorque = pairs.force, pairs.torque, pairs.rtorque
    kn_c, kn_m, ks_c, ks_m, gn_t, gt_t, mu_t = law.kn_c, law.kn_m, law.ks_c, law.ks_m, law.gn, law.gt, law.mu
    rmodel, hertz, mu_r, eta_r = law.rolling, law.law == 1, law.mu_r, law.eta_r
    npair = pi.shape[0]
    nchunk = chunk_ovl.shape[0]
    csize = (npair + nchunk - 1) // nchunk
    one = kn_c.shape[0] == 1   # one grain material: no material lookup (the same numbers)
    for c in prange(nchunk):
        chunk_ovl[c] = 0.0
        for p in range(c * csize, min(npair, (c + 1) * csize)):
            i = pi[p]
            j = pj[p]
            dx = pos[j, 0] - pos[i, 0]
            if period_x > 0.0:
                dx -= period_x * math.floor(dx / period_x + 0.5)
            dy = pos[j, 1] - pos[i, 1]
            if period_y > 0.0:
                dy -= period_y * math.floor(dy / period_y + 0.5)
            ri = radius[i]
            rj = radius[j]
            rs = ri + rj
            hit, delta, _, n = sphere_sphere(dx, dy, pos[j, 2] - pos[i, 2], rs)
            if not hit:
                release_pair(hist, pforce, ptorque, prtorque, rhist, p, rmodel)
                continue
            nx, ny, nz = n
            # relative velocity of i's contact point with respect to j's
            wx = ri * omega[i, 0] + rj * omega[j, 0]
            wy = ri * omega[i, 1] + rj * omega[j, 1]
            wz = ri * omega[i, 2] + rj * omega[j, 2]
            v = (vel[i, 0] - vel[j, 0] + (wy * nz - wz * ny),
                 vel[i, 1] - vel[j, 1] + (wz * nx - wx * nz),
                 vel[i, 2] - vel[j, 2] + (wx * ny - wy * nx))
            mi = mass[i]
            mj = mass[j]
            meff = mi * mj / (mi + mj)
            a = 0 if one else mat[i]
            b = 0 if one else mat[j]
            kn, ks, gn, gt, mu = pair_constants(kn_c, kn_m, ks_c, ks_m, gn_t, gt_t, mu_t, a, b, meff)
            if hertz:
                kn, ks = hertz_stiffness(kn, ks, ri * rj / rs, delta)
            fx, fy, fz, hx, hy, hz, fn = contact_law(delta, n, v, (hist[p, 0], hist[p, 1], hist[p, 2]),
                                                     meff, kn, ks, gn, gt, mu, dt_hist)
            hist[p, 0] = hx
            hist[p, 1] = hy
            hist[p, 2] = hz
            pforce[p, 0] = fx
            pforce[p, 1] = fy
            pforce[p, 2] = fz
            # n × F (= n × F_t since the normal part is parallel to n)
            ptorque[p, 0] = ny * fz - nz * fy
            ptorque[p, 1] = nz * fx - nx * fz
            ptorque[p, 2] = nx * fy - ny * fx
            if rmodel != 0:
                rstar = ri * rj / rs
                ia, ir = rolling_inertia(mi, ri, mj, rj)
                kr = ks * rstar * rstar
                spring = (rhist[p, 0], rhist[p, 1], rhist[p, 2]) if rmodel == 2 else (0.0, 0.0, 0.0)
                mx, my, mz, kx, ky, kz = rolling_torque(
                    rmodel, n, (omega[i, 0] - omega[j, 0], omega[i, 1] - omega[j, 1], omega[i, 2] - omega[j, 2]),
                    spring, fn, mu_r, rstar, kr, eta_r * 2.0 * math.sqrt(ir * kr), ia, dt_hist, dt_step)
                prtorque[p, 0] = mx
                prtorque[p, 1] = my
                prtorque[p, 2] = mz
                if rmodel == 2:
                    rhist[p, 0] = kx
                    rhist[p, 1] = ky
                    rhist[p, 2] = kz
            o = delta / (2.0 * min(ri, rj))
            if o > chunk_ovl[c]:
                chunk_ovl[c] = o
