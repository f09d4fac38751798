"""Slow, obvious twins of the force kernels (pure Python/NumPy), for the tests.

Same contact law as :mod:`dem.contact`, written with vectors and a double loop.
"""

from __future__ import annotations

import math

import numpy as np


def contact_law(delta, n, v, h, meff, kn, ks, beta, mu, dt):
    """Force on body i (normal n from i to the other body, v = relative contact
    velocity of i) and the updated spring; see dem.contact for the convention."""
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
