"""Regression baselines: stored metrics of the regression cases and their tolerances.

A baseline file ``tests/baselines/<case>__<solver>.json`` holds, for one case and
solver, the metrics of an ensemble of realizations — the nominal run and the runs that
measure the variability (DEM: other packing seeds; MPM: other grid spacings; a DEM lattice
sample: other time steps) — their mean, spread (sample standard deviation s over the n
runs) and the tolerance of each metric: a prediction interval for one new realization::

    value = mean of the n runs,   tolerance = max(TOL_MULTIPLE × s × √(1 + 1/n), floor)

with ``floor`` a small absolute value per metric (one output interval for
times, 1 % of the mean for forces and lengths), so that a metric that
happens not to vary between seeds still gets a non-zero, stated tolerance. The band is
centred on the ensemble mean, not on the nominal run (issue 23): a run on another machine,
with other library versions or after a change of the summation order is another
realization of the same physics, which falls within ± TOL_MULTIPLE × s √(1 + 1/n) of the
mean with the chance the Student-t tail leaves (with n = 12, TOL_MULTIPLE = 4: 0.2 % per
metric), whereas a band of 3 s around one realization (the old rule) holds a new one only
within 2.1 of its standard deviations (3.5 %). The scatter between machines and library
versions was measured separately and is nil for the DEM and MPM baselines
(tests/baselines/CHANGELOG.md, 2026-12-18): they are bitwise the same under numba's host and
generic targets, glibc's FMA and SSE2 libm, NumPy with and without AVX2 loops, OpenBLAS's
Prescott kernels, and numpy 1.26/numba 0.59/taichi 1.7.0 against numpy 2.4/numba 0.68/taichi
1.7.4, so the seed (or grid) ensemble is the whole spread.

Metrics (:func:`metrics_for`): every case gets the deposit measures — runout
(99 % front), centroid travel and deposit centroid height; a case with a
retaining wall also gets the wall-force measures — peak normal force per unit
width and its time, static force and arrival time. The wall forces of the chute
cases are set by the mass and the base friction and hardly move with the
grain-contact parameters (a 53° → 25° contact friction, a damping ratio
0.3 → 0.1 or a 4× softer spring stay within the seed spread); the deposit of a
column collapse does follow the contact friction, which is why the regression
tier includes one.

A baseline also records the solver's hash of the case (what the solver reads:
:meth:`cases.schema.Case.solver_hash`); :func:`provenance_mismatch` reports a
case edited since its baseline was measured.

An imported result (solver ``external:<name>``, cases/external.py) is set against these
intervals by :func:`interval_check` (``granbench baseline check CASE --external NAME``): which of
its metrics fall inside our DEM / MPM baseline ± tolerance; the baselines themselves are ours only.

Baselines change only through ``granbench baseline update CASE --solver S
--reason "…"``, which appends the reason and every old → new value to
``tests/baselines/CHANGELOG.md``. ``granbench baseline check`` compares the
current code's nominal run with the stored values.

This module is pure: it computes metrics from result files, builds the baseline
record from the result files and values it is given, compares and stores. The
runs themselves (nominal and variability targets) are started by the command
line (:mod:`granbench.cli.baseline`); compare never starts a run.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
from pathlib import Path

import numpy as np

from granbench.cases.loader import load_case
from granbench.cases.results import read_result
from granbench.cases.solvers import descriptor


ROOT = Path(__file__).resolve().parents[1]
BASELINE_DIR = Path(os.environ.get("GRANBENCH_BASELINES") or ROOT / "tests" / "baselines")
"""Where baselines and their CHANGELOG.md live: ``$GRANBENCH_BASELINES`` (a folder of your own, e.g. the
baselines of a solver you add), else the repository's tests/baselines."""
CHANGELOG = BASELINE_DIR / "CHANGELOG.md"

WALL_METRICS = {  # metric → (unit, floor rule)
    "peak_kN_m": ("kN/m", "rel"),
    # the loading time (filtered force first at 90 % of the static force), not the time of the maximum:
    # a 30° force history rises to a plateau and its maximum may sit anywhere on it (issue 23: t_peak of
    # chute_30:small moved by 0.155 s between two machines, over its band of 3 seeds' spreads)
    "t_rise90_s": ("s", "interval"),
    "static_kN_m": ("kN/m", "rel"),
    "arrival_s": ("s", "interval"),
}
DEPOSIT_METRICS = {
    "runout_m": ("m", "rel"),
    "centroid_travel_m": ("m", "rel"),
    "deposit_centroid_z_m": ("m", "rel"),
}
# bodies cases (compare/report_bodies.py analyse_bodies_run): the drive torque of the driven body
# (filtered, steady-window mean) for every kind; the drum adds its moment balance and the dynamic
# angle of repose, the mixer the Lacey index; floors: 1 % of a torque, 0.5° of an angle, 0.02 of an index
DRUM_METRICS = {
    "drive_torque_Nm": ("N·m", "rel"),
    "moment_balance_Nm": ("N·m", "rel"),
    "repose_deg": ("°", "angle"),
}
MIXER_METRICS = {
    "drive_torque_Nm": ("N·m", "rel"),
    "lacey_window": ("1", "index"),
    "lacey_end": ("1", "index"),
}
METRICS = {**WALL_METRICS, **DEPOSIT_METRICS, **DRUM_METRICS, **MIXER_METRICS}
ANGLE_FLOOR_DEG = 0.5
INDEX_FLOOR = 0.02


def metrics_for(case) -> dict:
    """The baseline metrics of a case, from its family (compare/families.py): deposit measures, plus
    wall forces if it has a wall; a drum's or a mixer's body measures."""
    from .families import family
    m = family(case).baseline_metrics
    if not m:
        raise ValueError(f"{case.label}: no baseline metrics for a case of the {case.family!r} family")
    return dict(m)


TOL_MULTIPLE = 4.0
REL_FLOOR = 0.01
def baseline_path(spec: str, solver: str) -> Path:
    return BASELINE_DIR / f"{spec.replace(':', '__')}__{solver}.json"


def _ensemble_hook(solver: str, hook: str):
    fn = getattr(descriptor(solver), hook)
    if fn is None:
        raise ValueError(f"solver {solver!r} declares no {hook!r} (its descriptor): it has no ensemble or baseline")
    return fn


def variability_overrides(spec: str, solver: str) -> list:
    """Override sets for a baseline's variability runs: the solver's descriptor's ``variations``
    (DEM: packing seeds, or dt_safety factors for a lattice sample whose grains do not depend on the
    seed: the flows are chaotic, so a different step gives a different trajectory of the same
    physics; MPM: grid spacings)."""
    return _ensemble_hook(solver, "variations")(load_case(spec))


def ensemble_overrides(case, solver: str, n: int) -> list:
    """The members of a report's ensemble (``granbench report --seeds N``) besides the nominal run:
    ``[(label, overrides)]``, from the solver's descriptor's ``ensemble`` (DEM: N − 1 other packing
    seeds, the baseline's seeds first so the runs a baseline made are reused, or dt_safety factors
    for a lattice sample; MPM: the grid spacing × 0.8 and × 1.25, whatever N). The nominal member's
    own label: :func:`nominal_label`."""
    if n < 2:
        return []
    return _ensemble_hook(solver, "ensemble")(case, n)


def nominal_label(case, solver: str) -> str:
    """What the nominal run is within an ensemble: its seed, dt_safety or grid spacing."""
    return _ensemble_hook(solver, "nominal_label")(case)


def _floor(metric: str, nominal: float, interval: float) -> float:
    rule = METRICS[metric][1]
    if rule == "interval":
        return interval
    if rule == "angle":
        return ANGLE_FLOOR_DEG
    if rule == "index":
        return INDEX_FLOOR
    return REL_FLOOR * abs(nominal) if math.isfinite(nominal) else 0.0


def summarise(nominal: dict, variations: list[dict], interval: float, metrics: dict = METRICS) -> dict:
    """Per metric: the ensemble mean (``value``), the nominal run's value, the spread (sample std
    over all runs) and the tolerance of one new realization (module docstring)."""
    out = {}
    for m, (unit, _) in metrics.items():
        vals = np.array([nominal.get(m, math.nan)] + [v.get(m, math.nan) for v in variations], float)
        finite = vals[np.isfinite(vals)]
        n = len(finite)
        spread = float(np.std(finite, ddof=1)) if n > 1 else math.nan
        mean = float(np.mean(finite)) if n else math.nan
        floor = _floor(m, mean, interval)
        widen = math.sqrt(1.0 + 1.0 / n) if n else 1.0
        tol = max(TOL_MULTIPLE * spread * widen, floor) if math.isfinite(spread) else floor
        out[m] = {"value": mean, "nominal": float(vals[0]), "unit": unit, "spread": spread, "tolerance": tol,
                  "n": n, "runs": [float(v) for v in vals],
                  "rule": f"max({TOL_MULTIPLE:g} × spread × √(1 + 1/{n}), floor {floor:.4g} {unit}) about the mean "
                          f"of {n} runs"}
    return out


def compare_to_baseline(metrics: dict, baseline: dict) -> list[str]:
    """Messages for every metric outside its tolerance (empty: all within)."""
    bad = []
    for m, b in baseline["metrics"].items():
        v = metrics.get(m, math.nan)
        ok = (math.isfinite(v) and math.isfinite(b["value"]) and abs(v - b["value"]) <= b["tolerance"]) \
            or (not math.isfinite(v) and not math.isfinite(b["value"]))
        if not ok:
            bad.append(f"{baseline['case']} / {baseline['solver']}: {m} = {v:.5g} {b['unit']}, baseline "
                       f"{b['value']:.5g} ± {b['tolerance']:.3g} {b['unit']} ({b['rule']}; "
                       f"off by {v - b['value']:+.4g})")
    return bad


def interval_check(metrics: dict, baseline: dict) -> list[dict]:
    """Where another result's metrics (an import, ``external:<name>``) fall against one of our
    baselines: per baseline metric a row with ``metric``, ``unit``, ``value``, the baseline
    ``nominal`` and ``tolerance``, the interval ``lo``, ``hi`` (nominal ∓ tolerance) and ``verdict``:
    "inside" (|value − nominal| ≤ tolerance, the rule of :func:`compare_to_baseline`), "outside",
    or "not given" (the value is NaN or missing: e.g. a deposit measure of an import without
    snapshots; never counted either way)."""
    rows = []
    for m, b in baseline["metrics"].items():
        try:
            v = float(metrics.get(m, math.nan))
        except (TypeError, ValueError):
            v = math.nan
        nom, tol = float(b["value"]), float(b["tolerance"])
        if not math.isfinite(v):
            verdict = "not given"
        elif math.isfinite(nom) and abs(v - nom) <= tol:
            verdict = "inside"
        else:
            verdict = "outside"
        rows.append({"metric": m, "unit": b.get("unit", ""), "value": v, "nominal": nom, "tolerance": tol,
                     "lo": nom - tol, "hi": nom + tol, "verdict": verdict})
    return rows


def provenance_mismatch(baseline: dict, case, solver: str) -> str:
    """A message if the case as the solver reads it changed since the baseline was
    measured (its physics, preparation, output or numerics), else ''."""
    now = case.solver_hash(solver)
    then = baseline.get("solver_case_hash")
    if then is None:
        return (f"{baseline['case']} / {solver}: the baseline records no solver case hash; "
                f"re-measure it with granbench baseline update")
    if then != now:
        return (f"{baseline['case']} / {solver}: the case definition changed since the baseline was measured "
                f"(solver case hash {then} → {now}); if the change is intended, run "
                f"granbench baseline update {baseline['case']} --solver {solver} --reason '…'")
    return ""


def load_baseline(spec: str, solver: str) -> dict:
    p = baseline_path(spec, solver)
    if not p.exists():
        raise FileNotFoundError(f"no baseline for {spec} / {solver} ({p}); create one with "
                                f"granbench baseline update {spec} --solver {solver} --reason '…'")
    return json.loads(p.read_text())


def metrics_of(path) -> dict:
    """The baseline metrics of one result file (a bodies case's through compare.report_bodies)."""
    from .families import family     # a bodies case's through compare.report_bodies (matplotlib then)
    r = read_result(path)
    return family(r.case).analyse(r)


def baseline_record(spec: str, solver: str, case, nominal_path, variation_paths, variability, *,
                    target_key: str, source_version: str) -> dict:
    """The baseline record of one case and solver from its finished runs.

    ``case``: the nominal resolved case; ``nominal_path``, ``variation_paths``: the result
    files of the nominal and the variability runs; ``variability``: the override sets of
    those runs; ``target_key`` and ``source_version``: the nominal run's key and solver
    source version (provenance, given by the caller that ran them)."""
    res = read_result(nominal_path)
    return {
        "case": spec, "solver": solver, "case_hash": case.content_hash,
        "solver_case_hash": case.solver_hash(solver), "target_key": target_key,
        "solver_version": res.attrs.get("solver_version", ""), "source_version": source_version,
        "git_commit": res.attrs.get("git_commit", ""), "dt_s": float(res.attrs["dt_s"]),
        "date": _dt.date.today().isoformat(),
        "variability": [list(v) for v in variability],
        "tolerance_multiple": TOL_MULTIPLE,
        "metrics": summarise(metrics_of(nominal_path), [metrics_of(p) for p in variation_paths],
                             case.output.timeseries_interval_s, metrics_for(case)),
    }


def require_reason(reason: str) -> str:
    """The stripped reason of a baseline update; ValueError if there is none."""
    if not reason or not reason.strip():
        raise ValueError("a baseline update needs --reason")
    return reason.strip()


def store(spec: str, solver: str, new: dict, reason: str) -> dict:
    """Store ``new`` as the baseline of (spec, solver), logging the reason and old → new values
    in the changelog."""
    reason = require_reason(reason)
    p = baseline_path(spec, solver)
    old = json.loads(p.read_text()) if p.exists() else None
    BASELINE_DIR.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(new, indent=2, sort_keys=True) + "\n")
    lines = [f"\n## {new['date']} — {spec} / {solver}\n", f"Reason: {reason}\n",
             f"Case hash {new['case_hash']}, source {new['source_version']}, commit {new['git_commit']}\n\n",
             "| metric | old | new | tolerance |\n|---|---|---|---|\n"]
    for m, b in new["metrics"].items():
        o = old["metrics"][m]["value"] if old and m in old.get("metrics", {}) else math.nan
        lines.append(f"| {m} ({b['unit']}) | {o:.5g} | {b['value']:.5g} | ± {b['tolerance']:.3g} |\n")
    if not CHANGELOG.exists():
        CHANGELOG.write_text("# Baseline changelog\n\nEvery change of tests/baselines/*.json, with its reason.\n")
    with open(CHANGELOG, "a") as f:
        f.writelines(lines)
    return new
