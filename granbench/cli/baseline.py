"""``granbench baseline show|check|update CASE… [--solver dem|mpm|both] [--results DIR] [-j N]``

``check`` compares the nominal result that is there and runs nothing unless
``--run``: a missing, stale, failed or damaged result is an error (exit 2)
naming the file. ``update`` runs the targets (nominal + variability runs,
through the runner, so finished results are reused) and hands their result files to compare's pure
baseline functions (:mod:`compare.baseline`: metrics, tolerances, comparison,
the stored JSON and its changelog). The help text is compare.baseline's.

``check CASE --external NAME`` sets an imported result (``granbench import … --name NAME``, solver
``external:NAME``) against our baselines instead: per metric its value, our nominal ± tolerance and
whether it falls inside (exit 0: every given metric inside; 1: some outside; 2: no current import).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from granbench.cases.loader import CaseError, load_case
from granbench.cases.runner import Target, default_results, run_targets, source_version
from .options import RESULTS_HELP, expand_solvers, folder_arg, folder_error, job_count, solver_choices


def _baseline():
    from granbench.compare import baseline
    return baseline


def measure(spec: str, solver: str, results_dir=None, jobs: int = 2, quiet: bool = False) -> dict:
    """Run (or reuse) the nominal and variability targets; return the baseline record."""
    B = _baseline()
    results_dir = Path(results_dir) if results_dir else default_results()
    nominal = Target(spec, solver, (), results_dir)
    variability = B.variability_overrides(spec, solver)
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


class CheckError(Exception):
    """A baseline check that cannot compare: the nominal result is missing, stale, failed or damaged
    (and ``--run`` was not given, or the run did not produce it)."""


def check(spec: str, solver: str, results_dir, run: bool = False, quiet: bool = True) -> list[str]:
    """Compare the nominal target's result with the baseline: the messages of every metric
    outside its tolerance (and of a case edited since the baseline), empty if all agree.
    Nothing runs unless ``run``: a result that is not up to date (missing, stale, failed,
    damaged) raises :class:`CheckError` naming the file and why."""
    from granbench.cases.results import ResultFormatError
    B = _baseline()
    base = B.load_baseline(spec, solver)
    t = Target(spec, solver, (), results_dir)
    state, why = t.state()
    if state != "done":
        if not run:
            raise CheckError(f"{t.path}: {state} ({why}); nothing was run: pass --run to run it "
                             f"(or granbench run {spec} --solver {solver})")
        print(f"running {t.name}: {state} ({why})", flush=True)
        rec = run_targets([t], jobs=1, quiet=quiet)[0]
        if rec["status"] not in ("done", "skipped"):
            raise CheckError(f"{t.path}: the run {rec['status']}: {rec['why']}")
    try:
        metrics = B.metrics_of(t.path)
    except ResultFormatError as e:   # "FILE: damaged (…)"
        raise CheckError(str(e)) from None
    bad = B.compare_to_baseline(metrics, base)
    why = B.provenance_mismatch(base, t.case, solver)
    return ([why] if why else []) + bad


def check_external(spec: str, name: str, solvers, results_dir, out=None) -> int:
    """Print where the import ``external:<name>`` of ``spec`` falls against our baselines of
    ``solvers``; 0 if every metric it gives is inside, 1 if some is outside. Raises
    :class:`CheckError` when there is no current import (none, or only a stale one: why)."""
    from granbench.cases.external import check_name, imported_results
    B = _baseline()
    out = out or sys.stdout
    check_name(name)
    case = load_case(spec)
    found = imported_results(results_dir, case)
    solver = f"external:{name}"
    if solver not in found:
        if solver in found.stale:
            p, why = found.stale[solver]
            raise CheckError(f"{p}: stale: {why}")
        have = ", ".join(sorted(found)) or "none"
        raise CheckError(f"no import {solver} of {case.label} in {Path(results_dir) / 'external'} (imports of this "
                         f"case: {have}); make one with granbench import FILE.csv --name {name} --case {spec}")
    path = found[solver]
    try:
        metrics = B.metrics_of(path)
    except Exception as e:  # noqa: BLE001 — ResultFormatError and whatever a bad import raises in compare
        raise CheckError(f"{path}: {type(e).__name__}: {e}") from None
    status = 0
    for s in solvers:
        base = B.load_baseline(spec, s)
        rows = B.interval_check(metrics, base)
        print(f"{solver} ({path}) against the {s} baseline of {spec}:", file=out)
        why = B.provenance_mismatch(base, case, s)
        if why:
            print(f"  note: {why}", file=out)
        for r in rows:
            val = "—" if r["verdict"] == "not given" else f"{r['value']:.5g}"
            print(f"  {r['metric']:<22} {val:>10} {r['unit']:<5} baseline {r['nominal']:.5g} ± {r['tolerance']:.3g} "
                  f"[{r['lo']:.5g}, {r['hi']:.5g}]  {r['verdict']}", file=out)
        n = {v: sum(r["verdict"] == v for r in rows) for v in ("inside", "outside", "not given")}
        print(f"  {n['inside']} inside, {n['outside']} outside, {n['not given']} not given", file=out)
        status = max(status, int(n["outside"] > 0))
    return status


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="granbench baseline", description=_baseline().__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="action", required=True)
    for name, hlp in (("show", "print the stored baseline"), ("check", "compare the nominal result (runs nothing unless --run)"),
                      ("update", "re-measure and store (needs --reason)")):
        p = sub.add_parser(name, help=hlp)
        p.add_argument("case", nargs="+")
        p.add_argument("--solver", choices=solver_choices(), default="both",
                       help="the solver(s) whose baselines to use (default both: every registered solver the "
                            "case lists)")
        p.add_argument("--results", default=None, type=folder_arg, metavar="DIR", help=RESULTS_HELP)
        p.add_argument("-j", "--jobs", type=job_count, default=2, help="runs in parallel (default 2, at most 256)")
        if name == "check":
            p.add_argument("--run", action="store_true",
                           help="run the nominal target when its result is missing, stale or damaged "
                                "(default: say so and exit 2)")
            p.add_argument("--external", action="append", default=[], metavar="NAME",
                           help="instead of our nominal result, set the import external:NAME (granbench import "
                                "… --name NAME) against our --solver baselines and say which metrics fall "
                                "inside; repeatable; e.g. granbench baseline check chute_40:small --external yade")
        if name == "update":
            p.add_argument("--reason", required=True, help="why the answer changed (goes in the changelog)")
    return ap


def main(argv=None) -> int:
    a = build_parser().parse_args(argv)
    B = _baseline()
    solvers = expand_solvers(a.solver)
    results = Path(a.results) if a.results else default_results()
    # the folder update (and check --run) writes into, the one check reads
    bad = None if a.action == "show" else folder_error(
        "--results", results, write=a.action == "update" or getattr(a, "run", False))
    try:  # bad input is refused before anything runs: a case, a missing baseline, an empty reason
        for spec in a.case:
            load_case(spec)
            for s in solvers if a.action != "update" else ():
                B.load_baseline(spec, s)
        if a.action == "update":
            B.require_reason(a.reason)
        if getattr(a, "external", None):
            from granbench.cases.external import check_name
            for name in a.external:
                check_name(name)
            if a.run:
                raise ValueError("--run runs our solvers; it does not go with --external")
    except (CaseError, FileNotFoundError, ValueError) as e:   # ValueError: require_reason
        bad = bad or f"error: {e}"
    if bad:
        print(bad, file=sys.stderr)
        return 2
    status = 0
    if getattr(a, "external", None):
        for spec in a.case:
            for name in a.external:
                try:
                    status = max(status, check_external(spec, name, solvers, results))
                except CheckError as e:
                    print(f"error: {e}", file=sys.stderr)
                    status = 2
        return status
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
                try:
                    bad = check(spec, s, results, run=a.run)
                except CheckError as e:
                    print(f"error: {e}", file=sys.stderr)
                    status = 2
                    continue
                print("\n".join(bad) if bad else f"ok {spec} / {s}: all metrics within tolerance")
                status = max(status, int(bool(bad)))
    return status


if __name__ == "__main__":
    sys.exit(main())
