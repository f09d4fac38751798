"""compare.baseline: tolerances from measured spread, the failure message, the
provenance check and the changelog written by an update (no solver runs: the
measurement is replaced by fixed numbers)."""

import json
import math

import numpy as np
import pytest

from cases import load_case
from cases.cli import baseline as CB
from compare import baseline as B


def test_metrics_for_wall_and_free_cases():
    wall = B.metrics_for(load_case("chute_40:small"))
    free = B.metrics_for(load_case("column_collapse"))
    assert set(B.WALL_METRICS) <= set(wall) and set(B.DEPOSIT_METRICS) <= set(wall)
    assert set(free) == set(B.DEPOSIT_METRICS), "a case without a wall has no wall-force metric"


def test_tolerance_is_the_stated_multiple_of_the_spread():
    nominal = {"peak_kN_m": 0.30, "t_peak_s": 0.50}
    runs = [{"peak_kN_m": v, "t_peak_s": 0.50} for v in (0.28, 0.33, 0.31)]
    s = B.summarise(nominal, runs, interval=0.005, metrics={k: B.METRICS[k] for k in nominal})
    sd = float(np.std([0.30, 0.28, 0.33, 0.31], ddof=1))
    assert s["peak_kN_m"]["spread"] == pytest.approx(sd, rel=1e-12)
    assert s["peak_kN_m"]["tolerance"] == pytest.approx(B.TOL_MULTIPLE * sd, rel=1e-12)
    assert s["peak_kN_m"]["runs"] == [0.30, 0.28, 0.33, 0.31]
    # no variation at all: the floor (one output interval for a time) applies
    assert s["t_peak_s"]["spread"] == 0.0 and s["t_peak_s"]["tolerance"] == 0.005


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
