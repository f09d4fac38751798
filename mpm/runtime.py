"""The one place in mpm/ that calls ``ti.init``.

Taichi keeps process-global state: it can be initialised once per process with one
architecture and one default float precision. ``init`` is idempotent: a second call
with the same settings is a no-op, a call with different settings raises, because the
kernels compiled so far would silently keep the old precision.
"""
from __future__ import annotations

import os

import numpy as np

_STATE: dict | None = None


def init(arch: str = "cpu", precision: str = "f64", threads: int | None = None, fast_math: bool = True) -> dict:
    """Initialise Taichi once. Returns the settings in force.

    arch: "cpu" or "gpu" (CUDA; falls back to an error if CUDA is absent).
    precision: "f64" or "f32" (default float type of all kernels and state arrays).
    threads: CPU worker threads (None: $GRANBENCH_MPM_THREADS, else the process's share of the cores
    among the granbench runs alive on this machine, cases/cores.py: all of them when it runs alone).
    fast_math: Taichi's fast-math code generation (``numerics.mpm.fast_math``; on by default, as in
    Taichi). With it LLVM contracts a·b + c into one FMA and reorders sums wherever the CPU allows,
    so the same run gives different last bits on a CPU with or without FMA or AVX-512 (a probe
    kernel: 57 % of 400 000 values differ from the IEEE build in the last bits); off, every
    operation is the IEEE one and a run gives the same bits on every x86-64 machine, at 5–10 % of
    the MPM's speed (docs/DECISIONS.md "Bitwise the same on every x86-64 machine").
    """
    global _STATE
    import taichi as ti

    if threads is None and os.environ.get("GRANBENCH_MPM_THREADS"):
        threads = int(os.environ["GRANBENCH_MPM_THREADS"])
    if threads is None and _STATE is None and arch == "cpu":
        # nothing fixes the count: this run's share of the cores among the granbench runs alive on the
        # machine (cases/cores.py; Taichi fixes its threads here, for the life of the process)
        from granbench.cases.cores import share, usable_cores
        n = share()
        threads = n if n < usable_cores() else None
    want = {"arch": arch, "precision": precision, "threads": threads, "fast_math": bool(fast_math)}
    if _STATE is not None:
        same = (_STATE["arch"] == arch and _STATE["precision"] == precision
                and _STATE["fast_math"] == bool(fast_math)
                and (threads is None or _STATE["threads"] == threads))
        if not same:
            raise RuntimeError(
                f"taichi already initialised with {_STATE}; cannot re-initialise with {want} "
                "in the same process (run each configuration in its own process)")
        return _STATE
    if arch not in ("cpu", "gpu"):
        raise ValueError(f"numerics.mpm.arch must be 'cpu' or 'gpu', got {arch!r}")
    if precision not in ("f64", "f32"):
        raise ValueError(f"numerics.mpm.precision must be 'f64' or 'f32', got {precision!r}")
    fp = ti.f64 if precision == "f64" else ti.f32
    kw = dict(default_fp=fp, default_ip=ti.i32, offline_cache=True, log_level=ti.WARN, fast_math=bool(fast_math))
    if arch == "cpu":
        if threads:
            kw["cpu_max_num_threads"] = int(threads)
        ti.init(arch=ti.cpu, **kw)
    else:
        ti.init(arch=ti.cuda, **kw)
    cfg = ti.lang.impl.current_cfg()
    _STATE = {
        "arch": arch,
        "precision": precision,
        "fast_math": bool(fast_math),
        "threads": int(getattr(cfg, "cpu_max_num_threads", 0) or 0),
        "threads_req": threads,
    }
    return _STATE


def state() -> dict | None:
    return _STATE


def np_float() -> type:
    """NumPy float type matching the initialised precision."""
    if _STATE is None:
        raise RuntimeError("granbench.mpm.runtime.init() has not been called")
    return np.float64 if _STATE["precision"] == "f64" else np.float32


def ti_float():
    import taichi as ti
    if _STATE is None:
        raise RuntimeError("granbench.mpm.runtime.init() has not been called")
    return ti.f64 if _STATE["precision"] == "f64" else ti.f32
