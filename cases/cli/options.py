"""Argument types and folder checks shared by every ``granbench`` command's parser.

Each type refuses what the option cannot mean (nan, inf, a count of 0 or less, a
negative time) at parse time, so argparse exits 2 with a message that names the
option and the value, e.g.::

    granbench run: error: argument --timeout: 'nan' is not allowed: must be a finite number > 0

:func:`folder_problem` tells, before anything runs, why a folder given on the
command line (``--results``, ``--out``) cannot be written: the path or one of its
parents is a file, it lies in a read-only or virtual file system, permission is
denied (for a command that only reads it: a file is in the way). It creates nothing.

(The benchmark workloads in ``benchmarks/`` have their own two types in
``benchmarks/_args.py``: by the layer rules nothing outside cases.cli imports it.)
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
from pathlib import Path


def _refuse(text: str, rule: str):
    raise argparse.ArgumentTypeError(f"{text!r} is not allowed: {rule}")


def _number(text: str, rule: str) -> float:
    try:
        v = float(text)
    except ValueError:
        _refuse(text, rule)
    if not math.isfinite(v):
        _refuse(text, rule)
    return v


def _integer(text: str, rule: str) -> int:
    try:
        return int(text)
    except ValueError:
        _refuse(text, rule)


def _checked(parse, ok, rule: str, doc: str):
    """An argparse type: ``parse`` the text (``_number`` or ``_integer``), refuse it unless ``ok(v)``."""
    def check(text: str):
        v = parse(text, rule)
        if not ok(v):
            _refuse(text, rule)
        return v
    check.__doc__ = doc
    return check


positive_float = _checked(_number, lambda v: v > 0, "must be a finite number > 0",
                          "A finite number > 0 (seconds, intervals).")
nonneg_float = _checked(_number, lambda v: v >= 0, "must be a finite number ≥ 0",
                        "A finite number ≥ 0 (where 0 has a meaning, e.g. --cutoff-hz 0 = no filter).")
positive_int = _checked(_integer, lambda v: v >= 1, "must be an integer ≥ 1",
                        "An integer ≥ 1 (job counts, particle and step counts).")
nonneg_int = _checked(_integer, lambda v: v >= 0, "must be an integer ≥ 0",
                      "An integer ≥ 0 (where 0 has a meaning, e.g. --threads 0 = all cores).")


def folder_problem(path, write: bool = True) -> str | None:
    """Why the folder ``path`` cannot be created or written (None: it can). Creates nothing:
    it probes the folder itself if it exists, else its nearest existing parent. With
    ``write=False`` (a command that only reads the folder) only a file in the way counts."""
    p = Path(path).expanduser()
    probe = p
    while not probe.exists():
        if probe.is_symlink():
            return f"{probe} is a dangling symbolic link"
        if probe.parent == probe:
            return "no part of the path exists"
        probe = probe.parent
    where = "the folder" if probe == p else f"its parent {probe}"
    if not probe.is_dir():
        return ("it is a file, not a folder" if probe == p
                else f"its parent {probe} is a file, not a folder")
    if not write:
        return None
    if not os.access(probe, os.W_OK | os.X_OK):
        return f"{where} is not writable (permission denied)"
    try:  # os.access says yes for root, and on a read-only or virtual file system (/proc, /sys)
        fd, name = tempfile.mkstemp(prefix=".granbench-probe-", dir=probe)
    except OSError as e:
        return f"cannot create a file in {where} ({e.strerror or e})"
    os.close(fd)
    os.unlink(name)
    return None


def folder_error(option: str, path, write: bool = True) -> str | None:
    """The ``error: …`` line for a folder option that cannot be written (or, with ``write=False``,
    cannot be a folder at all), or None."""
    why = folder_problem(path, write)
    return None if why is None else f"error: {option} {path}: cannot be used as a folder: {why}"


# help texts of the options every run-like command shares
SOLVER_HELP = ("which solver(s) to run: dem, mpm or both (default both; a solver the case leaves out of "
               "run.solvers is skipped with the case's reason, and refused when named alone)")
SET_HELP = ("override a case key, validated like the file; repeatable, e.g. --set geometry.inclination_deg=35 "
            "--set run.end_time_s=1.0 (a bare word is a string: --set preparation.release=velocity)")
RESULTS_HELP = ("results folder (default: $GRANBENCH_RESULTS if set, else results/ in the repository — "
                "the same folder whatever the working directory)")
