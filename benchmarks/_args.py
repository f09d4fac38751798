"""Argument types of the benchmark workloads' parsers: the counts of granbench/cli/options.py
(same rules, same messages). By the layer rules (tests/unit/test_import_rules.py) the
benchmarks import dem, mpm and the contract only, never granbench.cli, hence this copy."""

from __future__ import annotations

import argparse


def _at_least(lo: int):
    rule = f"must be an integer ≥ {lo}"

    def check(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            v = None
        if v is None or v < lo:
            raise argparse.ArgumentTypeError(f"{text!r} is not allowed: {rule}")
        return v
    check.__name__ = f"integer ≥ {lo}"
    return check


positive_int = _at_least(1)
nonneg_int = _at_least(0)


def at_most(check, hi, why: str):
    """``check`` (one of the types here) with an upper bound ``hi``: a count or a duration that would
    make a workload allocate or run without end is refused at parse time, naming the bound and why."""
    def bounded(text: str):
        v = check(text)
        if v > hi:
            raise argparse.ArgumentTypeError(f"{text!r} is not allowed: at most {hi:,} ({why})")
        return v
    bounded.__name__ = f"{check.__name__} ≤ {hi:,}"
    return bounded


# the workloads' bounds (benchmarks/README.md: dem-bed 0.78 kB per grain, an MPM point ≈ 0.5 kB)
MAX_GRAINS = 2_000_000          # dem-bed --n: 1.6 GB of state, as cases.limits.MAX_LATTICE_GRAINS
MAX_POINTS = 5_000_000          # mpm-collapse --particles: about 2.5 GB
MAX_STEPS = 10_000_000          # --steps, --profile, --warmup: 1e7 steps, hours of a 5 000-grain workload
MAX_THREADS = 1024
MAX_SECONDS = 3600.0            # --seconds: an hour per timed window
MAX_REPEAT = 100                # --repeat: timed windows
MAX_BUSY = 256                  # --busy: spinning processes


def positive_float(text: str) -> float:
    """A finite number > 0 (durations)."""
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not (v == v and v > 0 and v != float("inf")):
        raise argparse.ArgumentTypeError(f"{text!r} is not allowed: must be a finite number > 0")
    return v


grain_count = at_most(positive_int, MAX_GRAINS, "grains of the bed: 0.78 kB each")
point_count = at_most(positive_int, MAX_POINTS, "material points: about 0.5 kB each")
step_count = at_most(positive_int, MAX_STEPS, "steps of one window")
step_count0 = at_most(nonneg_int, MAX_STEPS, "steps")
thread_count = at_most(nonneg_int, MAX_THREADS, "threads")
window_seconds = at_most(positive_float, MAX_SECONDS, "seconds of one timed window")
repeat_count = at_most(positive_int, MAX_REPEAT, "timed windows")
busy_count = at_most(nonneg_int, MAX_BUSY, "spinning processes")
