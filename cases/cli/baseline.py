"""``granbench baseline show|check|update CASE… [--solver dem|mpm|both] [--results DIR] [-j N]``

The command runs the targets (nominal + variability runs, through the runner, so
finished results are reused) and hands their result files to compare's pure
baseline functions (:mod:`compare.baseline`: metrics, tolerances, comparison,
the stored JSON and its changelog). The help text is compare.baseline's.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..runner import Target, default_results, run_targets, source_version


def _baseline():
    from compare import baseline
    return baseline


def measure(spec: str, solver: str, results_dir=None, jobs: int = 2, quiet: bool = False,
            seeds=None, cell_factors=None) -> dict:
    """Run (or reuse) the nominal and variability targets; return the baseline record."""
    B = _baseline()
    results_dir = Path(results_dir) if results_dir else default_results()
    nominal = Target(spec, solver, (), results_dir)
    variability = B.variability_overrides(spec, solver, B.DEFAULT_SEEDS if seeds is None else seeds,
                                          B.DEFAULT_CELL_FACTORS if cell_factors is None else cell_factors)
    variations = [Target(spec, solver, ov, results_dir) for ov in variability]
    recs = run_targets([nominal, *variations], jobs=jobs, quiet=quiet)
    failed = [r for r in recs if r["status"] not in ("done", "skipped")]
    if failed:
        raise RuntimeError("baseline runs failed: " + "; ".join(f"{r['target']}: {r['why']}" for r in failed))
    return B.baseline_record(spec, solver, nominal.case, nominal.path, [v.path for v in variations],
                             [v.overrides for v in variations], target_key=nominal.key,
                             source_version=source_version(solver))


def update(spec: str, solver: str, reason: str, **kw) -> dict:
    """Measure and store a new baseline, logging the reason and old → new values."""
    B = _baseline()
    reason = B.require_reason(reason)       # before anything runs
    return B.store(spec, solver, measure(spec, solver, **kw), reason)


def check(spec: str, solver: str, results_dir) -> list[str]:
    """Run the nominal target; the messages of every metric outside its tolerance
    (and of a case edited since the baseline), empty if all agree."""
    B = _baseline()
    base = B.load_baseline(spec, solver)
    t = Target(spec, solver, (), results_dir)
    run_targets([t], jobs=1, quiet=True)
    bad = B.compare_to_baseline(B.metrics_of(t.path), base)
    why = B.provenance_mismatch(base, t.case, solver)
    return ([why] if why else []) + bad


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="granbench baseline", description=_baseline().__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="action", required=True)
    for name, hlp in (("show", "print the stored baseline"), ("check", "run the nominal target and compare"),
                      ("update", "re-measure and store (needs --reason)")):
        p = sub.add_parser(name, help=hlp)
        p.add_argument("case", nargs="+")
        p.add_argument("--solver", choices=("dem", "mpm", "both"), default="both")
        p.add_argument("--results", default=None, help="results folder")
        p.add_argument("-j", "--jobs", type=int, default=2)
        if name == "update":
            p.add_argument("--reason", required=True, help="why the answer changed (goes in the changelog)")
    return ap


def main(argv=None) -> int:
    a = build_parser().parse_args(argv)
    B = _baseline()
    solvers = ("dem", "mpm") if a.solver == "both" else (a.solver,)
    results = Path(a.results) if a.results else default_results()
    status = 0
    for spec in a.case:
        for s in solvers:
            if a.action == "show":
                print(json.dumps(B.load_baseline(spec, s), indent=2))
            elif a.action == "update":
                b = update(spec, s, a.reason, results_dir=results, jobs=a.jobs)
                print(f"updated {B.baseline_path(spec, s)}")
                for m, v in b["metrics"].items():
                    print(f"  {m:<20} {v['value']:.5g} {v['unit']}  spread {v['spread']:.3g}  tol ± {v['tolerance']:.3g}")
            else:
                bad = check(spec, s, results)
                print("\n".join(bad) if bad else f"ok {spec} / {s}: all metrics within tolerance")
                status |= bool(bad)
    return status


if __name__ == "__main__":
    sys.exit(main())
