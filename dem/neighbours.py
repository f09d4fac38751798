"""Neighbour search: cell list → Verlet pair list with a skin, and its slow twin.

A pair (i < j) is listed when ``|x_i − x_j| < r_i + r_j + skin``; the list is
rebuilt when the largest displacement since the last build exceeds ``skin / 2``
(then no pair can have closed the skin gap unseen). Pairs are stored by i in CSR
form (``pstart``), j ascending within each i, so the tangential history can be
carried over to a new list by pair key (i, j). A second CSR (``gstart``,
``gidx``) lists, for every particle, the pairs it belongs to, for the race-free
per-particle force gather.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True)
def _cell_sort(pos, active, lo, h, nx, ny, nz):
    n = pos.shape[0]
    ncell = nx * ny * nz
    cell_of = np.empty(n, np.int64)
    counts = np.zeros(ncell + 1, np.int64)
    for i in range(n):
        if not active[i]:
            cell_of[i] = -1
            continue
        cx = min(nx - 1, max(0, int((pos[i, 0] - lo[0]) / h)))
        cy = min(ny - 1, max(0, int((pos[i, 1] - lo[1]) / h)))
        cz = min(nz - 1, max(0, int((pos[i, 2] - lo[2]) / h)))
        c = (cz * ny + cy) * nx + cx
        cell_of[i] = c
        counts[c + 1] += 1
    for c in range(ncell):
        counts[c + 1] += counts[c]
    cell_start = counts
    cursor = cell_start[:-1].copy()
    cell_pid = np.empty(cell_start[ncell], np.int64)
    for i in range(n):
        c = cell_of[i]
        if c >= 0:
            cell_pid[cursor[c]] = i
            cursor[c] += 1
    return cell_of, cell_start, cell_pid


@njit(cache=True, parallel=True)
def _scan(pos, radius, skin, cell_of, cell_start, cell_pid, nx, ny, nz, pstart, pair_j, fill, period):
    """Count (fill=False) or write (fill=True) the pairs of every particle i. ``period`` = (L_x, L_y):
    with L > 0 the cells wrap along that axis (≥ 3 cells tile the period exactly) and the distance
    is the minimum image, e − L·⌊e / L + ½⌋; 0: not periodic."""
    period_x, period_y = period
    n = pos.shape[0]
    counts = np.zeros(n, np.int64)
    for i in prange(n):
        c = cell_of[i]
        if c < 0:
            continue
        cx = c % nx
        cy = (c // nx) % ny
        cz = c // (nx * ny)
        k = 0
        if fill:
            k = pstart[i]
        m = 0
        for dz in range(-1, 2):
            z = cz + dz
            if z < 0 or z >= nz:
                continue
            for dy in range(-1, 2):
                y = cy + dy
                if period_y > 0.0:
                    y = (y + ny) % ny
                elif y < 0 or y >= ny:
                    continue
                for dx in range(-1, 2):
                    x = cx + dx
                    if period_x > 0.0:
                        x = (x + nx) % nx
                    elif x < 0 or x >= nx:
                        continue
                    cc = (z * ny + y) * nx + x
                    for q in range(cell_start[cc], cell_start[cc + 1]):
                        j = cell_pid[q]
                        if j <= i:
                            continue
                        ex = pos[j, 0] - pos[i, 0]
                        if period_x > 0.0:
                            ex -= period_x * np.floor(ex / period_x + 0.5)
                        ey = pos[j, 1] - pos[i, 1]
                        if period_y > 0.0:
                            ey -= period_y * np.floor(ey / period_y + 0.5)
                        ez = pos[j, 2] - pos[i, 2]
                        cut = radius[i] + radius[j] + skin
                        if ex * ex + ey * ey + ez * ez < cut * cut:
                            if fill:
                                pair_j[k + m] = j
                            m += 1
        counts[i] = m
        if fill:
            # insertion sort of i's partners: j ascending (pair key order)
            for a in range(k + 1, k + m):
                v = pair_j[a]
                b = a - 1
                while b >= k and pair_j[b] > v:
                    pair_j[b + 1] = pair_j[b]
                    b -= 1
                pair_j[b + 1] = v
    return counts


@njit(cache=True)
def _gather_csr(n, pstart, pair_i, pair_j):
    npair = pair_i.shape[0]
    gstart = np.zeros(n + 1, np.int64)
    for p in range(npair):
        gstart[pair_i[p] + 1] += 1
        gstart[pair_j[p] + 1] += 1
    for i in range(n):
        gstart[i + 1] += gstart[i]
    cursor = gstart[:-1].copy()
    gidx = np.empty(2 * npair, np.int32)
    for p in range(npair):
        i = pair_i[p]
        j = pair_j[p]
        gidx[cursor[i]] = p
        cursor[i] += 1
        gidx[cursor[j]] = p
        cursor[j] += 1
    return gstart, gidx


@njit(cache=True, parallel=True)
def carry_history(old_pstart, old_pair_j, old_hist, pstart, pair_j, hist):
    """Copy the tangential history of pairs present in both lists (key (i, j))."""
    n = pstart.shape[0] - 1
    for i in prange(n):
        a0 = old_pstart[i]
        a1 = old_pstart[i + 1]
        for p in range(pstart[i], pstart[i + 1]):
            j = pair_j[p]
            lo = a0
            hi = a1
            while lo < hi:                      # binary search, old j ascending
                mid = (lo + hi) // 2
                if old_pair_j[mid] < j:
                    lo = mid + 1
                else:
                    hi = mid
            if lo < a1 and old_pair_j[lo] == j:
                hist[p, 0] = old_hist[lo, 0]
                hist[p, 1] = old_hist[lo, 1]
                hist[p, 2] = old_hist[lo, 2]
            else:
                hist[p, 0] = 0.0
                hist[p, 1] = 0.0
                hist[p, 2] = 0.0


def build_pairs(pos, radius, active, skin, max_cells=None, period=None, period_y=None, exclude=None):
    """Verlet pair list of the active particles.

    ``period = (x0, L)``: periodic along x with period L from x0 (the positions must lie in
    [x0, x0 + L); :meth:`dem.system.System.rebuild` wraps them); pairs across the seam are found
    by minimum image. ``period_y = (y0, L)`` likewise along y. A periodic L must hold at least 3
    cells of the cut-off 2 r_max + skin (else one neighbour cell would be visited twice).
    ``exclude`` (N,) bool: pairs of two excluded particles are not listed (fixed grains: their
    mutual force acts on nothing). Returns ``(pstart, pair_i, pair_j, gstart, gidx)``:
    int64 CSR offsets by i, int32 pair indices (i < j, sorted by (i, j)), and the per-particle pair CSR.
    """
    n = pos.shape[0]
    act = active.astype(np.bool_)
    if not act.any():
        z = np.zeros(n + 1, np.int64)
        e = np.zeros(0, np.int32)
        return z, e, e.copy(), z.copy(), e.copy()
    p = pos[act]
    lo = p.min(axis=0) - 1e-9
    hi = p.max(axis=0) + 1e-9
    h = 2.0 * float(radius[act].max()) + skin
    lengths = [0.0, 0.0]
    for ax, per in enumerate((period, period_y)):
        if per is not None:
            x0, L = float(per[0]), float(per[1])
            if not L >= 3.0 * h:
                raise ValueError(f"a periodic length of {L:g} m along {'xy'[ax]} holds fewer than 3 neighbour cells "
                                 f"of {h:g} m (2 r_max + skin): make the domain longer")
            lo[ax], hi[ax] = x0, x0 + L
            lengths[ax] = L
    # cap the number of cells (a stray particle far away must not explode memory)
    max_cells = max_cells or max(64, 8 * int(act.sum()))
    while True:
        dims = np.maximum(1, np.floor((hi - lo) / h).astype(np.int64))
        if int(np.prod(dims)) <= max_cells or any(lengths[a] and dims[a] < 6 for a in range(2)):
            break
        h *= 1.5
    for a in range(2):
        if lengths[a] and dims[a] < 3:
            raise ValueError(f"a periodic length of {lengths[a]:g} m along {'xy'[a]} holds fewer than 3 neighbour cells")
    nx, ny, nz = (int(d) for d in dims)
    periods = (lengths[0], lengths[1])
    # cells of width h ≥ cut-off; the last cell along each axis absorbs the remainder
    cell_of, cell_start, cell_pid = _cell_sort(pos, act, lo, h, nx, ny, nz)
    dummy_start = np.zeros(n + 1, np.int64)
    dummy_j = np.zeros(0, np.int32)
    counts = _scan(pos, radius, skin, cell_of, cell_start, cell_pid, nx, ny, nz, dummy_start, dummy_j, False,
                   periods)
    pstart = np.zeros(n + 1, np.int64)
    np.cumsum(counts, out=pstart[1:])
    npair = int(pstart[-1])
    pair_j = np.empty(npair, np.int32)
    _scan(pos, radius, skin, cell_of, cell_start, cell_pid, nx, ny, nz, pstart, pair_j, True, periods)
    pair_i = np.repeat(np.arange(n, dtype=np.int32), counts)
    if exclude is not None and npair:
        keep = ~(exclude[pair_i] & exclude[pair_j])
        if not keep.all():
            pair_i, pair_j = pair_i[keep], pair_j[keep]
            counts = np.bincount(pair_i, minlength=n)
            pstart = np.zeros(n + 1, np.int64)
            np.cumsum(counts, out=pstart[1:])
    gstart, gidx = _gather_csr(n, pstart, pair_i, pair_j)
    return pstart, pair_i, pair_j, gstart, gidx


def brute_force_pairs(pos, radius, active, skin, period_x=0.0, period_y=0.0):
    """Slow twin: every active pair (i < j) with |x_i − x_j| < r_i + r_j + skin, as a set (with
    ``period_x``, ``period_y`` > 0, the minimum-image distance along x, y)."""
    idx = np.flatnonzero(np.asarray(active, bool))
    out = set()
    for a in range(len(idx)):
        i = idx[a]
        e = pos[idx[a + 1:]] - pos[i]
        if period_x:
            e[:, 0] -= period_x * np.floor(e[:, 0] / period_x + 0.5)
        if period_y:
            e[:, 1] -= period_y * np.floor(e[:, 1] / period_y + 0.5)
        d = np.sqrt((e ** 2).sum(axis=1))
        cut = radius[i] + radius[idx[a + 1:]] + skin
        for j in idx[a + 1:][d < cut]:
            out.add((int(i), int(j)))
    return out
