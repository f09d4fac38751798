"""Argument types of the benchmark workloads' parsers: the counts of cases/cli/options.py
(same rules, same messages). By the layer rules (tests/unit/test_import_rules.py) the
benchmarks import dem, mpm and the contract only, never cases.cli, hence this copy."""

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


def positive_float(text: str) -> float:
    """A finite number > 0 (durations)."""
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not (v == v and v > 0 and v != float("inf")):
        raise argparse.ArgumentTypeError(f"{text!r} is not allowed: must be a finite number > 0")
    return v
