"""The Python API's twins of the commands (issue 30 item 8): cases, show, schema, sweep, import,
export, report, metrics, score; typed errors (never SystemExit), quiet means quiet (at the file
descriptors too), overrides as a dict, messages without the command line's --set, one column
naming rule; and the example script examples/api_tour.py runs end to end."""

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import granbench
from granbench import errors as E
from granbench.cases import external as X
from granbench.cases.loader import CaseError as LoaderCaseError
from granbench.cases.results import IncompleteResultError, ResultFormatError
from granbench.cases.runner import Target

ROOT = Path(__file__).resolve().parents[2]
FAKE = "tests.fakes.fake_solver"


def test_one_error_hierarchy_over_the_lower_layers_classes():
    for name in granbench.__all__:
        obj = getattr(granbench, name)
        if isinstance(obj, type) and issubclass(obj, BaseException):
            assert issubclass(obj, E.GranbenchError), name
    assert issubclass(E.CaseError, LoaderCaseError) and issubclass(E.CaseError, ValueError)
    assert issubclass(E.ImportFileError, X.ExternalError) and issubclass(E.ImportFileError, E.CaseError)
    assert issubclass(E.ResultError, ResultFormatError) and issubclass(E.IncompleteResultError, IncompleteResultError)
    assert issubclass(E.OutputError, OSError) and issubclass(E.SolverRefused, ValueError)
    assert issubclass(E.ArgumentError, TypeError) and issubclass(E.BaselineError, LookupError)


def test_load_refuses_a_missing_file_with_a_result_error(tmp_path):
    with pytest.raises(E.ResultError) as e:
        granbench.load(tmp_path / "nothing.h5")
    assert "nothing.h5" in str(e.value) and isinstance(e.value.__cause__, ResultFormatError)


def test_load_case_takes_a_dict_and_speaks_python():
    c = granbench.load_case("chute_40:small", {"geometry.inclination_deg": 35, "run.end_time_s": 0.5,
                                               "numerics.mpm.fast_math": False, "contact.damping_ratio": np.float64(0.2)})
    assert c.geometry.inclination_deg == 35 and c.run.end_time_s == 0.5 and c.numerics.mpm.fast_math is False
    assert c.contact.damping_ratio == 0.2
    c = granbench.load_case("chute_40:small", {"continuum": {"model": "mu_i", "youngs_modulus_Pa": 5e4,
                                                             "poisson_ratio": 0.25, "mu_s": 0.38, "mu_2": 0.64,
                                                             "I0": 0.28, "grain_diameter_m": 0.0141}})
    assert c.continuum.model == "mu_i"
    with pytest.raises(granbench.CaseError) as e:
        granbench.load_case("chute_40:small", {"geometry.inclination_deg": "steep"})
    msg = str(e.value)
    assert "--set" not in msg and "(override geometry.inclination_deg=\"steep\")" in msg and "expected a number" in msg
    assert e.value.key == "geometry.inclination_deg" and isinstance(e.value, LoaderCaseError)
    with pytest.raises(granbench.CaseError) as e:      # a rule that told the command line how to --set a list
        granbench.load_case("drum:small", ["bodies[0].radius_m=0.1"])
    assert "--set" not in str(e.value) and "the override 'bodies=" in str(e.value)
    with pytest.raises(granbench.ArgumentError, match=r"overrides\['run.end_time_s'\] = <object"):
        granbench.load_case("bounce", {"run.end_time_s": object()})


def test_list_show_and_schema():
    cases = granbench.list_cases()
    assert {"chute_40", "bounce", "drum"} <= set(cases["name"])
    row = cases.set_index("name").loc["chute_40"]
    assert "small" in row["variants"] and row["family"] == "chute"
    v = granbench.show_case("chute_40:small", {"geometry.inclination_deg": 35})
    assert v.case.geometry.inclination_deg == 35 and list(v.derived.columns) == ["quantity", "value", "unit"]
    assert len(v.derived) > 5 and set(v.memory["solver"]) == {"dem", "mpm"} and (v.memory["estimate_GB"] > 0).all()
    assert v.text.startswith("case chute_40:small") and "derived quantities" in v.text
    s = granbench.schema()
    assert "geometry.inclination_deg" in set(s["key"]) and s.set_index("key").loc["geometry.inclination_deg", "unit"] == "deg"


def _tree(d: Path) -> set:
    return {p for p in d.rglob("*")} if d.exists() else set()


def test_run_sweep_export_import_metrics_score_and_report_quietly(tmp_path, monkeypatch, capfd):
    """The fake DEM (tests/fakes) through every command twin; nothing reaches stdout or stderr, not
    even from the worker processes (capfd reads the file descriptors)."""
    monkeypatch.setenv("GRANBENCH_SOLVER_MODULE_DEM", FAKE)
    rdir, out = tmp_path / "results", tmp_path / "reports"
    capfd.readouterr()
    p = granbench.run("chute_40:small", "dem", results=rdir)
    assert isinstance(p, granbench.ResultPath) and p == Target("chute_40:small", "dem", results_dir=rdir).path
    # sweep: a dry run, then a run of 2 points; the table as a frame, the files it wrote
    plan = granbench.sweep("chute_40:small", {"geometry.inclination_deg": [35, 40]}, solver="dem", results=rdir,
                           dry_run=True)
    assert list(plan.table["state"]) == ["missing", "done"] and plan.csv is None
    sw = granbench.sweep("chute_40:small", {"geometry.inclination_deg": [35, 40]}, solver="dem", results=rdir,
                         out=tmp_path / "sweeps")
    assert len(sw.table) == 2 and sw.csv.is_file() and sw.figure.is_file() and not sw.failed
    assert np.isfinite(sw.table["peak_force_kN_m"]).all() and len(sw.results) == 2 and p in sw.results
    # export: XDMF, then the import format; import it back; metrics of both in one frame
    x = granbench.export(p)
    assert {f.suffix for f in x.files} == {".xdmf", ".hdf5"} and all(f.is_file() for f in x.files)
    ex = granbench.export(granbench.load(p), csv=tmp_path / "copy.csv", snapshots=tmp_path / "copy.npz")
    assert [f.name for f in ex.files] == ["copy.csv", "copy.npz"]
    imp = granbench.import_result(tmp_path / "copy.csv", "copy", snapshots=tmp_path / "copy.npz", results=rdir)
    assert imp.solver == "external:copy" and imp.path.is_file() and imp.snapshots > 0
    both = granbench.metrics([p, imp.path])
    assert list(both.columns[:4]) == ["case", "solver", "path", "metric"] and set(both["solver"]) == {"dem", "external:copy"}
    wide = both.pivot_table(index="metric", columns="solver", values="value")
    assert wide.loc["peak_kN_m", "dem"] == wide.loc["peak_kN_m", "external:copy"]
    card = granbench.score(imp.path, against="dem")
    assert {"metric", "value", "nominal", "tolerance", "verdict"} <= set(card.columns) and len(card) > 3
    assert set(card["verdict"]) <= {"inside", "outside", "not given"} and set(card["against"]) == {"dem"}
    rep = granbench.report("chute_40:small", solver="dem", results=rdir, out=out, run=False)
    [(label, page)] = rep.pages.items()
    assert label == "chute_40:small" and page.is_file() and rep.index == out / "index.html"
    assert "copy (imported)" in page.read_text()
    assert capfd.readouterr() == ("", "")
    # refusals: typed, the command's message, nothing printed, nothing written
    before = _tree(out)
    with pytest.raises(granbench.ReportError, match="holds a report made by `granbench report") as e:
        granbench.report("chute_40:small", solver="dem", results=rdir, out=out, run=False, external=False)
    assert isinstance(e.value, ValueError) and _tree(out) == before
    with pytest.raises(granbench.SweepError, match=r"1 of 2 sweep point\(s\) are invalid(.|\n)*must be ≥ 0"):
        granbench.sweep("chute_40:small", {"geometry.inclination_deg": [-5, 40]}, solver="dem", results=rdir)
    with pytest.raises(granbench.ArgumentError, match="argument grid"):
        granbench.sweep("chute_40:small", ["geometry.inclination_deg=35"], results=rdir)
    with pytest.raises(granbench.ExportError, match="no such file"):
        granbench.export(tmp_path / "missing.h5", csv=tmp_path / "x.csv")
    with pytest.raises(granbench.ImportFileError, match="exists"):
        granbench.import_result(tmp_path / "copy.csv", "copy", results=rdir)
    with pytest.raises(granbench.BaselineError, match="no baseline of bounce"):
        granbench.score(p, spec="bounce")
    with pytest.raises(granbench.ArgumentError, match="argument solver"):
        granbench.report("chute_40:small", solver="fem", out=out)
    assert capfd.readouterr() == ("", "")


def test_not_quiet_prints_the_commands_lines(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("GRANBENCH_SOLVER_MODULE_DEM", FAKE)
    sw = granbench.sweep("chute_40:small", {"geometry.inclination_deg": [35]}, solver="dem",
                         results=tmp_path / "r", dry_run=True, quiet=False)
    o = capsys.readouterr().out
    assert "dry run: nothing was run" in o and o == sw.log


def test_the_example_script_runs_end_to_end(tmp_path):
    """examples/api_tour.py (the API end to end on impact_block:small, shortened: run, load, export,
    import, plot, score, sweep dry run, report) runs as a user would run it."""
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, str(ROOT / "examples" / "api_tour.py"), str(tmp_path)], cwd=tmp_path,
                       capture_output=True, text=True, timeout=600,
                       env={k: v for k, v in os.environ.items() if not k.startswith("GRANBENCH_SOLVER_MODULE")})
    assert p.returncode == 0, p.stderr[-3000:]
    o = p.stdout
    assert "imported" in o and "external:copy" in o and "verdict" in o and "CaseError:" in o, o[-2000:]
    assert (tmp_path / "wall_force.png").stat().st_size > 10_000
    assert (tmp_path / "reports" / "index.html").is_file()
    assert "Traceback" not in p.stderr
    print(f"example: {time.monotonic() - t0:.1f} s")


def test_the_reference_page_lists_every_public_name():
    """docs/API.md names every public function, class and error of ``granbench``."""
    text = (ROOT / "docs" / "API.md").read_text(encoding="utf-8")
    missing = [n for n in granbench.__all__ if n != "__version__" and f"`{n}" not in text]
    assert not missing, missing


def test_a_sweep_grid_of_numpy_numbers_reads_as_numbers(tmp_path, monkeypatch):
    monkeypatch.setenv("GRANBENCH_SOLVER_MODULE_DEM", FAKE)
    plan = granbench.sweep("chute_40:small", {"geometry.inclination_deg": np.array([35.0, 40.5])}, solver="dem",
                           results=tmp_path / "r", dry_run=True)
    assert list(plan.table["geometry.inclination_deg"]) == ["35.0", "40.5"]
    with pytest.raises(granbench.ArgumentError, match=r"argument geometry.inclination_deg = nan"):
        granbench.sweep("chute_40:small", {"geometry.inclination_deg": [float("nan")]}, dry_run=True)
