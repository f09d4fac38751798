"""``granbench``: the command-line front end.

    granbench cases                      list the library cases
    granbench show CASE[:variant]        resolved case + derived quantities
    granbench show --schema              every case key with unit and meaning
    granbench run CASE… --solver dem|mpm|both [-j N] [--set k=v]
    granbench status [CASE…]             done / stale / missing / failed / running targets
    granbench clean CASE… [--solver …]   remove a target's outputs
    granbench sweep CASE --grid K=a,b …  parameter sweep (granbench sweep --help)
    granbench bench dem-bed|dem-chute|dem-lammps-chute|mpm-collapse …
    granbench report CASE… [--out reports/]
    granbench show-result RESULT.h5      what made a result: case, solver, dt, library versions, CPU
    granbench export RESULT.h5           XDMF beside the file for ParaView (--csv: the import format)
    granbench import FILE.csv --name N   another code's or an experiment's result, as solver external:N
    granbench baseline show|check|update CASE…   regression baselines
    granbench calibrate CASE [--write]   μ(I) fit from DEM inclined flows (granbench calibrate --help)

CASE is a library name (``granbench cases``) or a path to a TOML file, with an
optional ``:variant``. Exit status: 0 success, 1 a run failed, 2 bad input (nothing
run), 130 interrupted (Ctrl-C or SIGTERM: finished results and checkpoints are kept).
"""

# The composition root: this package imports the runner, compare and the
# benchmarks directly (lazily, inside the commands, so that ``granbench cases``
# stays quick); nothing imports it. The commands with their own argument parser
# (sweep, report, export, baseline; bench's workloads) get the rest of argv.

from __future__ import annotations

import argparse
import os
import sys
import textwrap

from granbench.cases.loader import CaseError, library_names, list_variants, load_case
from .options import SEVERAL, solver_choices
from .options import (CLEAN_SOLVER_HELP, RESULTS_HELP, SET_HELP, SOLVER_HELP, STATUS_SOLVER_HELP, folder_arg,
                      folder_error, folder_problem, positive_float, job_count)

EXIT_HELP = ("exit status: 0 success, 1 a run failed (or a target was locked or could not be removed), "
             "2 bad input (nothing run), 130 interrupted (Ctrl-C or SIGTERM: finished results and "
             "checkpoints are kept)")


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, tuple):
        if v and all(isinstance(x, (int, float)) for x in v):
            return "[" + ", ".join(f"{x:.6g}" for x in v) + "]"
        return "; ".join(map(str, v)) if v else "—"
    return "—" if v is None else str(v)


def cmd_cases(a) -> int:
    for n in library_names():
        c = load_case(n)
        vs = list_variants(n)
        print(f"{n:<16} {c.description}" + (f"  [variants: {', '.join(vs)}]" if vs else ""))
    return 0


def _print_schema():
    from granbench.cases.schema import schema_rows
    print(f"{'key':<42} {'type':<8} {'unit':<7} {'required':<9} default / meaning")
    for key, t, unit, req, default, doc in schema_rows():
        d = "" if req else f"[{_fmt(default)}] "
        print(f"{key:<42} {t:<8} {unit:<7} {'yes' if req else 'no':<9} {d}{doc}")


def _wrap(text: str, width: int = 100, indent: str = "  ") -> str:
    """Greedy word wrap in linear time (textwrap's handling of very long words is not);
    a word longer than the line is cut into pieces of the line's length."""
    room = max(width - len(indent), 1)
    lines, line, n = [], [], 0
    for word in text.split():
        if len(word) > room:  # a long word: flush the line, cut the word (each piece sliced once:
            if line:          # cutting the head off again and again copied the rest, n²/room bytes)
                lines.append(" ".join(line))
                line, n = [], 0
            cut = (len(word) - 1) // room * room
            lines.extend(word[i:i + room] for i in range(0, cut, room))
            word = word[cut:]
        if line and n + 1 + len(word) > room:
            lines.append(" ".join(line))
            line, n = [], 0
        n += len(word) + (1 if line else 0)
        line.append(word)
    if line:
        lines.append(" ".join(line))
    return "\n".join(indent + ln for ln in lines)


def _print_memory(case):
    from granbench.cases.derived import describe_memory, memory_estimate
    from granbench.cases.runner.targets import memory_limit
    print("\nmemory (estimate; granbench run refuses a solver above its limit)")
    for solver in case.run.solvers:
        est = memory_estimate(case, solver)
        limit, how = memory_limit(case, solver)
        verdict = "within" if est["total"] <= limit else "ABOVE"
        print(f"  {solver}: {describe_memory(est)}")
        print(f"       {verdict} the limit {limit / 1e9:.3g} GB ({how}; raise it with "
              f"numerics.{solver}.max_memory_GB or granbench run --max-memory GB)")


def cmd_show(a) -> int:
    if a.schema:
        _print_schema()
        return 0
    if not a.case:
        print("error: show needs CASE (or --schema)", file=sys.stderr)
        return 2
    import dataclasses

    from granbench.cases.derived import summary
    case = load_case(a.case, a.overrides)
    print(f"case {case.label}  (hash {case.content_hash}, file {case.source})")
    print(_wrap(case.description, 100, "  "))
    if case.overrides:
        print(f"  overrides: {', '.join(case.overrides)}")
    from granbench.cases.schema import BLOCKS
    blocks = [(b, getattr(case, b)) for b in BLOCKS if getattr(case, b) is not None]
    blocks += [(f"bodies[{i}]", b) for i, b in enumerate(case.bodies)]
    blocks += [(f"grain_materials[{i}]", gm) for i, gm in enumerate(case.grain_materials)]
    blocks += [(f"numerics.{b}", getattr(case.numerics, b)) for b in case.run.solvers]
    for bname, block in blocks:
        print(f"\n[{bname}]")
        for f in dataclasses.fields(block):
            unit = f.metadata.get("unit", "")
            val = getattr(block, f.name)
            if val is None and (bname.startswith("bodies[") or f.metadata.get("required_if")):
                continue  # an optional key this case does not use
            print(f"  {f.name:<28} {_fmt(val):<24} {'' if unit == '1' else unit}")
    print("\nderived quantities")
    for k, (v, unit) in summary(case).items():
        print(f"  {k:<52} {_fmt(v):<24} {'' if unit == '1' else unit}")
    _print_memory(case)
    from granbench.cases.runner.capability import solver_refusal
    for s in case.run.solvers:   # valid, but beyond what a solver's model can run: said before any run
        why = solver_refusal(s, case)
        if why:
            print(f"warning: {why}", file=sys.stderr)
    from granbench.cases.limits import print_run_estimate
    print_run_estimate(case)     # time steps and wall time against numerics.<solver>.max_steps / max_hours
    return 0


def _targets(a, solvers):
    from granbench.cases.runner import Target
    kw = {"results_dir": a.results} if a.results is not None else {}
    return [Target(spec, s, tuple(a.overrides), **kw) for spec in a.case for s in solvers]


def _solvers(name):
    from .options import expand_solvers
    return expand_solvers(name)


# ---- run / status / clean (the runner: cases.runner) ----
def cmd_run(a) -> int:
    from granbench.cases.runner import Interrupted, run_targets
    from granbench.cases.runner.distributed import SchedulerUnreachable
    from .options import scheduler_error
    bad = scheduler_error(a.scheduler)   # before anything: "nothing to do" then a traceback otherwise
    if bad:
        print(bad, file=sys.stderr)
        return 2
    targets = _targets(a, _solvers(a.solver))
    for t in targets:  # validate every case, and its memory estimate, before anything runs
        t.case
    refusals = [t.refusal() for t in targets if t.refusal()]
    if a.solver not in SEVERAL and refusals:  # a solver asked for by name that the case excludes
        for why in refusals:
            print(f"error: {why}", file=sys.stderr)
        return 2
    for why in refusals:
        print(f"not run: {why}", file=sys.stderr)
    targets = [t for t in targets if not t.refusal()]
    from granbench.cases.runner.capability import unrunnable   # what each solver's model can run (a panel in MPM: no)
    unable = unrunnable(targets)
    for why in unable:
        print(f"error: {why}", file=sys.stderr)
    if unable:
        return 2
    for t in targets:
        t.check_memory(a.max_memory)
    todo = [t for t in targets if a.force or t.state()[0] != "done"]
    why = folder_problem(targets[0].results_dir) if todo else None   # done targets need no writing
    if why:  # (a read-only results folder whose targets are all done is fine: they are reported up to date)
        print(f"error: --results {targets[0].results_dir}: cannot be used as a folder: {why} "
              f"({len(todo)} target(s) to run)", file=sys.stderr)
        return 2
    try:
        recs = run_targets(targets, jobs=a.jobs, force=a.force, timeout=a.timeout, quiet=a.quiet,
                           max_memory_GB=a.max_memory,
                           scheduler=a.scheduler, checkpoint_interval=a.checkpoint_interval)
    except Interrupted:
        return 130
    except SchedulerUnreachable as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    refused = [r for r in recs if r.get("refused")]
    for r in refused:  # a symlink among the target's files: bad input, nothing was written
        print(f"error: {r['target']}: {r['why']}", file=sys.stderr)
    failed = [r for r in recs if r["status"] == "failed" and not r.get("refused")]
    for r in failed:
        if r.get("disk_full"):   # a traceback says nothing more than the why; the log keeps it
            print(f"failed: {r['target']}: {r['why']}\n    (the worker's traceback is in {r['log']})",
                  file=sys.stderr)
            continue
        print(f"failed: {r['target']}: {r['why']}\n{textwrap.indent(r.get('log_tail', ''), '    | ')}",
              file=sys.stderr)
    locked = [r for r in recs if r["status"] == "locked"]
    for r in locked:
        print(f"not run: {r['target']}: {r['why']}", file=sys.stderr)
    return 2 if refused else 1 if failed or locked else 0


def cmd_status(a) -> int:
    from granbench.cases.runner import discover
    explicit = bool(a.case)
    specs = a.case or [f"{n}{':' + v if v else ''}" for n in library_names() for v in [None, *list_variants(n)]]
    a.case = specs
    targets = [t for t in _targets(a, _solvers(a.solver)) if explicit or not t.refusal()]
    if not explicit:  # also every other target found in the results folder (sweep points, …)
        known = {(t.spec, t.solver, t.overrides) for t in targets}
        targets += [t for t in discover(a.results) if (t.spec, t.solver, t.overrides) not in known]
    counts = {}
    for t in targets:
        state, why = ("excluded", t.refusal()) if t.refusal() else t.state()
        counts[state] = counts.get(state, 0) + 1
        if a.state and state not in a.state:
            continue
        print(f"{state:<8} {t.name:<44} {why}")
    print("; ".join(f"{v} {k}" for k, v in sorted(counts.items())) or "no targets")
    return 0


def cmd_clean(a) -> int:
    """Remove exactly the files each target owns (Target.owned_files); a symlinked file is removed
    itself, never followed; a target whose folder is reached through a symlink is refused (exit 2)
    and nothing is removed there; a file that cannot be removed (read-only folder) is said (exit 1)."""
    from granbench.cases.outputs import os_reason, symlink_on_path
    from granbench.cases.runner import Lock
    busy = refused = failed = 0
    for t in _targets(a, _solvers(a.solver)):
        link = symlink_on_path(t.folder)
        if link is not None:
            print(f"error: clean {t.name}: refusing {link}: a symbolic link (to {os.readlink(link)}); symlinks "
                  "in a results folder are never followed: nothing removed through it", file=sys.stderr)
            refused += 1
            continue
        holder = Lock.holder(t.lock_path)
        if holder:
            print(f"clean {t.name}: skipped, being written by {holder}")
            busy += 1
            continue
        files = t.outputs()
        if a.all_keys:
            for other in t.other_results():
                files += t.outputs(other.stem.split("-", 1)[1])
        removed, kept = [], []
        for p in sorted(set(files)):  # exactly the files the runner owns (Target.owned_files); a symlink
            if os.path.lexists(p):    # is removed itself, never followed; a .lock here is a dead runner's
                try:
                    p.unlink()
                    removed.append(p.name)
                except OSError as e:
                    kept.append(f"{p.name} ({os_reason(e)})")
        try:  # the case folder's preparation cache (DEM packings, .packings/: cases.driver.remove_cache)
            from granbench.cases.driver import remove_cache
            removed += remove_cache(t.folder)
        except OSError as e:
            kept.append(f".packings ({os_reason(e)})")
        if removed or not kept:
            print(f"clean {t.name}: {', '.join(removed) if removed else 'nothing to remove'}")
        if kept:
            print(f"error: clean {t.name}: could not remove {', '.join(kept)}", file=sys.stderr)
            failed += 1
    return 2 if refused else 1 if busy or failed else 0


BENCHES = {"dem-bed": "DEM: stepping a settled bed of N polydisperse spheres",
           "dem-chute": "DEM: the flow phase of a library chute case, neighbour rebuilds included",
           "dem-lammps-chute": "DEM: LAMMPS's granular chute benchmark (32 000 spheres, periodic x and y)",
           "mpm-collapse": "MPM: granular column collapse"}


def cmd_bench(a, rest) -> int:
    try:
        if a.name == "dem-bed":
            from granbench.benchmarks import dem_bed as bench
        elif a.name == "dem-chute":
            from granbench.benchmarks import dem_chute as bench
        elif a.name == "dem-lammps-chute":
            from granbench.benchmarks import dem_lammps_chute as bench
        else:
            from granbench.benchmarks import mpm_collapse as bench
    except ModuleNotFoundError as e:
        print(f"error: benchmark {a.name} is not available ({e})", file=sys.stderr)
        return 2
    return int(bench.main(rest) or 0)


# ---- commands with their own parser (granbench/cli/<command>.py) ----
def cmd_sweep(rest) -> int:
    from . import sweep
    return sweep.main(rest)


def cmd_report(rest) -> int:
    from . import report
    return report.main(rest)


def cmd_export(rest) -> int:
    from . import export
    return export.main(rest)


def cmd_baseline(rest) -> int:
    from . import baseline
    return baseline.main(rest)


def cmd_import(rest) -> int:
    from . import imports
    return imports.main(rest)


def cmd_calibrate(rest) -> int:
    from . import calibrate
    return calibrate.main(rest)


def cmd_show_result(rest) -> int:
    from . import show_result
    return show_result.main(rest)


def _own_parser_builders() -> dict:
    """{command: build_parser} of the commands with their own parser (imported only when asked)."""
    from . import baseline, calibrate, export, imports, report, show_result, sweep
    return {"sweep": sweep.build_parser, "report": report.build_parser, "export": export.build_parser,
            "baseline": baseline.build_parser, "import": imports.build_parser,
            "calibrate": calibrate.build_parser, "show-result": show_result.build_parser}


def command_parser(name: str) -> argparse.ArgumentParser:
    """The parser that really parses the arguments of the subcommand ``name``: the command's own
    (granbench/cli/<command>.py) for those in OWN_PARSER, else its subparser in :func:`build_parser`.
    Its subcommands (``baseline check``, ``bench dem-bed``) are its subparsers' choices; the help
    test walks them all."""
    if name in OWN_PARSER:
        return _own_parser_builders()[name]()
    for act in build_parser()._actions:
        if isinstance(act, argparse._SubParsersAction) and name in act.choices:
            return act.choices[name]
    raise KeyError(f"no granbench command {name!r}")


OWN_PARSER = {"sweep": cmd_sweep, "report": cmd_report, "export": cmd_export, "baseline": cmd_baseline,
              "import": cmd_import, "calibrate": cmd_calibrate, "show-result": cmd_show_result}


def _option_errors(a) -> str | None:
    """Checks of parsed options beyond their argparse types (see granbench/cli/options.py), made
    before any case is loaded or any run starts: the folder a run writes into must be writable;
    the one status and clean read must not be a file (or lie under one)."""
    if a.cmd in ("run", "status", "clean"):
        from granbench.cases.runner import default_results
        try:
            folder = a.results if a.results is not None else default_results()
        except CaseError as e:    # $GRANBENCH_RESULTS set but empty
            return f"error: {e}"
        # run: only what makes the folder unusable even to read; whether it must be writable depends
        # on whether a target needs running (cmd_run), so done targets on a read-only folder are fine
        return folder_error("--results", folder, write=False)
    return None


class _Version(argparse.Action):
    """``--version``: the package version, the git commit and each solver's source version (the
    hash that enters result keys), computed only when asked for."""

    def __init__(self, option_strings, dest, **kw):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        from granbench.cases import __version__
        from granbench.cases.results import git_commit
        from granbench.cases.runner.sources import SOLVERS, source_version
        solvers = ", ".join(f"{s} source {source_version(s)}" for s in SOLVERS)
        print(f"granbench {__version__} (commit {git_commit()}; {solvers}; Python {sys.version.split()[0]})")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="granbench", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--version", action=_Version, help="print the version, git commit and solver source versions")
    sub = ap.add_subparsers(dest="cmd", required=True, metavar="COMMAND")

    sub.add_parser("cases", help="list the library cases")

    p = sub.add_parser("show", help="print a resolved case and its derived quantities")
    p.add_argument("case", nargs="?", help="library name or path to a .toml, optionally :variant")
    p.add_argument("--set", action="append", default=[], dest="overrides", metavar="KEY=VALUE", help=SET_HELP)
    p.add_argument("--schema", action="store_true", help="print every case key with type, unit and meaning")

    def runlike(p, solver_default="both", solver_help=SOLVER_HELP):
        p.add_argument("case", nargs="+", help="library name or path to a .toml, optionally :variant")
        p.add_argument("--solver", choices=solver_choices(), default=solver_default, help=solver_help)
        p.add_argument("--set", action="append", default=[], dest="overrides", metavar="KEY=VALUE", help=SET_HELP)
        p.add_argument("--results", default=None, type=folder_arg, metavar="DIR", help=RESULTS_HELP)

    p = sub.add_parser("run", help="run targets that are stale or missing", epilog=EXIT_HELP)
    runlike(p)
    p.add_argument("-j", "--jobs", type=job_count, default=1, help="targets run in parallel (default 1, at most 256)")
    p.add_argument("--force", action="store_true", help="rerun even if up to date")
    p.add_argument("--timeout", type=positive_float, default=None, help="seconds before a worker is killed")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="hand the targets to a dask.distributed scheduler (e.g. tcp://host:8786)")
    p.add_argument("--checkpoint-interval", type=positive_float, default=None, metavar="S",
                   help="wall seconds between checkpoints of solvers that support them (default 300)")
    p.add_argument("--max-memory", type=positive_float, default=None, metavar="GB",
                   help="memory a run may need (its estimate: granbench show); default: the case's "
                        "numerics.<solver>.max_memory_GB, else half of this machine's memory")

    p = sub.add_parser("status", help="list done / stale / missing / failed / running targets")
    p.add_argument("case", nargs="*", help="default: every library case and variant + what the results folder holds")
    p.add_argument("--solver", choices=solver_choices(), default="both", help=STATUS_SOLVER_HELP)
    p.add_argument("--set", action="append", default=[], dest="overrides", metavar="KEY=VALUE", help=SET_HELP)
    p.add_argument("--results", default=None, type=folder_arg, metavar="DIR", help=RESULTS_HELP)
    p.add_argument("--state", action="append", choices=("done", "stale", "missing", "failed", "running", "excluded"),
                   help="only list targets in this state (repeatable)")

    p = sub.add_parser("clean", help="remove a target's outputs (result, log, failure record, checkpoints)",
                       epilog="exit status: 0 removed (or nothing to remove), 1 a target was busy or a file could "
                              "not be removed, 2 bad input (a symlinked folder: nothing removed through it)")
    runlike(p, solver_help=CLEAN_SOLVER_HELP)
    p.add_argument("--all-keys", action="store_true", help="also remove the target's stale results of other keys")

    # bench has a help of its own (the workloads); each workload's options are its module's parser
    # (benchmarks/<workload>.py), which gets the rest of argv: granbench bench dem-bed --help
    p = sub.add_parser("bench", help="performance benchmarks (particle-steps per second)",
                       description="Performance benchmarks: particle-steps per second of one workload. "
                                   "granbench bench WORKLOAD --help lists a workload's options.")
    work = p.add_subparsers(dest="name", required=True, metavar="WORKLOAD")
    for name, hlp in BENCHES.items():
        work.add_parser(name, help=hlp, add_help=False)

    p = sub.add_parser("report", help="run missing targets and build the comparison report", add_help=False)
    p = sub.add_parser("export", help="write an XDMF description for ParaView", add_help=False)
    p = sub.add_parser("sweep", help="expand a parameter grid into targets and run them", add_help=False)
    p = sub.add_parser("baseline", help="show or update regression baselines", add_help=False)
    p = sub.add_parser("import", help="import another code's or an experiment's wall forces (CSV) as "
                                      "solver external:NAME", add_help=False)
    p = sub.add_parser("show-result", help="what a result file is and the environment that made it "
                                           "(library versions, CPU, numba target, threads)", add_help=False)
    p = sub.add_parser("calibrate", help="fit μ(I) to steady DEM inclined flows of a chute case's grains "
                                         "(granbench calibrate --help)", add_help=False)
    return ap


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = build_parser()
    if argv and argv[0] in ("bench", *OWN_PARSER):
        a, rest = ap.parse_known_args(argv[:2] if argv[0] == "bench" else argv[:1])
        rest = argv[2:] if argv[0] == "bench" else argv[1:]
    else:
        a, rest = ap.parse_args(argv), []
    bad = _option_errors(a)
    if bad:
        print(bad, file=sys.stderr)
        return 2
    try:
        if a.cmd == "bench":
            return cmd_bench(a, rest)
        if a.cmd in OWN_PARSER:
            return int(OWN_PARSER[a.cmd](rest) or 0)
        return {"cases": cmd_cases, "show": cmd_show, "run": cmd_run, "status": cmd_status,
                "clean": cmd_clean}[a.cmd](a)
    except CaseError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into head & co.
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        print("interrupted: finished results are kept; unfinished targets left no complete file", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
