"""Sample preparation: grain sizes, random placement without overlap, gravity
settling, and the cache of settled packings (``.cache/dem_packings/``).

The chute sample (issue 7): the number of grains is chosen so that their mass
matches the target ρs(1−n)·V of the sample box; they are placed at random
(random sequential addition, largest first) in the box behind the gate,
extended upwards as far as needed for a loose placement, and settled under
gravity normal to the base until the kinetic energy per mass falls below the
case's threshold. The achieved height and porosity are reported, not imposed
(as in the seed paper, the settled sample is a little taller than the box).
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from pathlib import Path

import numpy as np
from numba import njit

PACKING_VERSION = "1"      # bump when the placement or settling algorithm changes


# ------------------------------------------------------------------ sizes
def draw_diameters(rng, target_mass, d_min, d_max, distribution, density):
    """Diameters drawn i.i.d. until the total mass is closest to ``target_mass``.

    ``uniform_number``: d ~ U[d_min, d_max]. ``uniform_volume``: equal volume per
    size class, number density ∝ d⁻³ (inverse CDF on d⁻²).
    """
    out = []
    total = 0.0
    while True:
        u = rng.random(256)
        if distribution == "uniform_number":
            d = d_min + (d_max - d_min) * u
        elif distribution == "uniform_volume":
            a, b = d_min ** -2, d_max ** -2
            d = (a - u * (a - b)) ** -0.5
        else:
            raise ValueError(f"unknown size distribution {distribution!r}")
        for di in d:
            mi = density * math.pi * di ** 3 / 6.0
            if total + mi > target_mass:
                # keep it if that brings the mass closer to the target
                if total + mi - target_mass < target_mass - total:
                    out.append(di)
                return np.array(out)
            out.append(di)
            total += mi


# ------------------------------------------------------------------ placement
@njit(cache=True)
def _rsa(radii, lo, hi, seed, max_tries):
    """Random sequential addition in the box [lo, hi] (centres ≥ r from the faces)."""
    np.random.seed(seed)
    n = radii.shape[0]
    rmax = radii.max()
    h = 2.0 * rmax
    nx = max(1, int((hi[0] - lo[0]) / h))
    ny = max(1, int((hi[1] - lo[1]) / h))
    nz = max(1, int((hi[2] - lo[2]) / h))
    hx = (hi[0] - lo[0]) / nx
    hy = (hi[1] - lo[1]) / ny
    hz = (hi[2] - lo[2]) / nz
    head = -np.ones(nx * ny * nz, np.int64)
    nxt = -np.ones(n, np.int64)
    pos = np.zeros((n, 3))
    for i in range(n):
        r = radii[i]
        placed = False
        for _ in range(max_tries):
            x = lo[0] + r + np.random.random() * (hi[0] - lo[0] - 2 * r)
            y = lo[1] + r + np.random.random() * (hi[1] - lo[1] - 2 * r)
            z = lo[2] + r + np.random.random() * (hi[2] - lo[2] - 2 * r)
            cx = min(nx - 1, int((x - lo[0]) / hx))
            cy = min(ny - 1, int((y - lo[1]) / hy))
            cz = min(nz - 1, int((z - lo[2]) / hz))
            ok = True
            for dz in range(-1, 2):
                if not ok:
                    break
                zz = cz + dz
                if zz < 0 or zz >= nz:
                    continue
                for dy in range(-1, 2):
                    if not ok:
                        break
                    yy = cy + dy
                    if yy < 0 or yy >= ny:
                        continue
                    for dx in range(-1, 2):
                        xx = cx + dx
                        if xx < 0 or xx >= nx:
                            continue
                        j = head[(zz * ny + yy) * nx + xx]
                        while j >= 0:
                            ex = pos[j, 0] - x
                            ey = pos[j, 1] - y
                            ez = pos[j, 2] - z
                            rr = radii[j] + r
                            if ex * ex + ey * ey + ez * ez < rr * rr:
                                ok = False
                                break
                            j = nxt[j]
                        if not ok:
                            break
            if ok:
                pos[i, 0] = x
                pos[i, 1] = y
                pos[i, 2] = z
                c = (cz * ny + cy) * nx + cx
                nxt[i] = head[c]
                head[c] = i
                placed = True
                break
        if not placed:
            return pos, i
    return pos, n


def place_random(rng, radii, lo, hi, max_tries=100000):
    """Place spheres (largest first) at random without overlap in the box; returns
    (positions, radii) in placement order. Raises if the box is too full."""
    order = np.argsort(-radii, kind="stable")
    r = np.ascontiguousarray(radii[order])
    pos, k = _rsa(r, np.asarray(lo, float), np.asarray(hi, float), int(rng.integers(2 ** 31)), max_tries)
    if k < len(r):
        raise RuntimeError(f"random placement failed after {k} of {len(r)} spheres: box too small")
    return pos, r


def jittered_lattice(rng, radii, lo, hi, spacing, jitter):
    """Spheres on a simple cubic lattice of the given spacing filling [lo, hi] in x, y
    and growing in z, each displaced by up to ±jitter (must keep them apart)."""
    n = len(radii)
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    nx = int((hi[0] - lo[0] - spacing) // spacing) + 1
    ny = int((hi[1] - lo[1] - spacing) // spacing) + 1
    k = np.arange(n)
    ix, iy, iz = k % nx, (k // nx) % ny, k // (nx * ny)
    pos = lo + spacing * (0.5 + np.stack([ix, iy, iz], axis=1))
    pos += rng.uniform(-jitter, jitter, pos.shape)
    return pos


# ------------------------------------------------------------------ settling
def settle(system, ke_per_mass, min_time, max_time, check_every=200, progress=None):
    """Step until total translational KE / mass < ``ke_per_mass`` (after ``min_time``).

    Returns the settling time, s; raises RuntimeError after ``max_time``.
    """
    t0 = time.perf_counter()
    last, last_steps = t0, system.steps
    while True:
        system.step(check_every)
        kt, _ = system.kinetic_energy()
        m = system.active_mass()
        ke = kt / m if m > 0 else 0.0
        if system.time >= min_time and ke < ke_per_mass:
            return system.time
        if system.time > max_time:
            raise RuntimeError(f"settling did not reach KE/m < {ke_per_mass:g} J/kg within {max_time:g} s "
                               f"(KE/m = {ke:.3g} J/kg)")
        now = time.perf_counter()
        if progress is not None and now - last > 0.5:
            progress(system.time, max_time, system.steps, (system.steps - last_steps) / (now - last))
            last, last_steps = now, system.steps


def surface_height(pos, radius, lo_xy, hi_xy, cell):
    """Mean over a grid of columns (side ``cell``) of the highest grain top z + r, m."""
    nx = max(1, int((hi_xy[0] - lo_xy[0]) / cell))
    ny = max(1, int((hi_xy[1] - lo_xy[1]) / cell))
    ix = np.clip(((pos[:, 0] - lo_xy[0]) / (hi_xy[0] - lo_xy[0]) * nx).astype(int), 0, nx - 1)
    iy = np.clip(((pos[:, 1] - lo_xy[1]) / (hi_xy[1] - lo_xy[1]) * ny).astype(int), 0, ny - 1)
    top = np.full(nx * ny, np.nan)
    np.fmax.at(top, ix * ny + iy, pos[:, 2] + radius)
    return float(np.nanmean(top))


# ------------------------------------------------------------------ cache
def cache_dir() -> Path:
    """``<repo root>/.cache/dem_packings`` (git-ignored)."""
    root = Path(__file__).resolve().parent.parent
    d = root / ".cache" / "dem_packings"
    d.mkdir(parents=True, exist_ok=True)
    return d


def cache_key(inputs: dict) -> str:
    """Hash of the packing inputs and of the DEM source (an edited contact law settles differently)."""
    from . import SOURCE_HASH
    blob = json.dumps({"packing_version": PACKING_VERSION, "dem_source": SOURCE_HASH, **inputs},
                      sort_keys=True, default=float)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def load_cached(key):
    p = cache_dir() / f"{key}.npz"
    if not p.exists():
        return None
    with np.load(p, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    data["meta"] = json.loads(str(data["meta"]))
    return data


def save_cached(key, meta, **arrays):
    p = cache_dir() / f"{key}.npz"
    tmp = p.with_suffix(".tmp.npz")
    np.savez(tmp, meta=json.dumps(meta), **arrays)
    tmp.replace(p)
    return p
