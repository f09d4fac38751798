"""Saved DEM state: a checkpoint's state file (:func:`save_state`, :func:`load_state`) and the checks of
it and of a cached packing before use (issue 24).

Nothing of either is used before every array's dtype and shape (against the system built for the
case: grain count, walls, chunks, pressure bins, rolling springs), its index ranges (the pair list:
``pstart`` from 0, never decreasing, ending at the pair count; ``pair_i`` its rows; ``pair_j`` in
[0, n), above i and increasing within a row; grain materials below the material count) and its
values (finite where the kernels read them) are checked, and the scalars JSON parsed and typed.
A file that fails raises :class:`cases.checkpoint.CheckpointError` (state) or
:class:`cases.integrity.IntegrityError` (packing) naming the array and the rule; the caller then
discards it. The kernels therefore never see an index outside their arrays.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from granbench.cases.checkpoint import CheckpointError
from granbench.cases.integrity import IntegrityError, need_array, need_csr, need_index, need_json_scalars, read_npz

# arrays indexed by grain whose rows the kernels read for active grains only (an inactive grain
# may have left the domain with a non-finite position)
ACTIVE_ROWS = ("pos", "pos_build", "vel", "omega", "force", "torque", "whist", "whist_roll")
PAIR_ARRAYS = ("pstart", "pair_i", "pair_j", "hist", "rhist")
# arrays fixed by the case and its packing: a checkpoint of the model must carry them bitwise
SAME_AS_BUILT = ("radius", "mass", "mat", "inv_mass", "inv_inertia", "gravity")
BIG = float(2 ** 62)


def scalar_spec(n: int) -> dict:
    """Types and ranges of :attr:`dem.system.System.scalars` for ``n`` grains."""
    inf = math.inf
    return {"time": ("float", 0.0, inf), "steps": ("int", 0, BIG), "rebuilds": ("int", 0, BIG),
            "acc_time": ("float", 0.0, inf), "max_overlap": ("float", 0.0, inf),
            "lost_mass": ("float", 0.0, inf), "lost_count": ("int", 0, n)}


def read_state(system, path, same=()) -> tuple[dict, dict, dict]:
    """(arrays, system scalars, extra scalars) of the state file ``path`` (dem.solver.save_state) for
    ``system``, every check passed; ``same``: names of arrays that must equal the system's bitwise.
    CheckpointError naming the file otherwise; ``system`` is not touched."""
    name = Path(path).name
    try:
        z = read_npz(path, max_bytes=_max_bytes(system))
        arrays, scalars, extra = _check_state(system, z, same)
    except IntegrityError as e:
        raise CheckpointError(f"{name}: {e}") from None
    return arrays, scalars, extra


def _max_bytes(system) -> int:
    """The most a state of ``system`` may hold: its own arrays and a pair list of at most 64 pairs per
    grain (a grain touches at most about a dozen others), plus 1 MiB."""
    fixed = sum(a.nbytes for k, a in system.state.arrays().items() if k not in PAIR_ARRAYS)
    return int(fixed + 64 * max(system.n, 1) * (4 + 4 + 48 + 8) + (1 << 20))


def _check_state(system, z: dict, same) -> tuple[dict, dict, dict]:
    ref = system.state.arrays()
    want = set(ref) | {"scalars"}
    if set(z) != want:
        missing, unknown = sorted(want - set(z)), sorted(set(z) - want)
        raise IntegrityError("; ".join(filter(None, (f"arrays missing: {missing}" if missing else "",
                                                     f"unknown arrays: {unknown}" if unknown else ""))))
    n = system.n
    act = need_array(z, "active", np.bool_, (n,))
    for k, a in ref.items():
        if k in PAIR_ARRAYS or k == "active":
            continue
        need_array(z, k, a.dtype, a.shape, finite=act if k in ACTIVE_ROWS else None)
    need_index("mat", z["mat"], 0, system.law.kn_c.shape[0])
    for k in same:
        if not np.array_equal(z[k], ref[k]):
            raise IntegrityError(f"array {k!r} differs from the case's own (a state of another packing)")
    if n and not (z["radius"] > 0).all():
        raise IntegrityError("array 'radius' holds a radius ≤ 0")
    pair_i = need_array(z, "pair_i", np.int32, (None,))
    npair = pair_i.shape[0]
    pair_j = need_array(z, "pair_j", np.int32, (npair,))
    pstart = need_array(z, "pstart", np.int64, (n + 1,))
    need_csr(n, pstart, pair_j, pair_i)
    both = act[pair_i] & act[pair_j]
    need_array(z, "hist", np.float64, (npair, 3), finite=both)
    spring = system.rmodel == 2
    need_array(z, "rhist", np.float64, (npair if spring else 0, 3), finite=both if spring else None)
    sc = z["scalars"]
    if sc.dtype.kind != "U" or sc.shape != ():
        raise IntegrityError("'scalars' is not a JSON text")
    try:
        d = json.loads(str(sc))
    except (ValueError, RecursionError) as e:
        raise IntegrityError(f"'scalars' is not valid JSON ({e})") from None
    if not isinstance(d, dict):
        raise IntegrityError("'scalars' is not a JSON object")
    spec = scalar_spec(n)
    missing = [k for k in spec if k not in d]
    if missing:
        raise IntegrityError(f"'scalars' misses {missing}")
    scalars = need_json_scalars({k: d[k] for k in spec}, spec, "'scalars'")
    extra = {k: v for k, v in d.items() if k not in spec}
    arrays = {k: np.ascontiguousarray(v) for k, v in z.items() if k != "scalars"}
    return arrays, dict(scalars), extra


def check_model_extra(extra) -> dict:
    """The DemModel's extra scalars: exactly {"peak": [force N, time s]}, finite numbers."""
    peak = extra.get("peak") if isinstance(extra, dict) else None
    if set(extra or {}) != {"peak"} or not isinstance(peak, list) or len(peak) != 2 or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in peak):
        raise IntegrityError(f"'scalars' extra {extra!r} is not {{'peak': [force, time]}} with finite numbers")
    return extra


# ------------------------------------------------------------------ packing cache
def check_packing(data: dict, n_walls: int, spring: bool, r_range: tuple[float, float]) -> str | None:
    """Why the cached packing ``data`` (arrays + parsed ``meta``) cannot be used for a case whose
    settle system has ``n_walls`` walls, type-C rolling springs or not, and radii in ``r_range`` (m),
    or None: pos, vel, omega (n, 3) and radius (n,) float64, finite, radii within the range; the
    settled pair list (pstart (n + 1,) int64, pair_j int32, hist (pairs, 3)) as :func:`need_csr`;
    whist (n, walls, 3); rhist and whist_roll exactly when the case has rolling springs; meta n = n."""
    try:
        pos = need_array(data, "pos", np.float64, (None, 3))
        n = pos.shape[0]
        if n == 0:
            raise IntegrityError("the packing has no grains")
        rad = need_array(data, "radius", np.float64, (n,))
        lo, hi = r_range
        if not ((rad >= lo * (1 - 1e-12)) & (rad <= hi * (1 + 1e-12))).all():
            raise IntegrityError(f"array 'radius' holds a radius outside [{lo:g}, {hi:g}] m")
        for k in ("vel", "omega"):
            need_array(data, k, np.float64, (n, 3))
        pstart = need_array(data, "pstart", np.int64, (n + 1,))
        pair_j = need_array(data, "pair_j", np.int32, (None,))
        need_csr(n, pstart, pair_j)
        need_array(data, "hist", np.float64, (pair_j.shape[0], 3))
        need_array(data, "whist", np.float64, (n, n_walls, 3))
        has_roll = "rhist" in data or "whist_roll" in data
        if has_roll != spring:
            raise IntegrityError("rolling springs " + ("missing" if spring else "present") + " for this case")
        if spring:
            need_array(data, "rhist", np.float64, (pair_j.shape[0], 3))
            need_array(data, "whist_roll", np.float64, (n, n_walls, 3))
        meta = data.get("meta")
        if not isinstance(meta, dict) or meta.get("n") != n:
            raise IntegrityError(f"its meta does not describe {n} grains")
    except IntegrityError as e:
        return str(e)
    return None


# ------------------------------------------------------------------ checkpoints
def save_state(system, path, extra=None):
    """Dump the loop state (arrays + scalars + walls' active flags) to ``path`` (.npz)."""
    st = system.state
    np.savez(path, scalars=json.dumps(dict(system.scalars, **(extra or {}))), **st.arrays())


def load_state(system, path, same=(), check_extra=None):
    """Restore a state written by :func:`save_state` into a System built with the same
    case (same particles and walls); returns the extra scalars. Every array and scalar is
    checked first (:func:`read_state`; ``same``: arrays that must equal the system's,
    ``check_extra(extra)``: the caller's check of the extra scalars): a file that does not fit
    raises :class:`cases.checkpoint.CheckpointError` and leaves ``system`` as it was."""
    arrays, scalars, extra = read_state(system, path, same=same)
    if check_extra is not None:
        try:
            check_extra(extra)
        except ValueError as e:
            raise CheckpointError(f"{Path(path).name}: {e}") from None
    system.state.update(arrays)
    system.scalars.update(scalars)
    system.rebuild_gather()
    return extra
