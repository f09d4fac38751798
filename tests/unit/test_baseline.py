"""granbench.compare.baseline: tolerances from measured spread, the failure message, the
provenance check and the changelog written by an update (no solver runs: the
measurement is replaced by fixed numbers)."""

import json
import math

import numpy as np
import pytest

from granbench.cases import load_case
from granbench.cli import baseline as CB
from granbench.compare import baseline as B


def test_metrics_for_wall_and_free_cases():
    wall = B.metrics_for(load_case("chute_40:small"))
    free = B.metrics_for(load_case("column_collapse"))
    assert set(B.WALL_METRICS) <= set(wall) and set(B.DEPOSIT_METRICS) <= set(wall)
    assert set(free) == set(B.DEPOSIT_METRICS), "a case without a wall has no wall-force metric"


def test_tolerance_is_a_prediction_interval_about_the_ensemble_mean():
    nominal = {"peak_kN_m": 0.30, "t_rise90_s": 0.50}
    runs = [{"peak_kN_m": v, "t_rise90_s": 0.50} for v in (0.28, 0.33, 0.31)]
    s = B.summarise(nominal, runs, interval=0.005, metrics={k: B.METRICS[k] for k in nominal})
    vals = [0.30, 0.28, 0.33, 0.31]
    sd = float(np.std(vals, ddof=1))
    assert s["peak_kN_m"]["spread"] == pytest.approx(sd, rel=1e-12)
    # centred on the mean of the 4 runs (not the nominal 0.30), widened by √(1 + 1/n) for one new realization
    assert s["peak_kN_m"]["value"] == pytest.approx(np.mean(vals), rel=1e-12) and s["peak_kN_m"]["nominal"] == 0.30
    assert s["peak_kN_m"]["tolerance"] == pytest.approx(B.TOL_MULTIPLE * sd * math.sqrt(1 + 1 / 4), rel=1e-12)
    assert s["peak_kN_m"]["runs"] == vals and s["peak_kN_m"]["n"] == 4
    # no variation at all: the floor (one output interval for a time) applies
    assert s["t_rise90_s"]["spread"] == 0.0 and s["t_rise90_s"]["tolerance"] == 0.005


def test_a_new_realization_falls_inside_the_band_as_the_t_tail_says():
    """The band is what it claims: draws of a normal ensemble (n = 12 realizations) and one new draw;
    the new draw falls outside 4 s √(1 + 1/12) about the mean in about 0.2 % of the trials (Student t,
    11 degrees of freedom: 2 P(t > 4) = 0.0021) — the old rule (3 s about one realization) in 3.5 %."""
    rng = np.random.default_rng(5)
    trials, n, out_new, out_old = 20000, 12, 0, 0
    for _ in range(trials):
        x = rng.normal(0.0, 1.0, n + 1)
        s = B.summarise({"peak_kN_m": x[0]}, [{"peak_kN_m": v} for v in x[1:n]], interval=0.0,
                        metrics={"peak_kN_m": ("kN/m", "interval")})["peak_kN_m"]
        out_new += abs(x[n] - s["value"]) > s["tolerance"]
        out_old += abs(x[n] - x[0]) > 3.0 * s["spread"]
    assert 0.0005 < out_new / trials < 0.005, out_new / trials
    assert 0.02 < out_old / trials < 0.06, out_old / trials


def test_relative_floor_when_runs_agree():
    s = B.summarise({"runout_m": 0.5}, [{"runout_m": 0.5}], interval=0.005, metrics={"runout_m": ("m", "rel")})
    assert s["runout_m"]["tolerance"] == pytest.approx(B.REL_FLOOR * 0.5)


def _baseline(value=0.30, tol=0.03):
    return {"case": "chute_40:small", "solver": "dem",
            "metrics": {"peak_kN_m": {"value": value, "unit": "kN/m", "tolerance": tol, "spread": tol / 3,
                                      "rule": "max(3 × spread, floor 0.003 kN/m)"}}}


def test_within_tolerance_passes_outside_fails_with_full_message():
    assert B.compare_to_baseline({"peak_kN_m": 0.329}, _baseline()) == []
    bad = B.compare_to_baseline({"peak_kN_m": 0.35}, _baseline())
    assert len(bad) == 1
    msg = bad[0]
    # names the case, solver, metric, value, baseline, tolerance, rule and the offset
    for part in ("chute_40:small / dem", "peak_kN_m = 0.35 kN/m", "baseline 0.3 ± 0.03 kN/m",
                 "3 × spread", "off by +0.05"):
        assert part in msg, (part, msg)


def test_missing_metric_fails_but_nan_on_both_sides_passes():
    assert B.compare_to_baseline({}, _baseline()), "a metric the run no longer produces must fail"
    assert B.compare_to_baseline({"peak_kN_m": math.nan}, _baseline())
    assert B.compare_to_baseline({"peak_kN_m": math.nan}, _baseline(value=math.nan)) == []


def test_provenance_mismatch_names_both_hashes():
    case = load_case("chute_40:small")
    b = {"case": "chute_40:small", "solver_case_hash": case.solver_hash("dem")}
    assert B.provenance_mismatch(b, case, "dem") == ""
    edited = load_case("chute_40:small", ("contact.friction_angle_deg=25",))
    msg = B.provenance_mismatch(b, edited, "dem")
    assert case.solver_hash("dem") in msg and edited.solver_hash("dem") in msg and "baseline update" in msg
    # the DEM contact block is not what MPM reads
    bm = {"case": "chute_40:small", "solver_case_hash": case.solver_hash("mpm")}
    assert B.provenance_mismatch(bm, edited, "mpm") == ""
    assert "no solver case hash" in B.provenance_mismatch({"case": "x"}, case, "dem")


def test_update_records_reason_and_old_to_new(tmp_path, monkeypatch):
    monkeypatch.setattr(B, "BASELINE_DIR", tmp_path)
    monkeypatch.setattr(B, "CHANGELOG", tmp_path / "CHANGELOG.md")
    monkeypatch.setattr(B, "baseline_path", lambda spec, solver: tmp_path / f"{spec}__{solver}.json")
    values = iter([0.30, 0.36])

    def fake_measure(spec, solver, **kw):
        v = next(values)
        return {"case": spec, "solver": solver, "date": "2026-12-13", "case_hash": "h", "source_version": "s",
                "git_commit": "c", "metrics": {"peak_kN_m": {"value": v, "unit": "kN/m", "tolerance": 0.03}}}

    monkeypatch.setattr(CB, "measure", fake_measure)
    with pytest.raises(ValueError, match="reason"):
        CB.update("chute_40:small", "dem", "  ")
    CB.update("chute_40:small", "dem", "first baseline")
    CB.update("chute_40:small", "dem", "contact friction corrected")
    log = (tmp_path / "CHANGELOG.md").read_text()
    assert "Reason: first baseline" in log and "Reason: contact friction corrected" in log
    assert "| peak_kN_m (kN/m) | nan | 0.3 | ± 0.03 |" in log
    assert "| peak_kN_m (kN/m) | 0.3 | 0.36 | ± 0.03 |" in log
    stored = json.loads((tmp_path / "chute_40:small__dem.json").read_text())
    assert stored["metrics"]["peak_kN_m"]["value"] == 0.36
