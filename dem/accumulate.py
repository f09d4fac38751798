"""Per-grain accumulation: the pairs' forces gathered, the primitives' contacts, gravity, the wall
and body sums and the pressure bins, then the grain's integration (pure numba, prange over grain
chunks).

Pair forces are already in their slots (:mod:`dem.pairs`) and a primitive's force on grain i
depends on grain i alone, so updating i right after its force is race-free: the kernel calls
:func:`dem.integrate.kick_one` / :func:`dem.integrate.drift_one` for it (``mode``). Sums over
grains go into per-chunk rows of :class:`dem.records.Sums`, summed by the caller in chunk order.
"""

from __future__ import annotations

import math

from numba import njit, prange

from .geometry import cylinder_inside, panel, sphere_outside
from .integrate import drift_one, kick_one
from .law import contact_law, hertz_stiffness, pair_constants, rolling_torque, wall_rolling_inertia

FORCES_ONLY, HALF_KICK, KICK_DRIFT = 0, 1, 2     # gather's ``mode``


@njit(cache=True, inline="always")
def release_wall(whist, wrhist, i, w, rolling):
    """Grain ``i`` out of contact with primitive ``w``: its springs (``Walls.hist``, ``Walls.rhist``) to zero."""
    for k in range(3):
        whist[i, w, k] = 0.0
    if rolling == 2:
        for k in range(3):
            wrhist[i, w, k] = 0.0


@njit(cache=True, parallel=True)
def gather(grains, pairs, walls, law, sums, gravity, dt_hist, acc_weight, dt, mode):
    """Total force and torque per grain: its pairs (gathered), the primitives (:class:`dem.records.Walls`),
    gravity (m/s²); then the integration ``mode``: FORCES_ONLY; HALF_KICK (v += ½dt F/m, ω += ½dt T/I);
    KICK_DRIFT (that half kick, the next step's half kick and its drift in one go: v += dt F/m,
    x += dt v, and ``chunk_disp[c]`` ← the largest |x − x_build| of chunk c).

    Primitives: a grain contacts one when :mod:`dem.geometry` says so; a moving primitive's velocity at
    the contact point x_c, v + ω × (x_c − centre), is subtracted from the grain's contact-point
    velocity. The grain uses its own material's (a, a) constants with m_eff = m and the primitive's
    friction ``walls.mu[w]``; Hertz against a rigid body: E*_w = 2 E*, G*_w = 2 G* (twice the pair
    values), R* = r_i. Rolling: ω_rel = ω_i − ω_body, I_A = I_i, I_r = I_i + m_i r_i², the type-C spring
    in ``walls.rhist[i, w]``; the body takes the couple −M into its torque and M·ω_body into its power.

    Chunk c adds ``acc_weight ×`` (force BY its grains ON primitive w) into ``wall_force[c, w]``;
    for a primitive with ``moments`` the torque (x_c − centre) × F_on_body into ``sums.wall_torque`` and
    the power F_on_grain · v_body(x_c) into ``sums.wall_power``; the normal force on
    ``sums.pressure_wall`` binned by the contact point's v into ``pressure[c, :]``;
    ``wall_ovl[c]`` ← the chunk's largest primitive overlap / diameter. ``dt_hist`` (s): the
    springs' increment; ``dt`` (s): the integration step.
    """
    # every array used inside the parallel loop is bound to a local here (dem.records: no record inside prange)
    pos, vel, omega, radius, mass = grains.pos, grains.vel, grains.omega, grains.radius, grains.mass
    force, torque, inv_mass, inv_inertia, pb = grains.force, grains.torque, grains.inv_mass, grains.inv_inertia, grains.pos_build
    active, mat = grains.active, grains.mat
    (w_point, w_normal, w_u, w_v, w_umin, w_umax, w_vmin, w_vmax, w_radius, w_mu, w_shape, w_two, w_moving, w_moments,
     w_active, w_lin, w_ang, w_centre, whist, wrhist) = walls
    wall_force, wall_torque, wall_power, pressure = sums.wall_force, sums.wall_torque, sums.wall_power, sums.pressure
    wall_ovl, chunk_disp = sums.wall_ovl, sums.chunk_disp
    pi, pforce, ptorque, prtorque, gstart, gidx = pairs.i, pairs.force, pairs.torque, pairs.rtorque, pairs.gstart, pairs.gidx
    kn_c, kn_m, ks_c, ks_m, gn_t, gt_t, mu_t = law.kn_c, law.kn_m, law.ks_c, law.ks_m, law.gn, law.gt, law.mu
    rmodel, hertz, mu_r, eta_r = law.rolling, law.law == 1, law.mu_r, law.eta_r
    n = pos.shape[0]
    nw = w_point.shape[0]
    nchunk = wall_ovl.shape[0]
    csize = (n + nchunk - 1) // nchunk
    one = kn_c.shape[0] == 1
    pwall, nbins = sums.pressure_wall, sums.nbins
    for c in prange(nchunk):
        wall_ovl[c] = 0.0
        dmax2 = 0.0
        i0 = c * csize
        i1 = min(n, i0 + csize)
        for i in range(i0, i1):
            if not active[i]:
                for k in range(3):
                    force[i, k] = 0.0
                    torque[i, k] = 0.0
                continue
            ri = radius[i]
            mi = mass[i]
            fx = mi * gravity[0]
            fy = mi * gravity[1]
            fz = mi * gravity[2]
            tx = 0.0
            ty = 0.0
            tz = 0.0
            for k in range(gstart[i], gstart[i + 1]):
                p = gidx[k]
                if pi[p] == i:
                    fx += pforce[p, 0]
                    fy += pforce[p, 1]
                    fz += pforce[p, 2]
                else:
                    fx -= pforce[p, 0]
                    fy -= pforce[p, 1]
                    fz -= pforce[p, 2]
                tx += ri * ptorque[p, 0]
                ty += ri * ptorque[p, 1]
                tz += ri * ptorque[p, 2]
            if rmodel != 0:     # the pairs' rolling couples: + on pairs.i, − on pairs.j
                for k in range(gstart[i], gstart[i + 1]):
                    p = gidx[k]
                    if pi[p] == i:
                        tx += prtorque[p, 0]
                        ty += prtorque[p, 1]
                        tz += prtorque[p, 2]
                    else:
                        tx -= prtorque[p, 0]
                        ty -= prtorque[p, 1]
                        tz -= prtorque[p, 2]
            am = 0 if one else mat[i]
            for w in range(nw):
                if not w_active[w]:
                    continue
                rx = pos[i, 0] - w_point[w, 0]
                ry = pos[i, 1] - w_point[w, 1]
                rz = pos[i, 2] - w_point[w, 2]
                shape = w_shape[w]          # dem.geometry.SHAPES: a new shape is a branch here
                bc = 0.0
                if shape == 1:
                    hit, delta, dist, n3 = cylinder_inside(rx, ry, rz, ri, w_normal, w_umax, w_radius, w)
                elif shape == 2:
                    hit, delta, dist, n3 = sphere_outside(rx, ry, rz, ri, w_radius, w)
                else:
                    hit, delta, dist, n3, bc = panel(rx, ry, rz, ri, w_normal, w_u, w_v, w_umin, w_umax, w_vmin, w_vmax,
                                                     w_two, w)
                if not hit:
                    release_wall(whist, wrhist, i, w, rmodel)
                    continue
                nx, ny, nz = n3
                wx = ri * omega[i, 0]
                wy = ri * omega[i, 1]
                wz = ri * omega[i, 2]
                vx = vel[i, 0] + (wy * nz - wz * ny)
                vy = vel[i, 1] + (wz * nx - wx * nz)
                vz = vel[i, 2] + (wx * ny - wy * nx)
                # contact point on the body's surface, its lever arm about the body centre, the body's velocity there
                cx = 0.0
                cy = 0.0
                cz = 0.0
                bvx = 0.0
                bvy = 0.0
                bvz = 0.0
                moving = w_moving[w] == 1
                moments = w_moments[w] == 1
                if moments:
                    cx = pos[i, 0] + dist * nx - w_centre[w, 0]
                    cy = pos[i, 1] + dist * ny - w_centre[w, 1]
                    cz = pos[i, 2] + dist * nz - w_centre[w, 2]
                bw = w_ang
                if moving:
                    bvx = w_lin[w, 0] + (bw[w, 1] * cz - bw[w, 2] * cy)
                    bvy = w_lin[w, 1] + (bw[w, 2] * cx - bw[w, 0] * cz)
                    bvz = w_lin[w, 2] + (bw[w, 0] * cy - bw[w, 1] * cx)
                    vx -= bvx
                    vy -= bvy
                    vz -= bvz
                kn, ks, gn, gt, _ = pair_constants(kn_c, kn_m, ks_c, ks_m, gn_t, gt_t, mu_t, am, am, mi)
                if hertz:    # a rigid body: E*, G* twice the pair values
                    kn, ks = hertz_stiffness(2.0 * kn, 2.0 * ks, ri, delta)
                cfx, cfy, cfz, hx, hy, hz, fn = contact_law(
                    delta, n3, (vx, vy, vz), (whist[i, w, 0], whist[i, w, 1], whist[i, w, 2]),
                    mi, kn, ks, gn, gt, w_mu[w], dt_hist)
                whist[i, w, 0] = hx
                whist[i, w, 1] = hy
                whist[i, w, 2] = hz
                fx += cfx
                fy += cfy
                fz += cfz
                tx += ri * (ny * cfz - nz * cfy)
                ty += ri * (nz * cfx - nx * cfz)
                tz += ri * (nx * cfy - ny * cfx)
                if rmodel != 0:
                    owx = omega[i, 0]
                    owy = omega[i, 1]
                    owz = omega[i, 2]
                    if moving:
                        owx -= bw[w, 0]
                        owy -= bw[w, 1]
                        owz -= bw[w, 2]
                    ii, ir = wall_rolling_inertia(mi, ri)
                    kr = ks * ri * ri
                    spring = (wrhist[i, w, 0], wrhist[i, w, 1], wrhist[i, w, 2]) if rmodel == 2 \
                        else (0.0, 0.0, 0.0)
                    rmx, rmy, rmz, kx, ky, kz = rolling_torque(
                        rmodel, n3, (owx, owy, owz), spring, fn, mu_r, ri, kr,
                        eta_r * 2.0 * math.sqrt(ir * kr), ii, dt_hist, dt)
                    if rmodel == 2:
                        wrhist[i, w, 0] = kx
                        wrhist[i, w, 1] = ky
                        wrhist[i, w, 2] = kz
                    tx += rmx
                    ty += rmy
                    tz += rmz
                    if moments:
                        wall_torque[c, w, 0] -= acc_weight * rmx
                        wall_torque[c, w, 1] -= acc_weight * rmy
                        wall_torque[c, w, 2] -= acc_weight * rmz
                    if moving:
                        wall_power[c, w] += acc_weight * (rmx * bw[w, 0] + rmy * bw[w, 1] + rmz * bw[w, 2])
                wall_force[c, w, 0] -= acc_weight * cfx
                wall_force[c, w, 1] -= acc_weight * cfy
                wall_force[c, w, 2] -= acc_weight * cfz
                if moments:
                    # torque of the force on the body (−cf) about its centre; power the body gives the grain
                    wall_torque[c, w, 0] -= acc_weight * (cy * cfz - cz * cfy)
                    wall_torque[c, w, 1] -= acc_weight * (cz * cfx - cx * cfz)
                    wall_torque[c, w, 2] -= acc_weight * (cx * cfy - cy * cfx)
                    wall_power[c, w] += acc_weight * (cfx * bvx + cfy * bvy + cfz * bvz)
                if w == pwall and nbins > 0:
                    # contact point height along v (its closest panel point), binned over [vmin, vmax]
                    k = int((bc - w_vmin[w]) / (w_vmax[w] - w_vmin[w]) * nbins)
                    if k < 0:
                        k = 0
                    if k >= nbins:
                        k = nbins - 1
                    pressure[c, k] += acc_weight * fn
                o = delta / (2.0 * ri)
                if o > wall_ovl[c]:
                    wall_ovl[c] = o
            force[i, 0] = fx
            force[i, 1] = fy
            force[i, 2] = fz
            torque[i, 0] = tx
            torque[i, 1] = ty
            torque[i, 2] = tz
            if mode == HALF_KICK:
                kick_one(vel, omega, inv_mass, inv_inertia, i, (fx, fy, fz), (tx, ty, tz), 0.5 * dt)
            elif mode == KICK_DRIFT:
                kick_one(vel, omega, inv_mass, inv_inertia, i, (fx, fy, fz), (tx, ty, tz), dt)
                e2 = drift_one(pos, vel, pb, i, dt)
                if e2 > dmax2:
                    dmax2 = e2
        if mode == KICK_DRIFT:
            chunk_disp[c] = math.sqrt(dmax2)
