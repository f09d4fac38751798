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


def positive_float(text: str) -> float:
    """A finite number > 0 (seconds, intervals)."""
    rule = "must be a finite number > 0"
    v = _number(text, rule)
    if v <= 0:
        _refuse(text, rule)
    return v


def nonneg_float(text: str) -> float:
    """A finite number ≥ 0 (where 0 has a meaning, e.g. --cutoff-hz 0 = no filter)."""
    rule = "must be a finite number ≥ 0"
    v = _number(text, rule)
    if v < 0:
        _refuse(text, rule)
    return v


def positive_int(text: str) -> int:
    """An integer ≥ 1 (job counts, particle and step counts)."""
    rule = "must be an integer ≥ 1"
    v = _integer(text, rule)
    if v < 1:
        _refuse(text, rule)
    return v


def nonneg_int(text: str) -> int:
    """An integer ≥ 0 (where 0 has a meaning, e.g. --threads 0 = all cores)."""
    rule = "must be an integer ≥ 0"
    v = _integer(text, rule)
    if v < 0:
        _refuse(text, rule)
    return v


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
