"""Sample preparation: grain sizes, random placement without overlap, gravity
settling, and the cache of settled packings (``<results>/<case>/.packings/``, checked before use).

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
import os
import time
from pathlib import Path

import numpy as np
from numba import njit

from granbench.cases.grading import diameters_from_uniform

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
        d = diameters_from_uniform(rng.random(256), d_min, d_max, distribution)
        for di in d:
            di = float(di)
            mi = density * math.pi * (di * di * di) / 6.0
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
# A run's settled packings live beside its results, in <results>/<case>/.packings/ (the folder the
# driver hands the model: cases.driver.cache_folder), shared by that case's runs (sweep points, seeds,
# both keys) and removed by `granbench clean`. Every entry carries its own checksum and key and is
# checked before use (issue 24); one that fails is reported, removed and settled again. Only the
# benchmarks, which write no result, use the repository's .cache/dem_packings/.
CACHE_FORMAT = 1


def bench_cache_dir() -> Path:
    """``<repo root>/.cache/dem_packings`` (git-ignored): the benchmarks' packings (no result uses it)."""
    return Path(__file__).resolve().parent.parent / ".cache" / "dem_packings"


def cache_dir(folder=None) -> Path | None:
    """The cache folder, created: ``folder`` (a run's ``<results>/<case>/.packings``) or, without one,
    :func:`bench_cache_dir`; None (nothing is cached) when it is a symlink or not a folder."""
    d = Path(folder) if folder is not None else bench_cache_dir()
    try:
        if d.is_symlink():
            return None
        d.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    return d if d.is_dir() and not d.is_symlink() else None


def cache_blob(inputs: dict) -> str:
    """The canonical JSON of the packing inputs and of the DEM source (an edited contact law settles
    differently) that :func:`cache_key` hashes and every entry stores."""
    from . import SOURCE_HASH
    return json.dumps({"packing_version": PACKING_VERSION, "dem_source": SOURCE_HASH, **inputs},
                      sort_keys=True, default=float)


def cache_key(inputs: dict) -> str:
    """Hash (20 hex) of :func:`cache_blob`."""
    return hashlib.sha256(cache_blob(inputs).encode()).hexdigest()[:20]


def load_cached(key, folder=None, inputs=None, check=None, log=None):
    """The cached packing of ``key`` ({array name: array, "meta": dict}) or None. Nothing is used
    before it is checked: the file is read by :func:`cases.integrity.read_npz` (no object arrays,
    sizes bounded); its ``integrity`` record names this format and key, and the inputs whose hash the
    key is (exactly ``inputs``, when given); the SHA-256 of its arrays matches; ``check(data)`` (the
    caller's shapes, dtypes and index ranges: why not, or None) passes. An entry that fails is
    reported through ``log``, removed and None returned, so the caller settles it again."""
    from granbench.cases.integrity import IntegrityError, read_npz
    d = cache_dir(folder)
    p = d / f"{key}.npz" if d is not None else None
    if p is None or not os.path.lexists(p):
        return None
    data = None
    try:
        z = read_npz(p)
        why = _entry_problem(z, key, inputs)
        if why is None:
            data = {k: v for k, v in z.items() if k not in ("meta", "integrity")}
            data["meta"] = json.loads(str(z["meta"]))
            why = check(data) if check is not None else None
    except (IntegrityError, ValueError) as e:
        why = str(e)
    if why:
        (log or print)(f"packing: cache entry {p} is damaged ({why}): discarded, settling again")
        try:
            p.unlink()
        except OSError:
            pass
        return None
    return data


def _entry_problem(z: dict, key: str, inputs) -> str | None:
    from granbench.cases.integrity import arrays_digest
    rec = z.get("integrity")
    if rec is None or rec.dtype.kind != "U" or rec.shape != () or "meta" not in z:
        return "no integrity record (an entry without checksums is never used)"
    try:
        rec = json.loads(str(rec))
    except ValueError:
        return "its integrity record is not JSON"
    if not isinstance(rec, dict) or rec.get("format") != CACHE_FORMAT or rec.get("key") != key:
        return f"its integrity record is for another key or format ({str(rec)[:80]})"
    blob = rec.get("inputs")
    if not isinstance(blob, str) or (blob and hashlib.sha256(blob.encode()).hexdigest()[:20] != key):
        return "its recorded inputs do not hash to its key"
    if inputs is not None and blob != cache_blob(inputs):
        return "it was made for other inputs"
    if rec.get("sha256") != arrays_digest({k: v for k, v in z.items() if k != "integrity"}):
        return "checksum mismatch (the arrays changed after it was written)"
    return None


def save_cached(key, meta, folder=None, inputs=None, **arrays):
    """Write the packing ``arrays`` and ``meta`` (JSON) under ``key`` with their integrity record
    (format, key, the inputs' :func:`cache_blob`, SHA-256 of the arrays): a new file beside the entry
    (O_EXCL, never through a symlink), renamed over it. Returns its path, or None when there is no
    cache folder or the write failed (the run goes on uncached)."""
    from granbench.cases.integrity import arrays_digest
    d = cache_dir(folder)
    if d is None:
        return None
    members = {k: np.asanyarray(v) for k, v in arrays.items()}
    members["meta"] = np.asanyarray(json.dumps(meta))
    rec = {"format": CACHE_FORMAT, "key": key, "inputs": cache_blob(inputs) if inputs is not None else "",
           "sha256": arrays_digest(members)}
    p = d / f"{key}.npz"
    tmp = d / f".{key}.{os.getpid()}.{time.monotonic_ns()}.tmp"
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o644)
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, integrity=json.dumps(rec), **members)
        os.replace(tmp, p)
    except OSError:
        try:
            tmp.unlink()
        except OSError:
            pass
        return None
    return p
