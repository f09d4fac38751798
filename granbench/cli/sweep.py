"""``granbench sweep``: expand a parameter grid over a case into runner targets.

    granbench sweep CASE --grid geometry.inclination_deg=30,35,40,45 --grid contact.damping_ratio=0.1,0.3
                   [--set KEY=VALUE …] [--solver dem|mpm|both] [-j N] [--dry-run] [--scheduler ADDRESS]
                   [--timeout S] [--results DIR] [--out DIR] [--force] [-q]

The Cartesian product of the ``--grid`` values (``K=a,b,c`` or an inclusive
numeric range ``K=start:stop:step``), each point applied as overrides on top of
CASE and the fixed ``--set`` values, gives one target per point and solver.
Every point is validated before anything runs: one bad point fails the sweep
up front with the loader's message (exit status 2). ``--dry-run`` lists the
targets with their state (done / stale / missing / failed / running) and runs
nothing. Targets run like ``granbench run`` (cached by key: a point that is
up to date is not rerun; ``-j`` local parallel; ``--scheduler`` dask). A failed
point does not stop the sweep: failures are listed at the end, exit status 1.

At the end a sweep table (printed, and CSV) and a figure (PNG: peak force vs
the first grid parameter, one line per solver and combination of the other
parameters) are written to ``--out`` (default ``<results>/sweeps``).

``--external NAME`` (repeatable) adds, for each point, the row of the imported result
``external:NAME`` (``granbench import … --name NAME``) whose case matches the point's (the case
with that point's overrides: :func:`cases.external.imported_results`), measured like the
solvers' rows; a point without one gets a row with state "no import" (or "stale import: why").
Nothing is run for it.

``--family column`` (a column-collapse case: θ = 0, no retaining wall, gate release; a grid over
``geometry.sample_height_m`` or ``geometry.gate_x_m``, i.e. over a = H0/L0) also writes the family
report of the sweep's results into ``--out`` (:func:`compare.column_family.build_family_report`:
deposit profiles, runout and final height against a with power-law fits; ``report.html``,
``report.md``, figures, ``runs.csv``, ``fits.csv``). A case that is not a column collapse, or a
grid that does not vary a, is refused before anything runs (exit status 2).

The table's measures are compare's (``compare.metrics.run_metrics``: filtered
peak and its time, static force over the detected plateau, arrival, runout,
dead-zone length and area), handed to the runner's sweep table
(:func:`cases.runner.sweep.table_rows`) by this command.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import textwrap
from pathlib import Path

from granbench.cases.limits import MAX_SWEEP_POINTS
from granbench.cases.loader import CaseError, load_case
from granbench.cases.runner import Interrupted, Target, default_results, run_targets, slug, sweep
from granbench.cases.runner.distributed import SchedulerUnreachable
from granbench.cases.solvers import names as solver_names
from .options import expand_solvers, solver_choices
from .options import RESULTS_HELP, SET_HELP, SOLVER_HELP, folder_arg, folder_error, job_count, positive_float


def sweep_metrics(path) -> dict:
    """The sweep table's columns (:data:`cases.runner.sweep.METRICS`) from compare's definitions."""
    from granbench.compare.metrics import run_metrics

    m = run_metrics(path)
    return {"peak_force_kN_m": m["peak_kN_m"], "t_peak_s": m["t_peak_s"], "static_force_kN_m": m["static_kN_m"],
            "arrival_time_s": m["arrival_s"], "front_max_m": m["runout_m"],
            "dead_zone_length_m": m.get("deadzone_length_m", float("nan")),
            "dead_zone_area_m2": m.get("deadzone_area_m2", float("nan"))}



def external_rows(spec: str, points, names, results_dir, metrics_fn) -> list[list[dict]]:
    """Per point, the rows of the imports ``external:<name>`` for ``names`` (see the module doc):
    grid values, solver, state ("imported", "no import", "stale import (why)", "unreadable (…)"),
    the measures (NaN where there is none) and the result path or why there is none."""
    import math

    from granbench.cases.external import imported_results
    out = []
    for p in points:
        found = imported_results(results_dir, load_case(spec, p.overrides))
        rows = []
        for name in names:
            solver = f"external:{name}"
            row = {k: v for k, v in p.values}
            row.update(solver=solver, **{m: math.nan for m in sweep.METRICS})
            if solver in found:
                row.update(state="imported", result=str(found[solver]))
                try:
                    row.update(metrics_fn(found[solver]))
                except (OSError, KeyError, ValueError) as e:
                    row.update(state=f"unreadable ({e})")
            elif solver in found.stale:
                path, why = found.stale[solver]
                row.update(state=f"stale import ({why})", result=str(path))
            else:
                row.update(state="no import", result=f"granbench import FILE.csv --name {name} --case {spec}"
                           + "".join(f" --set {o}" for o in p.overrides))
            rows.append(row)
        out.append(rows)
    return out


def _merge(rows, ext, nsolvers: int) -> list[dict]:
    """The solvers' rows (``nsolvers`` per point, in point order) with each point's import rows after them."""
    out = []
    for i, extra in enumerate(ext):
        out += rows[i * nsolvers:(i + 1) * nsolvers] + extra
    return out


FAMILY_KEYS = ("geometry.sample_height_m", "geometry.gate_x_m")   # what a = H0/L0 is made of


def family_error(case, grid) -> str | None:
    """Why ``--family column`` cannot be built for ``case`` and ``grid`` (None: it can)."""
    from granbench.compare.column_family import column_case_error

    why = column_case_error(case)
    if why:
        return why
    if not any(k in FAMILY_KEYS for k, _ in grid):
        return (f"the grid ({', '.join(k for k, _ in grid)}) does not vary a = H0/L0: sweep "
                f"{' or '.join(FAMILY_KEYS)}, e.g. --grid geometry.sample_height_m=0.0375,0.075,0.15")
    return None


def build_family(rows, out: Path) -> Path | None:
    """The column-collapse family report of the sweep's finished rows, into ``out``."""
    from granbench.compare.column_family import build_family_report

    paths = [r["result"] for r in rows if str(r.get("state", "")).startswith("done")
             and r.get("solver") in solver_names()]
    try:
        page = build_family_report(paths, out)
    except Exception as e:  # noqa: BLE001 — the sweep's table is written; say why the page is not
        print(f"\ncolumn family report: not written ({type(e).__name__}: {e})", file=sys.stderr)
        return None
    print(f"column family report: {page} ({len(paths)} result(s))")
    return page


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="granbench sweep", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("case", help="library name or path to a .toml, optionally :variant")
    ap.add_argument("--grid", action="append", default=[], metavar="KEY=v1,v2,…",
                    help="a swept key and its values (repeatable; Cartesian product); K=start:stop:step works too")
    ap.add_argument("--set", action="append", default=[], dest="overrides", metavar="KEY=VALUE",
                    help=SET_HELP + "; fixed for every point")
    ap.add_argument("--solver", choices=solver_choices(), default="both", help=SOLVER_HELP)
    ap.add_argument("-j", "--jobs", type=job_count, default=1,
                    help="targets run in parallel locally (default 1, at most 256)")
    ap.add_argument("--scheduler", default=None, metavar="ADDRESS", help="run on this dask.distributed scheduler")
    ap.add_argument("--timeout", type=positive_float, default=None, metavar="S", help="seconds before a worker is killed")
    ap.add_argument("--checkpoint-interval", type=positive_float, default=None, metavar="S",
                    help="wall seconds between checkpoints (default 300)")
    ap.add_argument("--dry-run", action="store_true", help="list the targets with their state; run nothing")
    ap.add_argument("--force", action="store_true", help="rerun points that are up to date")
    ap.add_argument("--results", default=None, type=folder_arg, metavar="DIR", help=RESULTS_HELP)
    ap.add_argument("--out", default=None, type=folder_arg,
                    help="folder of the sweep table and figure (default <results>/sweeps)")
    ap.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    ap.add_argument("--family", choices=("column",), default=None,
                    help="also build a family report from the sweep's results: 'column' = the column-collapse "
                         "family (runout and final height against a = H0/L0, power-law fits) in --out")
    ap.add_argument("--external", action="append", default=[], metavar="NAME",
                    help="add the rows of the imported results external:NAME whose case matches each point "
                         "(granbench import … --name NAME); repeatable")
    return ap


def main(argv=None, metrics_fn=None, outcome: dict | None = None) -> int:
    """The sweep command; ``metrics_fn(path) -> dict`` (keys of METRICS) fills the table
    (default: :func:`sweep_metrics`, compare's measures). ``outcome`` (the Python API's
    :func:`granbench.sweep`): a dict given the table's rows (``rows``), the runner's records
    (``records``) and the files written (``csv``, ``figure``, ``family_report``)."""
    metrics_fn = metrics_fn or sweep_metrics
    outcome = {} if outcome is None else outcome
    a = build_parser().parse_args(argv)
    try:
        grid = sweep.parse_grid(a.grid)
        count = 1
        for _, values in grid:   # counted before the product is built
            count *= len(values)
        if count > MAX_SWEEP_POINTS:
            raise ValueError(f"--grid {' × '.join(f'{k} ({len(v)})' for k, v in grid)} = {count:,} points; at most "
                             f"{MAX_SWEEP_POINTS:,} are allowed (cases.limits.MAX_SWEEP_POINTS: each point is a run "
                             "per solver)")
        points = sweep.expand(grid, a.overrides)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        base = load_case(a.case, a.overrides)
    except CaseError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    errors = sweep.validate(a.case, points)
    if errors:
        print(f"error: {len(errors)} of {len(points)} sweep point(s) are invalid; nothing was run", file=sys.stderr)
        for e in errors:
            print(f"  {e}", file=sys.stderr)
        return 2
    try:
        from granbench.cases.external import check_name
        for name in a.external:
            check_name(name)
    except CaseError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if a.family == "column":
        bad = family_error(base, grid)
        if bad:
            print(f"error: --family column: {bad}", file=sys.stderr)
            return 2
    solvers = expand_solvers(a.solver)
    results = Path(a.results) if a.results else default_results()
    if not a.dry_run:  # dask for --scheduler, the folders a sweep writes into: checked before anything runs
        from .options import scheduler_error
        bad = scheduler_error(a.scheduler)
        if bad:
            print(bad, file=sys.stderr)
            return 2
        bad = folder_error("--results", results) or folder_error("--out", Path(a.out) if a.out else results / "sweeps")
        if bad:
            print(bad, file=sys.stderr)
            return 2
    targets = [Target(a.case, s, p.overrides, results_dir=results) for p in points for s in solvers]
    keys = [k for k, _ in grid]
    sizes = " × ".join(str(len(v)) for _, v in grid)
    print(f"sweep {base.label}: {sizes} = {len(points)} point(s) × {len(solvers)} solver(s) = "
          f"{len(targets)} target(s)" + (f"; fixed: {', '.join(a.overrides)}" if a.overrides else ""))

    if a.dry_run:
        rows = []
        counts = {}
        for p in points:
            for s in solvers:
                t = targets[len(rows)]
                state, why = t.state()
                counts[state] = counts.get(state, 0) + 1
                rows.append([state, s, *(v for _, v in p.values), t.key, why])
        for i, extra in enumerate(external_rows(a.case, points, a.external, results, lambda path: {})
                                  if a.external else []):
            for r in extra:
                counts[r["state"].split(" (")[0]] = counts.get(r["state"].split(" (")[0], 0) + 1
                rows.append([r["state"], r["solver"], *(v for _, v in points[i].values), "—", r["result"]])
        head = ["state", "solver", *keys, "key", "why"]
        w = [max(len(h), *(len(str(r[i])) for r in rows)) for i, h in enumerate(head[:-1])]
        print("  ".join(h.ljust(w[i]) for i, h in enumerate(head[:-1])) + "  why")
        for r in rows:
            print("  ".join(str(x).ljust(w[i]) for i, x in enumerate(r[:-1])) + f"  {r[-1]}")
        imports = ("imported", "no import", "stale import", "unreadable")   # --external rows: nothing runs
        todo = sum(v for k, v in counts.items() if k != "done" and k not in imports) if not a.force \
            else len(targets)
        outcome["rows"] = [dict(zip(head, r)) for r in rows]
        print(f"dry run: nothing was run ({', '.join(f'{v} {k}' for k, v in sorted(counts.items()))}; "
              f"{todo} would run)")
        return 0

    from granbench.cases.runner.capability import unrunnable   # a solver's model that cannot run a point: before any worker
    unable = unrunnable(targets)
    for why in unable:
        print(f"error: {why}", file=sys.stderr)
    if unable:
        return 2
    try:
        recs = run_targets(targets, jobs=a.jobs, force=a.force, timeout=a.timeout, quiet=a.quiet,
                           scheduler=a.scheduler, checkpoint_interval=a.checkpoint_interval)
    except Interrupted:
        print("sweep interrupted: no table written; rerun the same command to continue", file=sys.stderr)
        return 130
    except SchedulerUnreachable as e:
        print(f"error: {e}", file=sys.stderr)
        return 2

    rows = sweep.table_rows(points, solvers, targets, recs, metrics_fn)
    if a.external:
        rows = _merge(rows, external_rows(a.case, points, a.external, results, metrics_fn), len(solvers))
    tag = hashlib.sha256(json.dumps([a.case, grid, a.overrides, solvers]).encode()).hexdigest()[:8]
    out = Path(a.out) if a.out else results / "sweeps"
    stem = f"{slug(base.label)}-{'-'.join(k.split('.')[-1] for k in keys)}-{tag}"
    csv_path, png_path = out / f"{stem}.csv", out / f"{stem}.png"
    outcome.update(rows=rows, records=recs, keys=keys)
    print()
    sweep.print_table(rows, keys, out=sys.stdout)   # the stream of now (redirected by the Python API)
    sweep.write_csv(rows, keys, csv_path)
    outcome["csv"] = csv_path
    ref = None
    if keys[0] == "geometry.inclination_deg" and base.reference.measured_peak_force_kN_m is not None \
            and "geometry.inclination_deg" not in " ".join(a.overrides):
        ref = (base.geometry.inclination_deg, base.reference.measured_peak_force_kN_m,
               f"experiment ({base.name}, {base.geometry.inclination_deg:g}°"
               + (", measured at full size)" if base.variant else ")"))
    try:
        sweep.plot(rows, keys, png_path, f"sweep of {base.label}: peak wall force", ref)
        outcome["figure"] = png_path
        print(f"\ntable: {csv_path}\nfigure: {png_path}")
    except Exception as e:  # noqa: BLE001 — a figure problem must not hide the table
        print(f"\ntable: {csv_path}\nfigure: not written ({type(e).__name__}: {e})", file=sys.stderr)

    if a.family == "column":
        outcome["family_report"] = build_family(rows, out)
    family_failed = a.family == "column" and outcome["family_report"] is None

    bad = [r for r in recs if r["status"] in ("failed", "locked")]
    if bad:
        print(f"\n{len(bad)} of {len(recs)} target(s) did not finish:", file=sys.stderr)
        for r in bad:
            print(f"  {r['status']}: {r['target']}: {r['why']}" + (f" (record: {r['record']})" if r.get("record")
                                                                  else ""), file=sys.stderr)
            if r.get("log_tail"):
                print(textwrap.indent("\n".join(r["log_tail"].splitlines()[-6:]), "      | "), file=sys.stderr)
        return 1
    return 1 if family_failed else 0


if __name__ == "__main__":
    sys.exit(main())
