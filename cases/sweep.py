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

The table's measures are compare's (``compare.metrics.run_metrics``: filtered
peak and its time, static force over the detected plateau, arrival, runout,
dead-zone length and area); ``granbench sweep`` enters through
``compare.cli_sweep``, which hands that function to :func:`main`.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import itertools
import json
import math
import re
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .loader import CaseError, load_case

# ------------------------------------------------------------------ grid


@dataclass(frozen=True)
class Point:
    """One grid point: the grid values (key → raw text) and the full override tuple."""

    values: tuple          # ((key, raw value), …) in grid order
    overrides: tuple       # fixed --set overrides + the grid values as "key=value"

    def label(self) -> str:
        return ", ".join(f"{k}={v}" for k, v in self.values)


def _range(text: str) -> list[str] | None:
    m = re.fullmatch(r"\s*(-?[\d.eE+-]+)\s*:\s*(-?[\d.eE+-]+)\s*:\s*([\d.eE+-]+)\s*", text)
    if not m:
        return None
    try:
        a, b, step = (float(x) for x in m.groups())
    except ValueError:
        return None
    if step <= 0:
        raise ValueError(f"range {text!r}: the step must be > 0")
    n = int(math.floor((b - a) / step + 1e-9)) + 1
    if n < 1 or n > 10000:
        raise ValueError(f"range {text!r} gives {n} values")
    vals = [a + i * step for i in range(n)]
    ints = all(float(x).is_integer() for x in (a, b, step))
    return [str(int(round(v))) if ints else f"{v:.12g}" for v in vals]


def parse_grid(items) -> list[tuple[str, list[str]]]:
    """``["geometry.inclination_deg=30,35", …]`` → [("geometry.inclination_deg", ["30", "35"]), …]."""
    grid, seen = [], set()
    for item in items:
        if "=" not in item:
            raise ValueError(f"--grid {item!r}: expected KEY=v1,v2,… (e.g. geometry.inclination_deg=30,35,40)")
        key, raw = (s.strip() for s in item.split("=", 1))
        if not key or "." not in key:
            raise ValueError(f"--grid {item!r}: the key must read block.key (e.g. geometry.inclination_deg)")
        if key in seen:
            raise ValueError(f"--grid {key} given twice")
        seen.add(key)
        values = _range(raw)
        if values is None:
            values = [v.strip() for v in raw.split(",")]
        if not values or any(v == "" for v in values):
            raise ValueError(f"--grid {item!r}: empty value in the list")
        if len(set(values)) != len(values):
            raise ValueError(f"--grid {item!r}: a value is repeated")
        grid.append((key, values))
    if not grid:
        raise ValueError("a sweep needs at least one --grid KEY=v1,v2,…")
    return grid


def expand(grid, fixed=()) -> list[Point]:
    """Cartesian product of the grid (first key varies slowest), each with the fixed overrides first."""
    fixed = tuple(fixed)
    clash = {o.split("=", 1)[0].strip() for o in fixed} & {k for k, _ in grid}
    if clash:
        raise ValueError(f"{', '.join(sorted(clash))} given both as --set and as --grid")
    keys = [k for k, _ in grid]
    out = []
    for combo in itertools.product(*(vals for _, vals in grid)):
        values = tuple(zip(keys, combo))
        out.append(Point(values, fixed + tuple(f"{k}={v}" for k, v in values)))
    return out


def validate(spec: str, points) -> list[str]:
    """The CaseError message of every point that does not load (empty: all valid)."""
    errors = []
    for p in points:
        try:
            load_case(spec, p.overrides)
        except CaseError as e:
            errors.append(f"point [{p.label()}]: {e}")
    return errors


# ------------------------------------------------------------------ metrics
# The measures come from compare (one implementation of every derived measure,
# DESIGN.md §5): cases may not import compare, so `granbench sweep` runs through
# compare.cli_sweep, which passes compare's metrics function in as `metrics_fn`
# (a callable path -> dict with the keys of METRICS).

HEADERS = {"peak_force_kN_m": "peak kN/m", "t_peak_s": "t_peak s", "static_force_kN_m": "static kN/m",
           "arrival_time_s": "arrival s", "front_max_m": "runout m", "dead_zone_length_m": "dead-zone L m",
           "dead_zone_area_m2": "dead-zone A m²"}
METRICS = tuple(HEADERS)


# ------------------------------------------------------------------ table + figure
def table_rows(points, solvers, targets, recs=None, metrics_fn=None) -> list[dict]:
    """One row per (point, solver): grid values, state, measures (NaN where there is no result).

    With the run's records, a target this sweep finished or found up to date is read from the
    file the record names, even if a source edit since made it stale (state then says so)."""
    recs = recs or [None] * len(targets)
    rows = []
    it = iter(zip(targets, recs))
    for p in points:
        for s in solvers:
            t, rec = next(it)
            state, why = t.state()
            path = t.path
            if rec and rec.get("status") in ("done", "skipped") and Path(rec.get("path", "")).is_file():
                path = Path(rec["path"])
                if state != "done":
                    state = "done (stale now)"
                else:
                    state = "done"
            row = {k: v for k, v in p.values}
            row.update(solver=s, state=state)
            if state.startswith("done"):
                try:
                    row.update(metrics_fn(path))
                except (OSError, KeyError, ValueError) as e:
                    row.update({m: math.nan for m in METRICS}, state=f"unreadable ({e})")
            else:
                row.update({m: math.nan for m in METRICS})
            row["result"] = str(path) if state.startswith("done") else (rec or {}).get("why", why)
            rows.append(row)
    return rows


def _fmt(v):
    if isinstance(v, float):
        return "—" if math.isnan(v) else f"{v:.4g}"
    return str(v)


def print_table(rows, keys, out=sys.stdout):
    cols = [*keys, "solver", "state", *METRICS]
    head = [HEADERS.get(c, c) for c in cols]
    cells = [[_fmt(r.get(c, "")) for c in cols] for r in rows]
    w = [max(len(h), *(len(c[i]) for c in cells)) for i, h in enumerate(head)]
    print("  ".join(h.ljust(w[i]) for i, h in enumerate(head)), file=out)
    for c in cells:
        print("  ".join(x.ljust(w[i]) for i, x in enumerate(c)), file=out)


def write_csv(rows, keys, path: Path):
    cols = [*keys, "solver", "state", *METRICS, "result"]
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({c: ("" if isinstance(r.get(c), float) and math.isnan(r[c]) else r.get(c, "")) for c in cols})


def _num(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def plot(rows, keys, path: Path, title: str, reference=None):
    """Peak normal wall force per unit width against the first grid parameter: one line per solver
    (× combination of the other parameters); ``reference`` = (x, kN/m, label) for a measured point."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first, others = keys[0], keys[1:]
    xs_all = [r[first] for r in rows]
    numeric = all(_num(x) is not None for x in xs_all)
    order = sorted(set(xs_all), key=lambda x: _num(x) if numeric else xs_all.index(x))
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    groups = {}
    for r in rows:
        groups.setdefault((r["solver"], tuple(r[k] for k in others)), []).append(r)
    styles = {"dem": ("o", "-"), "mpm": ("s", "--")}
    for (solver, combo), rs in sorted(groups.items()):
        rs = sorted(rs, key=lambda r: order.index(r[first]))
        x = [_num(r[first]) if numeric else order.index(r[first]) for r in rs]
        y = [r["peak_force_kN_m"] for r in rs]
        lab = solver.upper() + ("" if not others else " (" + ", ".join(f"{k.split('.')[-1]}={v}"
                                                                       for k, v in zip(others, combo)) + ")")
        mk, ls = styles.get(solver, ("^", ":"))
        ax.plot(x, y, marker=mk, linestyle=ls, label=lab)
    if reference is not None and numeric:
        ax.plot([reference[0]], [reference[1]], marker="*", markersize=14, color="k", linestyle="none",
                label=reference[2])
    if not numeric:
        ax.set_xticks(range(len(order)), order)
    unit = {"deg": "deg", "m": "m", "s": "s", "Pa": "Pa", "N_m": "N/m", "kg_m3": "kg/m³"}
    u = next((unit[s] for s in unit if first.endswith("_" + s)), "")
    ax.set_xlabel(f"{first}" + (f" ({u})" if u else ""))
    ax.set_ylabel("peak normal force on the retaining wall (kN/m)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ------------------------------------------------------------------ command
def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="granbench sweep", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("case", help="library name or path to a .toml, optionally :variant")
    ap.add_argument("--grid", action="append", default=[], metavar="KEY=v1,v2,…",
                    help="a swept key and its values (repeatable; Cartesian product); K=start:stop:step works too")
    ap.add_argument("--set", action="append", default=[], dest="overrides", metavar="KEY=VALUE",
                    help="a fixed override for every point")
    ap.add_argument("--solver", choices=("dem", "mpm", "both"), default="both")
    ap.add_argument("-j", "--jobs", type=int, default=1, help="targets run in parallel locally (default 1)")
    ap.add_argument("--scheduler", default=None, metavar="ADDRESS", help="run on this dask.distributed scheduler")
    ap.add_argument("--timeout", type=float, default=None, metavar="S", help="seconds before a worker is killed")
    ap.add_argument("--checkpoint-interval", type=float, default=None, metavar="S")
    ap.add_argument("--dry-run", action="store_true", help="list the targets with their state; run nothing")
    ap.add_argument("--force", action="store_true", help="rerun points that are up to date")
    ap.add_argument("--results", default=None, help="results folder (default: ./results or $GRANBENCH_RESULTS)")
    ap.add_argument("--out", default=None, help="folder of the sweep table and figure (default <results>/sweeps)")
    ap.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    return ap


def main(argv=None, metrics_fn=None) -> int:
    """The sweep command; ``metrics_fn(path) -> dict`` (keys of METRICS) fills the table."""
    if metrics_fn is None:
        raise TypeError("cases.sweep.main needs metrics_fn; run it as `granbench sweep` (compare.cli_sweep)")
    from .runner import Interrupted, Target, _slug, default_results, run_targets

    a = build_parser().parse_args(argv)
    try:
        grid = parse_grid(a.grid)
        points = expand(grid, a.overrides)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        base = load_case(a.case, a.overrides)
    except CaseError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    errors = validate(a.case, points)
    if errors:
        print(f"error: {len(errors)} of {len(points)} sweep point(s) are invalid; nothing was run", file=sys.stderr)
        for e in errors:
            print(f"  {e}", file=sys.stderr)
        return 2
    solvers = ("dem", "mpm") if a.solver == "both" else (a.solver,)
    results = Path(a.results) if a.results else default_results()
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
        head = ["state", "solver", *keys, "key", "why"]
        w = [max(len(h), *(len(str(r[i])) for r in rows)) for i, h in enumerate(head[:-1])]
        print("  ".join(h.ljust(w[i]) for i, h in enumerate(head[:-1])) + "  why")
        for r in rows:
            print("  ".join(str(x).ljust(w[i]) for i, x in enumerate(r[:-1])) + f"  {r[-1]}")
        todo = sum(v for k, v in counts.items() if k != "done") if not a.force else len(targets)
        print(f"dry run: nothing was run ({', '.join(f'{v} {k}' for k, v in sorted(counts.items()))}; "
              f"{todo} would run)")
        return 0

    try:
        recs = run_targets(targets, jobs=a.jobs, force=a.force, timeout=a.timeout, quiet=a.quiet,
                           scheduler=a.scheduler, checkpoint_interval=a.checkpoint_interval)
    except Interrupted:
        print("sweep interrupted: no table written; rerun the same command to continue", file=sys.stderr)
        return 130

    rows = table_rows(points, solvers, targets, recs, metrics_fn)
    tag = hashlib.sha256(json.dumps([a.case, grid, a.overrides, solvers]).encode()).hexdigest()[:8]
    out = Path(a.out) if a.out else results / "sweeps"
    stem = f"{_slug(base.label)}-{'-'.join(k.split('.')[-1] for k in keys)}-{tag}"
    csv_path, png_path = out / f"{stem}.csv", out / f"{stem}.png"
    print()
    print_table(rows, keys)
    write_csv(rows, keys, csv_path)
    ref = None
    if keys[0] == "geometry.inclination_deg" and base.reference.measured_peak_force_kN_m is not None \
            and "geometry.inclination_deg" not in " ".join(a.overrides):
        ref = (base.geometry.inclination_deg, base.reference.measured_peak_force_kN_m,
               f"experiment ({base.name}, {base.geometry.inclination_deg:g}°"
               + (", measured at full size)" if base.variant else ")"))
    try:
        plot(rows, keys, png_path, f"sweep of {base.label}: peak wall force", ref)
        print(f"\ntable: {csv_path}\nfigure: {png_path}")
    except Exception as e:  # noqa: BLE001 — a figure problem must not hide the table
        print(f"\ntable: {csv_path}\nfigure: not written ({type(e).__name__}: {e})", file=sys.stderr)

    bad = [r for r in recs if r["status"] in ("failed", "locked")]
    if bad:
        print(f"\n{len(bad)} of {len(recs)} target(s) did not finish:", file=sys.stderr)
        for r in bad:
            print(f"  {r['status']}: {r['target']}: {r['why']}" + (f" (record: {r['record']})" if r.get("record")
                                                                  else ""), file=sys.stderr)
            if r.get("log_tail"):
                print(textwrap.indent("\n".join(r["log_tail"].splitlines()[-6:]), "      | "), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
