"""Saved MPM state: a checkpoint's state file (:func:`save_state`, :func:`load_state`) and its checks
before use (issue 24).

Nothing of a state file reaches the Taichi kernels before every array's dtype and shape is checked
against the simulation built for the case (point count, dimension, the accumulator vector), the
values the kernels index with are in range (every active point finite and inside the grid's
domain [lo, hi], where the kernels would otherwise address nodes outside the grid; volumes and
masses > 0), the scalars typed and in range (time, dt > 0, step and lost-point counts) and the
model's extra JSON parsed. A file that fails raises :class:`cases.checkpoint.CheckpointError`
naming the array and the rule, and nothing is changed.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from granbench.cases.checkpoint import CheckpointError
from granbench.cases.integrity import IntegrityError, need_array, read_npz

POINT_ARRAYS = ("x", "v", "C", "sig", "syy", "vol", "mass")
FLOATS = {"time": 0.0, "mass_lost": 0.0, "imp_time": 0.0}      # name → lower bound (finite, ≥)
INTS = ("steps", "n_lost")


def save_state(sim, path, extra: dict | None = None):
    """Checkpoint the simulation state (NumPy .npz)."""
    s = sim.export_state()
    s = {k: (np.asarray(v) if v is not None else np.array([])) for k, v in s.items()}
    s["extra_json"] = np.array(json.dumps(extra or {}))
    np.savez(path, **s)


def read_state(sim, path) -> tuple[dict, dict]:
    """(state for :meth:`mpm.sim.MpmSim.import_state`, extra dict) of the file ``path`` for ``sim``,
    every check passed; CheckpointError naming the file otherwise (``sim`` is not touched)."""
    try:
        ref = sim.export_state()
        limit = sum(np.asarray(v).nbytes for v in ref.values() if v is not None) * 2 + (1 << 20)
        z = read_npz(path, max_bytes=limit)
        return _check(sim, ref, z)
    except IntegrityError as e:
        raise CheckpointError(f"{Path(path).name}: {e}") from None


def _check(sim, ref: dict, z: dict) -> tuple[dict, dict]:
    want = set(ref) | {"extra_json"}
    if set(z) != want:
        missing, unknown = sorted(want - set(z)), sorted(set(z) - want)
        raise IntegrityError("; ".join(filter(None, (f"arrays missing: {missing}" if missing else "",
                                                     f"unknown arrays: {unknown}" if unknown else ""))))
    n, dim = sim.n_particles, sim.dim
    act = need_array(z, "active", np.bool_, (n,))
    for k in POINT_ARRAYS:
        need_array(z, k, np.float64, np.shape(ref[k]), finite=act)
    if n and not ((z["vol"][act] > 0).all() and (z["mass"][act] > 0).all()):
        raise IntegrityError("an active point has a volume or mass ≤ 0")
    lo, hi = np.asarray(sim.cfg.lo, float), np.asarray(sim.cfg.hi, float)
    axes = range(1 if sim.cfg.periodic_x else 0, dim)
    x = z["x"][act]
    for d in axes:
        if x.size and (x[:, d].min() < lo[d] or x[:, d].max() > hi[d]):
            raise IntegrityError(f"array 'x' puts an active point outside the domain along axis {d} "
                                 f"([{lo[d]:g}, {hi[d]:g}] m)")
    x0 = z["x0"]
    if not (x0.shape == (0,) or x0.shape == (n, dim)) or x0.dtype != np.float64 or not np.isfinite(x0).all():
        raise IntegrityError(f"array 'x0' has shape {x0.shape} / dtype {x0.dtype} (empty or ({n}, {dim}) float64)")
    acc_ref = np.asarray(ref["acc"])
    need_array(z, "acc", acc_ref.dtype, acc_ref.shape)
    s = {k: z[k] for k in ("x", "v", "C", "sig", "syy", "vol", "mass", "active", "acc")}
    for k, lo_k in FLOATS.items():
        s[k] = _scalar(z, k, "f", lo_k)
    s["dt"] = _scalar(z, "dt", "f", 0.0)
    if not s["dt"] > 0:
        raise IntegrityError("'dt' must be > 0")
    for k in INTS:
        s[k] = int(_scalar(z, k, "i", 0))
    if s["n_lost"] > n:
        raise IntegrityError(f"'n_lost' = {s['n_lost']} exceeds the {n} points")
    s["x0"] = None if x0.size == 0 else x0
    ej = z["extra_json"]
    if ej.dtype.kind != "U" or ej.shape != ():
        raise IntegrityError("'extra_json' is not a JSON text")
    try:
        extra = json.loads(str(ej))
    except (ValueError, RecursionError) as e:
        raise IntegrityError(f"'extra_json' is not valid JSON ({e})") from None
    if not isinstance(extra, dict):
        raise IntegrityError("'extra_json' is not a JSON object")
    return s, extra


def _scalar(z, k, kind, lo):
    a = z[k]
    if a.shape != () or a.dtype.kind != kind or (kind == "f" and a.dtype != np.float64):
        raise IntegrityError(f"'{k}' is not a scalar of kind {kind!r} (shape {a.shape}, dtype {a.dtype})")
    v = a.item()
    if not (math.isfinite(v) and v >= lo):
        raise IntegrityError(f"'{k}' = {v!r} is not a finite number ≥ {lo:g}")
    return v


def check_model_extra(extra) -> dict:
    """The MpmModel's extra: exactly vmax_prev and vmax_row (finite numbers ≥ 0) and dts (a list of
    finite numbers > 0)."""
    def num(v, pos=False):
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        return ok and (v > 0 if pos else v >= 0)
    ok = (isinstance(extra, dict) and set(extra) == {"vmax_prev", "vmax_row", "dts"} and num(extra["vmax_prev"])
          and num(extra["vmax_row"]) and isinstance(extra["dts"], list) and all(num(v, True) for v in extra["dts"]))
    if not ok:
        raise IntegrityError(f"'extra_json' {str(extra)[:120]} is not {{vmax_prev, vmax_row ≥ 0, dts > 0}}")
    return extra


def load_state(sim, path, check_extra=None) -> dict:
    """Restore a checkpoint written by save_state into a sim built for the same case; returns the
    extra dict. Checked first (:func:`read_state`, and ``check_extra(extra)``): a file that does not
    fit raises CheckpointError and leaves ``sim`` as it was."""
    s, extra = read_state(sim, path)
    if check_extra is not None:
        try:
            check_extra(extra)
        except ValueError as e:
            raise CheckpointError(f"{Path(path).name}: {e}") from None
    sim.import_state(s)
    return extra
