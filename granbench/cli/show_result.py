"""``granbench show-result FILE.h5 …``: what a result file is and what made it.

Prints, per file: the case, solver and version, the target key, whether it completed, the time
step and its reason, steps and wall time, and the environment that made it (cases.environment:
Python and library versions, CPU model, numba's CPU target, NumPy's SIMD targets, threads and
threading layer), then how that environment differs from this one (``granbench status`` says the
same in one line). The attributes are shown first, so a damaged file still shows what it claims
to be; then the line ``data`` says whether its values can be used: the checks that export, load
and report make before reading any value (cases.results.verify_result: no external storage or
links, checksums present and matching). ``--flags`` adds the CPU's full flag list. Exit status: 0,
or 2 when a file cannot be read or its data would be refused.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from granbench.cases.environment import COMPARED, differences
from granbench.cases.results import read_root_attrs, verify_result

ROWS = (("case", "case_label"), ("solver", "solver"), ("solver version", "solver_version"),
        ("target key", "target_key"), ("completed", "completed"), ("failure", "failure"),
        ("dt (s)", "dt_s"), ("dt reason", "dt_reason"), ("steps", "steps"),
        ("wall time (s)", "wall_seconds"), ("started", "start_time"), ("git commit", "git_commit"))


def describe(path: Path, flags: bool = False, out=None) -> bool:
    """Print what ``path`` is (to ``out``, default the current sys.stdout: bound at call time, not at
    import); False when it cannot be read or its data would be refused."""
    out = sys.stdout if out is None else out
    a = read_root_attrs(path)
    if a is None:
        print(f"error: {path}: not a readable result file (HDF5)", file=sys.stderr)
        return False
    print(f"{path}", file=out)
    for label, key in ROWS:
        if key in a and a[key] not in ("", None):
            print(f"  {label:<22} {a[key]}", file=out)
    bad = verify_result(path)   # the same checks as export / load / report, before any value is used
    print(f"  {'data':<22} " + (f"NOT USABLE: {bad}; export, load and report refuse it" if bad
                                else "readable (structure checked, checksums match)"), file=out)
    env = sorted(k for k in a if k.startswith("env_") and (flags or k != "env_cpu_flags"))
    if env:
        print("  environment", file=out)
        for k in env:
            print(f"    {k[4:]:<20} {a[k]}", file=out)
        if not flags and "env_cpu_flags" in a:
            print(f"    {'cpu_flags':<20} ({len(str(a['env_cpu_flags']).split())} flags; --flags lists them)", file=out)
    if str(a.get("solver", "")).startswith("external:"):
        print("  (an import: the environment of the code that made it is in its provenance lines)", file=out)
        return bad is None
    moved = differences(a)
    print(f"  this environment      {'the same (' + ', '.join(k[4:] for k in COMPARED) + ')' if not moved else '; '.join(moved)}",
          file=out)
    return bad is None


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``granbench show-result`` (also asked by ``granbench.cli.main.command_parser``)."""
    ap = argparse.ArgumentParser(prog="granbench show-result", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("file", nargs="+", type=Path, help="result file(s) (.h5)")
    ap.add_argument("--flags", action="store_true", help="also list the CPU's flags")
    return ap


def main(argv=None) -> int:
    a = build_parser().parse_args(argv)
    ok = True
    for p in a.file:
        if not p.is_file():
            print(f"error: {p}: no such file" if not p.exists() else f"error: {p}: not a regular file", file=sys.stderr)
            ok = False
            continue
        ok = describe(p, a.flags) and ok
    return 0 if ok else 2


if __name__ == "__main__":
    sys.exit(main())
