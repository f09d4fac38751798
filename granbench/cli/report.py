"""``granbench report CASE… [--solver dem|mpm|both] [--seeds N] [-j N] [--out reports/]``

Runs whatever runs are missing or stale (through the make-style runner, so
finished results are reused), then builds per case a self-contained HTML page
and a Markdown page with its PNG figures, plus an index page across cases.
A solver whose run is missing or failed is named in the report, which is
built from what exists. With --no-run nothing runs, and a stale result (case
or solver source changed since) is shown with a plain warning. Results of
other codes imported for the case (``granbench import``, solver
``external:NAME``) appear beside DEM and MPM with the same filter and measures.
With ``--mpm-variant NAME`` the MPM run of the case file's variant NAME (e.g. the
calibrated μ(I) continuum, ``small_mu_i``) is a further column and curve, "MPM (NAME)";
``--dem-variant NAME`` likewise for DEM (e.g. rolling resistance, "DEM (NAME)").

While it builds, each case says what it is doing on stdout (``report LABEL: reading and
analysing 2 result(s)``, ``report LABEL: figure 3/9 snapshots``, ``report LABEL: tables and
pages``), one plain line a step; ``-q`` leaves these out.

Layout: OUT/index.html, OUT/index.md, OUT/<case>/report.html (self-contained),
OUT/<case>/report.md + fig_*.png, OUT/<case>/metrics.csv (tidy metrics).

CASE is a library name or a path to a .toml, with an optional ``:variant``
(e.g. ``chute_40:small``). Exit status: 0 report written (even if a run
failed: the report says so), 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from granbench.cases.external import imported_results
from granbench.cases.loader import NO_VALUE, CaseError
from granbench.cases.results import verify_result
from granbench.cases.runner import Target, default_results, run_targets
from .options import expand_solvers, solver_choices
from .options import (RESULTS_HELP, SET_HELP, SOLVER_HELP, folder_arg, folder_error, job_count, nonneg_float,
                      positive_float, seed_count)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="granbench report", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("case", nargs="+", metavar="CASE", help="library case or .toml path, optionally :variant")
    ap.add_argument("--solver", choices=solver_choices(), default="both", help=SOLVER_HELP)
    ap.add_argument("-j", "--jobs", type=job_count, default=1, help="runs in parallel (default 1, at most 256)")
    ap.add_argument("--out", default="reports", type=folder_arg, help="report folder (default reports/)")
    ap.add_argument("--cutoff-hz", type=nonneg_float, default=None,
                    help="low-pass cut-off of the force filter, Hz (default 20; 0 = no filter)")
    ap.add_argument("--results", default=None, type=folder_arg, metavar="DIR", help=RESULTS_HELP)
    ap.add_argument("--set", action="append", default=[], dest="overrides", metavar="KEY=VALUE",
                    help=SET_HELP + "; applied to every case")
    ap.add_argument("--seeds", type=seed_count, default=1, metavar="N",
                    help="ensemble: N DEM packing seeds (the nominal one and N − 1 others) and MPM at three grid "
                         "spacings (× 0.8, 1, 1.25); the force figure shows each solver's mean and min–max band, "
                         "the tables [mean ± std, min–max, n] beside every number; each member is a cached run "
                         "(default 1: no ensemble; chute cases only; at most 100)")
    ap.add_argument("--no-run", action="store_true", help="do not run anything; report on existing results only")
    ap.add_argument("--no-external", action="store_true",
                    help="leave out the imported results of other codes (granbench import; by default every import "
                         "of the case in the results folder is a column and a curve beside DEM and MPM)")
    ap.add_argument("--mpm-variant", action="append", default=[], metavar="NAME",
                    help="also run the MPM model of the case file's variant NAME and show it as a further column "
                         "and curve \"MPM (NAME)\" beside DEM and MPM (e.g. --mpm-variant small_mu_i: the μ(I) "
                         "continuum beside Mohr-Coulomb); repeatable; chute cases")
    ap.add_argument("--dem-variant", action="append", default=[], metavar="NAME",
                    help="the same for DEM: the DEM run of the case file's variant NAME as a column \"DEM (NAME)\" "
                         "(e.g. --dem-variant small_rolling: rolling resistance beside free rotation)")
    ap.add_argument("--force", action="store_true",
                    help="replace a case's report in --out that another command made (other solvers, seeds, "
                         "variants, --set, filter or imports); without it such a report is kept and the command "
                         "refuses before running anything")
    ap.add_argument("--timeout", type=positive_float, default=None, help="seconds before a run is killed")
    ap.add_argument("-q", "--quiet", action="store_true",
                    help="no progress lines (from the runs, and while the report is built)")
    return ap


def _file_part(spec: str) -> str:
    """``chute_40:small`` → ``chute_40``; ``path/c.toml:v`` → ``path/c.toml`` (the case file)."""
    head, sep, tail = spec.rpartition(":")
    return head if sep and "/" not in tail and not tail.endswith(".toml") else spec


MADE_BY = "made_by.json"   # OUT/<case>/made_by.json: the command that built the case's report, and what it shows


def _what(a, solvers) -> dict:
    """What a case's report shows, as the command chose it (the results it reads aside): two commands
    with equal ``what`` build the same report from the same results, so one may rebuild the other's."""
    return {"solvers": list(solvers), "seeds": a.seeds, "mpm_variants": sorted(a.mpm_variant),
            "dem_variants": sorted(a.dem_variant), "overrides": list(a.overrides), "cutoff_hz": a.cutoff_hz,
            "imports": not a.no_external}


def _describe(what: dict) -> str:
    """``solver dem+mpm, --seeds 5, --mpm-variant mu_i`` (the options that differ from the defaults)."""
    parts = [f"solver {'+'.join(what.get('solvers', ())) or '?'}"]
    if what.get("seeds", 1) != 1:
        parts.append(f"--seeds {what['seeds']}")
    parts += [f"--mpm-variant {v}" for v in what.get("mpm_variants", ())]
    parts += [f"--dem-variant {v}" for v in what.get("dem_variants", ())]
    parts += [f"--set {kv}" for kv in what.get("overrides", ())]
    if what.get("cutoff_hz") is not None:
        parts.append(f"--cutoff-hz {what['cutoff_hz']:g}")
    if not what.get("imports", True):
        parts.append("--no-external")
    return ", ".join(parts)


def _replaces_another(folder: Path, what: dict) -> str | None:
    """Why building a report into ``folder`` would replace one that another command made, or None
    (no report there, or one that this same choice made)."""
    if not any((folder / n).exists() for n in ("report.md", "report.html")):
        return None
    try:
        made = json.loads((folder / MADE_BY).read_text(encoding="utf-8"))
        cmd, theirs = made["command"], made["what"]
    except FileNotFoundError:
        return f"{folder} holds a report that does not record the command that made it (an earlier version's)"
    except (OSError, ValueError, KeyError, TypeError) as e:
        return f"{folder} holds a report whose {MADE_BY} cannot be read ({type(e).__name__})"
    if theirs == what:
        return None
    return f"{folder} holds a report made by `{cmd}` ({_describe(theirs)}); this command shows {_describe(what)}"


def _results_dir(a) -> Path:
    return Path(a.results) if a.results else default_results()


def main(argv=None, outcome: dict | None = None) -> int:
    """The report command. ``outcome`` (the Python API's :func:`granbench.report`): a dict given
    each case's page (``pages``: label → report.html) and the index page (``index``)."""
    outcome = {} if outcome is None else outcome
    ap = build_parser()
    argv_used = list(sys.argv[1:] if argv is None else argv)
    a = ap.parse_args(argv_used)
    # the folders written (the report; the results when runs may start), before anything runs
    bad = folder_error("--out", a.out) or (None if a.no_run else folder_error("--results", _results_dir(a)))
    if bad:
        print(bad, file=sys.stderr)
        return 2
    from granbench.compare import metrics, report
    from granbench.compare.families import family
    from granbench.compare.signals import DEFAULT_CUTOFF_HZ, FilterSpec

    solvers = expand_solvers(a.solver)
    rdir = _results_dir(a)
    try:
        ov = f" [{', '.join(a.overrides)}]" if a.overrides else ""
        cases = {spec: Target(spec, solvers[0], tuple(a.overrides), results_dir=rdir).case for spec in a.case}
        labels = {spec: cases[spec].label + ov for spec in a.case}
        # a solver the case leaves out of run.solvers is never requested (the runner refuses it): the
        # report names it "not run" with the case's run.solver_notes
        left_out = {(spec, s) for spec in a.case for s in solvers if s not in cases[spec].run.solvers}
        targets = {(spec, s): Target(spec, s, tuple(a.overrides), results_dir=rdir) for spec in a.case for s in solvers
                   if (spec, s) not in left_out}
        # --mpm-variant / --dem-variant NAME: per case {"SOLVER:NAME": Target of the file's variant NAME}
        wanted = [("mpm", v) for v in a.mpm_variant] + [("dem", v) for v in a.dem_variant]
        variant_targets = {spec: {f"{sv}:{v}": Target(f"{_file_part(spec)}:{v}", sv, tuple(a.overrides),
                                                      results_dir=rdir) for sv, v in wanted}
                           for spec in a.case if family(cases[spec]).ensembles}
        for vt in variant_targets.values():
            for t in vt.values():
                t.case          # a missing variant or a bad table: the CaseError below, before anything runs
        # ensemble members (--seeds N): per (case, solver) [(label, Target)], the nominal first
        members = {}
        if a.seeds > 1:
            from granbench.compare.baseline import ensemble_overrides, nominal_label
            for (spec, s), t in targets.items():
                if not family(cases[spec]).ensembles:
                    continue
                members[(spec, s)] = [(nominal_label(cases[spec], s), t)] + [
                    (lab, Target(spec, s, tuple(a.overrides) + ov, results_dir=rdir))
                    for lab, ov in ensemble_overrides(cases[spec], s, a.seeds)]
            skipped = sorted({spec for spec in a.case if not family(cases[spec]).ensembles})
            if skipped:
                print(f"note: --seeds applies to chute cases; no ensemble for {', '.join(skipped)}", flush=True)
        # the report holds every result it analyses: their outputs together must fit (before anything runs)
        from granbench.cases.runner.targets import results_memory_error
        every = [*targets.values(), *(t for ms in members.values() for _, t in ms[1:]),
                 *(t for vt in variant_targets.values() for t in vt.values())]
        why = results_memory_error(every, f"granbench report --seeds {a.seeds}")
        if why:
            raise CaseError(", ".join(dict.fromkeys(c.source for c in cases.values())), None,
                            NO_VALUE, why)
    except CaseError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    what = _what(a, solvers)
    if not a.force:   # another command's report (e.g. the tracked paper reports) is never replaced unasked
        clash = [w for w in (_replaces_another(Path(a.out) / report.folder_name(labels[spec]), what) for spec in a.case)
                 if w]
        for w in clash:
            print(f"error: --out {a.out}: {w}; nothing was run or written. Give another --out DIR, or --force "
                  "to replace it", file=sys.stderr)
        if clash:
            return 2
    records = {}
    if not a.no_run:
        extra = [t for ms in members.values() for _, t in ms[1:]]
        extra += [t for vt in variant_targets.values() for t in vt.values()]
        todo = [t for t in (*targets.values(), *extra) if t.state()[0] != "done"]
        from granbench.cases.runner.capability import unrunnable   # a solver's model that cannot run a case: before any worker
        unable = unrunnable(todo)
        for why in unable:
            print(f"error: {why}", file=sys.stderr)
        if unable:
            return 2
        if todo:
            print(f"running {len(todo)} missing/stale target(s) with {a.jobs} job(s) → {rdir}", flush=True)
            try:
                recs = run_targets(todo, jobs=a.jobs, timeout=a.timeout, quiet=a.quiet)
            except KeyboardInterrupt:  # cases.runner.Interrupted: finished results are kept
                print("interrupted: no report built; finished results are kept", file=sys.stderr)
                return 130
            nominal = {id(t) for t in targets.values()}
            for t, rec in zip(todo, recs):
                if id(t) in nominal:      # a member's record never stands for the nominal run
                    records[(t.spec, t.solver)] = rec
    def say(label):
        """The progress printer of one case's build: ``report LABEL: TEXT`` lines (none with -q)."""
        def progress(text):
            if not a.quiet:
                print(f"report {label}: {text}", flush=True)
        return progress

    cutoff = DEFAULT_CUTOFF_HZ if a.cutoff_hz is None else (None if a.cutoff_hz == 0 else a.cutoff_hz)
    settings = metrics.Settings(filter=FilterSpec(cutoff))
    out = Path(a.out)
    crs = []
    for spec in a.case:
        paths, notes, warnings = {}, {}, {}
        for s in solvers:
            if (spec, s) in left_out:
                paths[s] = None
                notes[s] = ("not run", cases[spec].run.solver_notes
                            or f"the case leaves {s} out of run.solvers ({', '.join(cases[spec].run.solvers)})")
                continue
            t = targets[(spec, s)]
            state, why = t.state()
            if state == "done":
                paths[s] = t.path
                continue
            damaged = (verify_result(t.path) if state == "stale" and t.path.is_file() and not t.path.is_symlink()
                       else None)
            if damaged:  # a damaged result is never read; the report names it (the state's why says it)
                print(f"warning: {t.path}: {damaged}; not used in the report", file=sys.stderr)
            others = t.other_results() if hasattr(t, "other_results") else []
            if state == "stale" and others and a.no_run:
                paths[s] = others[0]
                warnings[s] = (f"STALE result shown ({why}); it was not produced by the current case and "
                               f"solver source. Run without --no-run to refresh it.")
                continue
            paths[s] = None
            rec = records.get((spec, s))
            if state == "failed" or (rec and rec.get("status") == "failed"):
                detail = why
                if t.failure_path.exists():
                    try:
                        fj = json.loads(t.failure_path.read_text())
                        tail = [ln for ln in fj.get("log_tail", "").splitlines() if ln.strip()]
                        detail = fj.get("error", why) + (f"; last log line: {tail[-1].strip()}" if tail else "") \
                            + f" (log: {fj.get('log', t.log_path)})"
                    except (OSError, ValueError):
                        pass
                notes[s] = ("failed", f"the run failed: {detail}")
            elif a.no_run:
                notes[s] = (state, f"{why} (not run: --no-run)")
            else:
                notes[s] = (state, why)
        for key, t in variant_targets.get(spec, {}).items():
            state, why = t.state()
            paths[key] = t.path if state == "done" else None
            if state != "done":
                notes[key] = (state, why)
        fam = family(cases[spec])     # its analysis and report (compare/families.py)
        if fam.imports and not a.no_external:   # other codes' results (cases/external.py)
            imported = imported_results(rdir, cases[spec])
            for s, p in imported.items():
                paths[s] = p
            for s, (p, why) in imported.stale.items():
                paths[s] = p
                warnings[s] = f"STALE import shown: {why}"
        progress = say(labels[spec])
        progress(f"reading and analysing {sum(p is not None for p in paths.values())} result(s)")
        cr = fam.case_report(labels[spec], paths, notes, settings, cases[spec])
        for s, w in warnings.items():
            cr.entries[s].warning = w
        for s in solvers:
            if (spec, s) in members:
                progress(f"ensemble of {len(members[(spec, s)])} {report.NAMES[s]} runs")
                report.attach_members(cr, s, [(lab, t.path if t.state()[0] == "done" else None)
                                              for lab, t in members[(spec, s)]], settings)
        page = fam.build(cr, out, progress)
        from granbench.cases.outputs import write_output
        write_output(page.parent / MADE_BY, json.dumps({"command": shlex.join(["granbench", "report", *argv_used]),
                                                        "what": what}, indent=1) + "\n", option="--out")
        missing = [f"{report.NAMES[s]} {e.status}" for s, e in cr.entries.items() if e.analysis is None]
        print(f"report {labels[spec]}: {page}" + (f"  (without: {', '.join(missing)})" if missing else ""))
        crs.append(cr)
        outcome.setdefault("pages", {})[labels[spec]] = page
    if not a.quiet:
        print(f"index of {len(crs)} case(s)", flush=True)
    idx = report.build_index(crs, out)
    outcome["index"] = idx
    print(f"index: {idx.resolve()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
