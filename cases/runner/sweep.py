"""Parameter sweeps: a grid of override values over a case → runner targets, and the sweep table.

The Cartesian product of the grid values (``K=a,b,c`` or an inclusive numeric
range ``K=start:stop:step``, :func:`parse_grid`), each point applied as overrides
on top of the case and the fixed overrides (:func:`expand`), gives one target per
point and solver; :func:`validate` loads every point before anything runs. The
table (:func:`table_rows`, :func:`print_table`, :func:`write_csv`) and the figure
(:func:`plot`: peak force vs the first grid parameter) are filled from the
result files by a ``metrics_fn(path) -> dict`` with the keys of :data:`METRICS`,
which the caller passes in: the measures are compare's, and the runner does not
import granbench.compare. The command (``granbench sweep``) is :mod:`granbench.cli.sweep`.
"""

from __future__ import annotations

import csv
import itertools
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path

from ..loader import CaseError, load_case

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
# DESIGN.md §5): the runner may not import compare, so the command line
# (granbench.cli.sweep) passes compare's metrics function in as `metrics_fn`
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
    from ..solvers import find, order_key
    for (solver, combo), rs in sorted(groups.items(), key=lambda kv: (order_key(kv[0][0]), kv[0][1])):
        rs = sorted(rs, key=lambda r: order.index(r[first]))
        x = [_num(r[first]) if numeric else order.index(r[first]) for r in rs]
        y = [r["peak_force_kN_m"] for r in rs]
        d = find(solver)
        lab = (d.label if d is not None else solver) + ("" if not others else " (" + ", ".join(f"{k.split('.')[-1]}={v}"
                                                                       for k, v in zip(others, combo)) + ")")
        mk, ls = (d.marker, d.linestyle) if d is not None else ("^", ":")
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
