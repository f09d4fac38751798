"""What every benchmark shares: timed windows of a stated minimum length, repeats with
min / median / max, and an optional competing load (``--busy K``).

A throughput figure is (work units) / (wall seconds) over one window; a window is
grown until it lasts at least ``min_seconds`` (default 5 s), so that one neighbour
rebuild, a page fault or a scheduler hiccup cannot move it by much. ``--busy K``
starts K processes that spin on a core each for the whole measurement (pure Python
busy loops, one per core), so that contention is measured, not guessed.
"""

from __future__ import annotations

import contextlib
import os
import statistics
import subprocess
import sys
import time

BUSY_CODE = "import time\nt=time.time()+3600\nwhile time.time()<t:\n    pass\n"


@contextlib.contextmanager
def busy(k: int):
    """Hold ``k`` cores busy (k spinning Python processes) inside the block."""
    procs = [subprocess.Popen([sys.executable, "-c", BUSY_CODE], stdin=subprocess.DEVNULL,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for _ in range(int(k))]
    try:
        if procs:
            time.sleep(0.5)             # let them reach their loops
        yield procs
    finally:
        for p in procs:
            p.kill()
        for p in procs:
            p.wait()


def window(step, units_per_call: float, min_seconds: float, calls: int = 1):
    """Call ``step(calls)`` repeatedly, doubling ``calls``, until one call lasts at least
    ``min_seconds``; returns dict(units, wall_s, cpu_s, calls) of that last call.

    ``step(n)`` does n units of work; ``units_per_call`` is the work per unit (e.g. the
    particle count, for particle-steps)."""
    while True:
        c0, t0 = time.process_time(), time.perf_counter()
        step(calls)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        if wall >= min_seconds:
            return {"units": units_per_call * calls, "wall_s": wall, "cpu_s": cpu, "calls": calls}
        calls = max(calls * 2, int(calls * 1.2 * min_seconds / max(wall, 1e-6)))


def summarize(rates: list[float]) -> dict:
    """min / median / max of a list of throughputs."""
    return {"min": min(rates), "median": statistics.median(rates), "max": max(rates), "n": len(rates)}


def load_avg() -> float:
    return os.getloadavg()[0]


def add_common_arguments(ap, positive_int, nonneg_int, positive_float, seconds=True):
    """--seconds (if the workload's window is grown to a length), --repeat, --busy."""
    if seconds:
        ap.add_argument("--seconds", type=positive_float, default=5.0,
                        help="minimum length of each timed window, s (default 5)")
    ap.add_argument("--repeat", type=positive_int, default=1, help="timed windows; min/median/max printed (default 1)")
    ap.add_argument("--busy", type=nonneg_int, default=0,
                    help="competing processes, each spinning on a core, during the measurement (default 0)")
