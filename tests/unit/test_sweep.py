"""granbench sweep: grid parsing and expansion, validation before anything runs, dry-run,
an end-to-end sweep with a failing point (fake solver), the table's measures."""

import csv
import math

import numpy as np
import pytest

from granbench.cases.runner import sweep
from granbench.cases.runner import Target
from tests.fakes.util import case_copy, cli, use_fake


def test_parse_grid_and_expand():
    g = sweep.parse_grid(["geometry.inclination_deg=30,35,40,45", "contact.damping_ratio=0.1, 0.3"])
    assert g == [("geometry.inclination_deg", ["30", "35", "40", "45"]), ("contact.damping_ratio", ["0.1", "0.3"])]
    pts = sweep.expand(g, ["run.seed=2"])
    assert len(pts) == 8
    assert pts[0].overrides == ("run.seed=2", "geometry.inclination_deg=30", "contact.damping_ratio=0.1")
    assert pts[1].values == (("geometry.inclination_deg", "30"), ("contact.damping_ratio", "0.3"))
    assert pts[-1].label() == "geometry.inclination_deg=45, contact.damping_ratio=0.3"
    assert sweep.parse_grid(["geometry.inclination_deg=30:45:5"])[0][1] == ["30", "35", "40", "45"]
    assert sweep.parse_grid(["contact.damping_ratio=0.1:0.3:0.1"])[0][1] == ["0.1", "0.2", "0.3"]


@pytest.mark.parametrize("items,msg", [
    ([], "at least one --grid"),
    (["geometry.inclination_deg"], "expected KEY=v1,v2"),
    (["inclination_deg=30"], "block.key"),
    (["geometry.inclination_deg=30,,40"], "empty value"),
    (["geometry.inclination_deg=30,30"], "repeated"),
    (["geometry.inclination_deg=30", "geometry.inclination_deg=40"], "given twice"),
])
def test_parse_grid_errors(items, msg):
    with pytest.raises(ValueError, match=msg):
        sweep.parse_grid(items)


def test_grid_key_also_fixed_is_an_error():
    with pytest.raises(ValueError, match="both as --set and as --grid"):
        sweep.expand(sweep.parse_grid(["geometry.inclination_deg=30"]), ["geometry.inclination_deg=35"])


def test_validate_names_every_bad_point():
    pts = sweep.expand(sweep.parse_grid(["geometry.inclination_deg=30,95", "contact.damping_ratio=0.1,1.5"]))
    errs = sweep.validate("chute_40:small", pts)
    assert len(errs) == 3
    assert any("key 'geometry.inclination_deg' = 95.0: must be < 90" in e for e in errs)
    assert any("key 'contact.damping_ratio' = 1.5: must be < 1" in e for e in errs)
    assert all(e.startswith("point [") for e in errs)


def test_a_bad_point_fails_the_sweep_before_anything_runs(tmp_path, monkeypatch):
    use_fake(monkeypatch)
    res = tmp_path / "res"
    p = cli("sweep", f"{case_copy(tmp_path)}:small", "--grid", "geometry.inclination_deg=30,95",
            "--results", res)
    assert p.returncode == 2
    assert "1 of 2 sweep point(s) are invalid; nothing was run" in p.stderr
    assert "geometry.inclination_deg' = 95.0: must be < 90 (deg)" in p.stderr
    assert not res.exists()
    p = cli("sweep", "chute_40:small", "--grid", "geometry.no_such_key=1,2", "--results", res)
    assert p.returncode == 2 and "unknown key" in p.stderr
    p = cli("sweep", "chute_40:small", "--results", res)
    assert p.returncode == 2 and "at least one --grid" in p.stderr


def test_dry_run_lists_targets_with_state_and_runs_nothing(tmp_path, monkeypatch):
    use_fake(monkeypatch)
    case, res = case_copy(tmp_path), tmp_path / "res"
    done = Target(f"{case}:small", "dem", ("geometry.inclination_deg=35", "contact.damping_ratio=0.1"),
                  results_dir=res)
    from granbench.cases.runner import run_target
    assert run_target(done)["status"] == "done"
    p = cli("sweep", f"{case}:small", "--grid", "geometry.inclination_deg=30,35", "--grid",
            "contact.damping_ratio=0.1,0.3", "--dry-run", "--results", res)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert lines[0] == "sweep chute_40:small: 2 × 2 = 4 point(s) × 2 solver(s) = 8 target(s)"
    rows = [ln.split() for ln in lines[2:-1]]
    assert len(rows) == 8
    assert rows[4][:4] == ["done", "dem", "35", "0.1"]
    assert sum(r[0] == "missing" for r in rows) == 7
    assert lines[-1].startswith("dry run: nothing was run (1 done, 7 missing; 7 would run)")
    assert sorted(p.name for p in done.folder.iterdir()) == sorted(q.name for q in done.outputs())


def test_sweep_runs_end_to_end_with_a_failing_point(tmp_path, monkeypatch):
    use_fake(monkeypatch, mode="nan@geometry.inclination_deg=45", dt=5e-3)
    case, res = case_copy(tmp_path, end_time=1.0), tmp_path / "res"
    args = ["sweep", f"{case}:small", "--grid", "geometry.inclination_deg=35,40,45", "--grid",
            "contact.damping_ratio=0.1,0.3", "-j", "2", "--results", res, "--out", tmp_path / "out"]
    p = cli(*args)
    assert p.returncode == 1, p.stdout + p.stderr
    assert "4 of 12 target(s) did not finish" in p.stderr
    assert "FakeBlowUp" in p.stderr
    # mpm does not read contact.*: its two damping points share one run
    assert "equal key, shares the result of" in p.stdout
    [csv_path] = (tmp_path / "out").glob("*.csv")
    assert list((tmp_path / "out").glob("*.png"))
    rows = list(csv.DictReader(open(csv_path)))
    assert len(rows) == 12
    assert [r["state"] for r in rows].count("done") == 8 and [r["state"] for r in rows].count("failed") == 4
    ok = {(r["geometry.inclination_deg"], r["contact.damping_ratio"], r["solver"]): r for r in rows
          if r["state"] == "done"}
    peak = {k: float(r["peak_force_kN_m"]) for k, r in ok.items()}
    assert all(v > 0 for v in peak.values())
    assert peak[("40", "0.1", "dem")] > peak[("35", "0.1", "dem")]         # steeper → harder impact
    assert peak[("40", "0.3", "dem")] < peak[("40", "0.1", "dem")]         # more damping → softer
    assert peak[("40", "0.3", "mpm")] == peak[("40", "0.1", "mpm")]        # shared run
    assert rows[0]["result"].endswith(".h5")
    # fixed → a second sweep runs only the failed points
    use_fake(monkeypatch, dt=5e-3)
    p = cli(*args, "-q")
    assert p.returncode == 0, p.stderr
    assert "3 done, 6 skipped" in p.stdout            # 2 dem + 1 (shared) mpm at 45°; 6 unique up to date


def test_sweep_help_via_the_cli():
    p = cli("sweep", "--help")
    assert p.returncode == 0 and "--grid" in p.stdout and "--dry-run" in p.stdout and "--scheduler" in p.stdout
