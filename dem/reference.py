"""Slow, obvious twins of the force kernels (pure Python/NumPy), for the tests.

Same contact law as :mod:`dem.law`, written with vectors and a double loop; the contact geometry of
:mod:`dem.geometry` written plainly (a sphere obstacle's through :func:`cases.bodies.clearance`, the
loader's t = 0 overlap test).
"""

from __future__ import annotations

import math

import numpy as np


def contact_law(delta, n, v, h, meff, kn, ks, beta, mu, dt):
    """Force on body i (normal n from i to the other body, v = relative contact
    velocity of i) and the updated spring; see dem.law for the convention."""
    vn = float(v @ n)
    fn = kn * delta + 2 * beta * math.sqrt(meff * kn) * vn
    if fn <= 0:
        return np.zeros(3), np.zeros(3), 0.0
    vt = v - vn * n
    h = np.array(h, float)
    if h @ h > 0:
        hp = h - (h @ n) * n
        if hp @ hp > 0:
            h = hp * math.sqrt((h @ h) / (hp @ hp))
        else:
            h = hp
    h = h + vt * dt
    ft = -ks * h - 2 * beta * math.sqrt(meff * ks) * vt
    if np.linalg.norm(ft) > mu * fn:
        ft = ft * (mu * fn / np.linalg.norm(ft))
        h = -ft / ks
    return ft - fn * n, h, fn


def forces(pos, vel, omega, radius, mass, hist_pairs, walls, whist, kn, ks, beta, mu, gravity, dt):
    """All-pairs forces, torques, updated histories and force on each wall.

    ``hist_pairs``: dict (i, j) → spring (i < j); ``walls``: list of
    (point, normal, friction) planes (unbounded). Returns
    (force, torque, new_hist_pairs, new_whist, wall_force (nw, 3)).
    """
    n = len(pos)
    F = mass[:, None] * np.asarray(gravity)[None, :]
    T = np.zeros((n, 3))
    newh = {}
    for i in range(n):
        for j in range(i + 1, n):
            d = pos[j] - pos[i]
            dist = np.linalg.norm(d)
            delta = radius[i] + radius[j] - dist
            if delta <= 0:
                continue
            nn = d / dist
            v = vel[i] - vel[j] + np.cross(radius[i] * omega[i] + radius[j] * omega[j], nn)
            meff = mass[i] * mass[j] / (mass[i] + mass[j])
            f, h, _ = contact_law(delta, nn, v, hist_pairs.get((i, j), np.zeros(3)), meff, kn, ks, beta, mu, dt)
            newh[(i, j)] = h
            F[i] += f
            F[j] -= f
            T[i] += radius[i] * np.cross(nn, f)
            T[j] += radius[j] * np.cross(nn, f)
    nwh = np.zeros_like(whist)
    WF = np.zeros((len(walls), 3))
    for w, (p0, nw_, muw) in enumerate(walls):
        nw_ = np.asarray(nw_, float)
        for i in range(n):
            s = float((pos[i] - p0) @ nw_)
            if not (0 < s < radius[i]):
                continue
            nn = -nw_
            v = vel[i] + np.cross(radius[i] * omega[i], nn)
            f, h, _ = contact_law(radius[i] - s, nn, v, whist[i, w], mass[i], kn, ks, beta, muw, dt)
            nwh[i, w] = h
            F[i] += f
            T[i] += radius[i] * np.cross(nn, f)
            WF[w] -= f
    return F, T, newh, nwh, WF


def body_contacts(pos, vel, omega, radius, mass, walls, t, kn, ks, beta, dt=0.0):
    """Force and torque on each grain from moving body primitives, written plainly (a twin of the
    primitive loop of :func:`dem.accumulate.gather` for panels, two-sided panels, cylinder shells and spheres,
    with the body's velocity at the contact point), with fresh tangential springs (``dt`` = 0
    gives the dashpot-only tangential force). ``walls``: :class:`dem.system.Wall` in their t = 0
    pose; the pose at ``t`` follows :mod:`cases.bodies` (Rodrigues rotation, travel).

    Returns (F (N, 3), T (N, 3), force on each wall (nw, 3), torque on each wall about its centre
    (nw, 3), power each wall gives the grains (nw,)).
    """
    from granbench.cases import bodies as cb  # noqa: PLC0415 — the Python motion formulas

    n, nw = len(pos), len(walls)
    F, T = np.zeros((n, 3)), np.zeros((n, 3))
    WF, WT, WP = np.zeros((nw, 3)), np.zeros((nw, 3)), np.zeros(nw)
    for w, wall in enumerate(walls):
        nrm0, u0, v0 = wall.axes()
        c0 = np.asarray(wall.centre if wall.centre is not None else wall.point, float)
        p0 = np.asarray(wall.point, float)
        axis = np.asarray(wall.axis, float) / np.linalg.norm(wall.axis)
        sf, tr = cb.speed_factor(t, wall.start, wall.ramp), cb.travel(t, wall.start, wall.ramp)
        if wall.motion == "rotation":
            ang = wall.omega * tr
            p, c = cb.rotate(p0, c0, axis, ang), c0
            nrm, u, v = (cb.rotate(x, np.zeros(3), axis, ang) for x in (nrm0, u0, v0))
            om, vlin = sf * wall.omega * axis, np.zeros(3)
        elif wall.motion == "translation":
            d = np.asarray(wall.velocity, float) * tr
            p, c, nrm, u, v = p0 + d, c0 + d, nrm0, u0, v0
            om, vlin = np.zeros(3), sf * np.asarray(wall.velocity, float)
        else:
            p, c, nrm, u, v, om, vlin = p0, c0, nrm0, u0, v0, np.zeros(3), np.zeros(3)
        for i in range(n):
            r = pos[i] - p
            if wall.shape == "sphere":
                prim = cb.Primitive(-1, "sphere", p, nrm, u, v, (0.0, 0.0, 0.0, 0.0), radius=wall.radius)
                gap = float(cb.clearance(prim, pos[i])[0])
                if gap >= radius[i] or gap + wall.radius == 0.0:
                    continue
                nn, dist = -r / np.linalg.norm(r), gap      # the contact point: on its surface, gap from the centre
            elif wall.shape == "cylinder":
                s = r @ nrm
                if not 0.0 <= s <= wall.umax:
                    continue
                radial = r - s * nrm
                rho = np.linalg.norm(radial)
                gap = wall.radius - rho
                if gap >= radius[i] or rho == 0.0:
                    continue
                nn, dist = radial / rho, gap
            else:
                a = float(np.clip(r @ u, wall.umin, wall.umax))
                b = float(np.clip(r @ v, wall.vmin, wall.vmax))
                closest = p + a * u + b * v
                d = pos[i] - closest
                dist = np.linalg.norm(d)
                on_face = a == r @ u and b == r @ v
                if dist >= radius[i] or dist == 0.0 or (on_face and r @ nrm <= 0 and not wall.two_sided):
                    continue
                nn = -d / dist
            xc = pos[i] + dist * nn
            vb = vlin + np.cross(om, xc - c)
            vrel = vel[i] + np.cross(radius[i] * omega[i], nn) - vb
            f, _, _ = contact_law(radius[i] - dist, nn, vrel, np.zeros(3), mass[i], kn, ks, beta, wall.friction, dt)
            F[i] += f
            T[i] += radius[i] * np.cross(nn, f)
            WF[w] -= f
            WT[w] -= np.cross(xc - c, f)
            WP[w] += f @ vb
    return F, T, WF, WT, WP
