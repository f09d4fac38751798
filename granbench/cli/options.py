"""Argument types and folder checks shared by every ``granbench`` command's parser.

Each type refuses what the option cannot mean (nan, inf, a count of 0 or less, a
negative time) at parse time, so argparse exits 2 with a message that names the
option and the value, e.g.::

    granbench run: error: argument --timeout: 'nan' is not allowed: must be a finite number > 0

:func:`folder_problem` tells, before anything runs, why a folder given on the
command line (``--results``, ``--out``) cannot be written: the name is empty, the path
goes through a symbolic link (the output rule of :mod:`cases.outputs`), the path or one
of its parents is a file, it lies in a read-only or virtual file system, permission is
denied (for a command that only reads it: an empty name, a symlink or a file in the
way). It creates nothing. :func:`folder_arg` is the argparse type of every folder option:
an empty or blank name is refused at parse time (issue 24 item 12), whatever the command.
:func:`one_line` refuses control characters in a text that goes into a file's line.

(The benchmark workloads in ``benchmarks/`` have their own two types in
``benchmarks/_args.py``: by the layer rules nothing outside granbench.cli imports it.)
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import unicodedata
from pathlib import Path

from granbench.cases.outputs import folder_name_problem, os_reason, symlink_on_path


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
# upper bounds of counts (cases.limits states why each is what it is)
job_count = _checked(_integer, lambda v: 1 <= v <= 256, "must be an integer in [1, 256] (cases.limits.MAX_JOBS)",
                     "-j/--jobs: runs at once, each a worker process with its own memory.")
seed_count = _checked(_integer, lambda v: 1 <= v <= 100, "must be an integer in [1, 100] (cases.limits.MAX_SEEDS: "
                      "each seed is a full run)", "report --seeds: ensemble members per solver.")


def folder_arg(text: str) -> str:
    """A folder option's value: refused when empty or blank (:func:`cases.outputs.folder_name_problem`)."""
    why = folder_name_problem(text)
    if why:
        _refuse(text, why)
    return text


_BIDI = set("\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069")   # text-direction overrides


def one_line(text: str, limit: int = 2000) -> str:
    """A text written into one line of a file (``export --who``): non-blank, at most ``limit``
    characters, no control character (a newline would start a line of its own: '# case: …')."""
    # Cs: a lone surrogate, how Python hands over a byte of an argument that is not UTF-8 (\x85 in a
    # Latin-1 shell); it cannot be written as UTF-8 (a traceback at the write before this check)
    bad = next((c for c in text if unicodedata.category(c) in ("Cc", "Cs", "Zl", "Zp") or c in _BIDI), None)
    if bad is not None:
        what = ("a byte that is not UTF-8 text" if unicodedata.category(bad) == "Cs"
                else f"the control character {bad!r}")
        _refuse(text, f"it holds {what} (a text of one line, without control characters)")
    if not text.strip():
        _refuse(text, "it is blank")
    if len(text) > limit:
        _refuse(text[:40] + "…", f"{len(text)} characters, at most {limit}")
    return text


def folder_problem(path, write: bool = True) -> str | None:
    """Why the folder ``path`` cannot be created or written (None: it can). Creates nothing:
    it probes the folder itself if it exists, else its nearest existing parent. With
    ``write=False`` (a command that only reads the folder) only an empty name, a symlink on
    the path or a file in the way count."""
    why = folder_name_problem(path)
    if why:
        return why
    p = Path(path).expanduser()
    link = symlink_on_path(p)
    if link is not None:
        return (f"{link} is a symbolic link (to {os.readlink(link)}): results and reports are never written "
                f"through a symlink; give the real path {os.path.realpath(p)}")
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
    if _read_only_fs(probe):
        return f"{where} is on a read-only file system"
    if not os.access(probe, os.W_OK | os.X_OK):
        return f"{where} is not writable (permission denied)"
    try:  # os.access says yes for root, and on a read-only or virtual file system (/proc, /sys)
        fd, name = tempfile.mkstemp(prefix=".granbench-probe-", dir=probe)
    except OSError as e:
        return f"cannot create a file in {where} ({os_reason(e)})"
    os.close(fd)
    os.unlink(name)
    return None


def _read_only_fs(path) -> bool:
    try:
        return bool(os.statvfs(path).f_flag & os.ST_RDONLY)
    except (OSError, AttributeError):
        return False


def scheduler_error(address) -> str | None:
    """The ``error: …`` line when ``--scheduler ADDRESS`` is given but dask.distributed cannot be
    imported here (the dist extra is missing), or None: checked before anything runs."""
    if not address:
        return None
    try:
        import distributed  # noqa: F401 — only asked whether it imports
    except ImportError as e:
        return (f"error: --scheduler {address}: needs dask.distributed, which is not installed here ({e}); "
                "install it with pip install 'granbench[dist]', or run without --scheduler")
    return None


def folder_error(option: str, path, write: bool = True) -> str | None:
    """The ``error: …`` line for a folder option that cannot be written (or, with ``write=False``,
    cannot be a folder at all), or None."""
    why = folder_problem(path, write)
    return None if why is None else f"error: {option} {path}: cannot be used as a folder: {why}"


# --solver: a registered solver's name (granbench.cases.solvers), or "both" / "all" for every one
SEVERAL = ("both", "all")


def solver_choices() -> tuple[str, ...]:
    """The words --solver takes: every registered solver, and "both"/"all" (every registered one)."""
    from granbench.cases.solvers import names
    return (*names(), *SEVERAL)


def expand_solvers(word: str) -> tuple[str, ...]:
    """The solvers --solver WORD names: every registered one for "both"/"all", else WORD alone."""
    from granbench.cases.solvers import names
    return names() if word in SEVERAL else (word,)


def _solver_words() -> str:
    from granbench.cases.solvers import names
    return ", ".join(names()) + ", or both (= all: every registered solver)"


# help texts of the options every run-like command shares
SOLVER_HELP = (f"which solver(s) to run: {_solver_words()} (default both; a solver the case leaves out of "
               "run.solvers is skipped with the case's reason, and refused when named alone)")
CLEAN_SOLVER_HELP = f"whose outputs to remove: {_solver_words()} (default both)"
STATUS_SOLVER_HELP = f"whose targets to list: {_solver_words()} (default both)"
SET_HELP = ("override a case key, validated like the file; repeatable, e.g. --set geometry.inclination_deg=35 "
            "--set run.end_time_s=1.0 (a bare word is a string: --set preparation.release=velocity)")
RESULTS_HELP = ("results folder (default: $GRANBENCH_RESULTS if set, else results/ in the repository — "
                "the same folder whatever the working directory)")
