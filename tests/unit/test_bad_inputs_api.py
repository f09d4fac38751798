"""The Python API refuses arguments that cannot mean anything with a typed error naming them
(issue 24 item 15), and what the import and measure rules of tests/unit/test_bad_inputs_messages.py
protect still works: short or non-finite force histories are measured as NaN with the reason
instead of raising (item 10), the case-line rule accepts a case file beside the import and the
library (item 6), a single override string is one override, clean on a read-only folder says why,
and the solver capability hook is registered and light.

:data:`API` is a table of calls, each asserting the exception type, its message and that nothing
was written outside ``<tmp>/results`` (and no failure record inside it: nothing ran).
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

import granbench
from granbench.cases import external as E
from granbench.cases import external_checks as X
from granbench.cases import load_case
from granbench.cli.main import main
from granbench.cases.loader import CaseError
from granbench.cases.results import ResultWriter
from granbench.compare import signals as S
from tests.fakes.util import LIB, use_fake
from tests.unit.test_bad_inputs_messages import GOOD, _tree, case_file, panel_case, snap


# ------------------------------------------------------------------ the Python API (item 15)
@dataclass(frozen=True)
class ApiBad:
    id: str
    call: Callable            # tmp_path → the call that must raise
    error: type
    needles: tuple
    setup: Callable = lambda tmp: None    # makes the inputs (before the folder is listed)


def _chute_result(tmp, rows_: int = 5):
    """A small completed chute result (our writer), read with granbench.load."""
    p = tmp / "results" / "dem-known.h5"
    p.parent.mkdir(parents=True, exist_ok=True)
    w = ResultWriter(p, case=load_case("chute_40:small"), solver="dem", solver_version="t", numerics={}, dt=1e-5,
                     dt_reason="t", channel_width_m=0.15)
    with w:
        for i in range(rows_):
            row = {"time_s": 0.01 * i, "kinetic_energy_J": 1.0, "front_x_m": 0.1, "mass_lost_kg": 0.0}
            for wall in ("base", "lateral_left", "lateral_right", "retaining"):
                row[f"force_{wall}_N"] = np.array([float(i), 0.0, 0.0])
            w.append_timeseries(**row)
        pts = {"position_m": np.zeros((3, 3)), "velocity_m_s": np.zeros((3, 3)), "mass_kg": np.ones(3),
               "volume_m3": np.full(3, 1e-6)}
        for t in (0.0, 0.02):
            w.write_snapshot(t, **pts)
    return granbench.load(p)


def _run(**kw):
    def call(tmp):
        args = {"spec": "chute_40:small", "solver": "dem", "results": tmp / "results", **kw}
        return granbench.run(args.pop("spec"), args.pop("solver"), **args)
    return call


def _snapshot(t):
    return lambda tmp: _chute_result(tmp).snapshot(t)


def _metrics(settings):
    return lambda tmp: _chute_result(tmp).metrics(settings=settings() if callable(settings) else settings)


def _bodies_settings():
    from granbench.compare.report_bodies import BodiesSettings
    return BodiesSettings()


def _drum_metrics_with_chute_settings(tmp):
    from granbench.compare import synthetic_bodies as SB
    from granbench.compare.metrics import Settings
    p = SB.write_drum(tmp / "results" / "dem-drum.h5", "dem", seed=1)[0]
    return granbench.load(p).metrics(settings=Settings())


def _panel_run(tmp):
    return granbench.run(tmp / "p.toml", "mpm", results=tmp / "results")


AE = granbench.ArgumentError
API = [
    ApiBad("run-timeout-negative", _run(timeout=-1), AE, ("granbench.run", "argument timeout = -1", "> 0")),
    ApiBad("run-timeout-nan", _run(timeout=math.nan), AE, ("argument timeout = nan", "finite")),
    ApiBad("run-timeout-inf", _run(timeout=math.inf), AE, ("argument timeout = inf",)),
    ApiBad("run-timeout-zero", _run(timeout=0), AE, ("argument timeout = 0",)),
    ApiBad("run-timeout-bool", _run(timeout=True), AE, ("argument timeout = True",)),
    ApiBad("run-timeout-text", _run(timeout="5"), AE, ("argument timeout = '5'",)),
    ApiBad("run-solver-unknown", _run(solver="fem"), AE, ("argument solver = 'fem'", "dem, mpm")),
    ApiBad("run-solver-none", _run(solver=None), AE, ("argument solver = None",)),
    ApiBad("run-spec-number", _run(spec=5), AE, ("argument spec = 5", "library name or a TOML path")),
    ApiBad("run-override-not-text", _run(overrides=[1]), AE, ("argument overrides[0] = 1",)),
    ApiBad("run-overrides-bytes", _run(overrides=b"run.end_time_s=0.5"), AE, ("argument overrides = b'run.",)),
    ApiBad("run-override-empty-key", _run(overrides="=5"), CaseError, ("(override =5)", "no key")),
    ApiBad("run-mpm-of-a-panel", _panel_run, ValueError, ("p.toml", "bodies[1] 'shelf'", "bounded-panel"),
           setup=lambda tmp: panel_case(tmp / "p.toml")),
    ApiBad("snapshot-nan", _snapshot(math.nan), AE, ("Run.snapshot", "argument t = nan", "finite")),
    ApiBad("snapshot-inf", _snapshot(math.inf), AE, ("argument t = inf",)),
    ApiBad("snapshot-text", _snapshot("0.1"), AE, ("argument t = '0.1'",)),
    ApiBad("snapshot-none", _snapshot(None), AE, ("argument t = None",)),
    ApiBad("metrics-settings-text", _metrics("bogus"), AE, ("Run.metrics", "argument settings = 'bogus'",
                                                          "granbench.compare.metrics.Settings", "chute case")),
    ApiBad("metrics-settings-of-bodies-on-a-chute", _metrics(_bodies_settings), AE, ("argument settings",
                                                                                   "granbench.compare.metrics.Settings")),
    ApiBad("metrics-settings-dict", _metrics({"filter": None}), AE, ("argument settings = {'filter': None}",)),
    ApiBad("metrics-chute-settings-on-bodies", _drum_metrics_with_chute_settings, AE,
           ("argument settings", "BodiesSettings", "bodies case")),
    ApiBad("load-path-number", lambda tmp: granbench.load(7), AE, ("granbench.load", "argument path = 7")),
    ApiBad("load-case-override-not-text", lambda tmp: granbench.load_case("chute_40:small", [None]), AE,
           ("granbench.load_case", "argument overrides[0] = None")),
    ApiBad("load-case-spec-number", lambda tmp: granbench.load_case(3.5), AE, ("argument spec = 3.5",)),
]


def test_the_api_table_is_large_and_ids_are_unique():
    assert len(API) >= 20 and len({b.id for b in API}) == len(API)


@pytest.mark.parametrize("bad", API, ids=[b.id for b in API])
def test_bad_api_arguments_raise_a_typed_error_naming_them(bad, tmp_path, monkeypatch):
    use_fake(monkeypatch)
    monkeypatch.chdir(tmp_path)
    bad.setup(tmp_path)
    before = _tree(tmp_path)
    with pytest.raises(bad.error) as e:
        bad.call(tmp_path)
    assert not isinstance(e.value, AttributeError)
    for needle in bad.needles:
        assert needle in str(e.value), (bad.id, needle, str(e.value))
    assert "--set" not in str(e.value), (bad.id, str(e.value))     # a Python call is told of overrides
    outside = [p for p in _tree(tmp_path) - before if not p.is_relative_to(tmp_path / "results")]
    assert not outside, outside
    res = tmp_path / "results"
    assert not any(p.name.endswith(".failed.json") for p in res.rglob("*")) if res.exists() else True


def test_argument_error_is_both_a_type_and_a_value_error():
    assert issubclass(granbench.ArgumentError, TypeError) and issubclass(granbench.ArgumentError, ValueError)


def test_a_single_override_string_is_one_override(tmp_path, monkeypatch):
    use_fake(monkeypatch)
    assert granbench.load_case("chute_40:small", "run.end_time_s=0.5").run.end_time_s == 0.5
    p = granbench.run("chute_40:small", "dem", overrides="run.end_time_s=0.5", results=tmp_path / "r")
    assert granbench.load(p).case.run.end_time_s == 0.5


# ------------------------------------------------------------------ what the rules accept (item 6)
def test_case_file_beside_the_import_and_library_names_are_accepted(tmp_path, monkeypatch):
    (tmp_path / "data").mkdir()
    case_file(tmp_path / "data" / "mine.toml")
    f = tmp_path / "data" / "f.csv"
    f.write_text(GOOD.replace("chute_40:small", "mine.toml:small"))   # relative: from the import file's folder
    monkeypatch.chdir(tmp_path)
    rep = E.import_external(f, "beside", tmp_path / "results")
    assert rep.case_label == "chute_40:small"
    # a bare name is the library's, even with a file of that name in the working folder
    (tmp_path / "chute_40").write_text("not a case")
    g = tmp_path / "g.csv"
    g.write_text(GOOD)
    assert E.import_external(g, "lib", tmp_path / "results").case_label == "chute_40:small"
    # an absolute path inside the project (the library file itself)
    h = tmp_path / "h.csv"
    h.write_text(GOOD.replace("chute_40:small", f"{LIB / 'chute_40.toml'}:small"))
    assert E.import_external(h, "abs", tmp_path / "results").case_label == "chute_40:small"


def test_case_line_rule_refuses_before_opening(tmp_path, monkeypatch):
    opened = []
    real = os.open
    monkeypatch.setattr(os, "open", lambda p, *a, **k: (opened.append(str(p)), real(p, *a, **k))[1])
    f = tmp_path / "f.csv"
    with pytest.raises(E.ExternalFormatError):
        X.case_line_spec(f, "../../../../../../etc/shadow.toml", 1)
    assert not [p for p in opened if "shadow" in p]


# ------------------------------------------------------------------ short and non-finite histories (item 10)
def test_short_series_are_not_enough_rows_not_an_index_error():
    for n in range(0, 6):
        t = np.arange(n) * 0.01
        fa = S.analyse_force(t, np.ones(n))
        if n < S.MIN_SAMPLES:
            assert math.isnan(fa.peak) and "not enough rows" in fa.settings["note"]
        else:
            assert math.isfinite(fa.peak) and "note" not in fa.settings
        p = S.detect_plateau(t, np.ones(n)) if n >= 1 else None
        assert p is None or p.found is False or n >= S.MIN_SAMPLES


def test_non_finite_and_unbounded_histories_give_nan_with_the_reason():
    t = np.arange(10) * 0.01
    for bad in (np.inf, np.nan):
        f = np.ones(10)
        f[3] = bad
        fa = S.analyse_force(t, f)
        assert math.isnan(fa.peak) and math.isnan(fa.static) and "non-finite" in fa.settings["note"]
    fa = S.analyse_force(np.array([0.0, 1e-12, 2e-12, 3e-12, 1e6]), np.ones(5))
    assert math.isnan(fa.peak) and "uniform time base" in fa.settings["note"] and len(fa.t) == 5


def _old_import(tmp, rows_: int, value=1.0):
    """A result as an import made before the bounds wrote it: ``rows_`` rows, force ``value`` (N)."""
    case = load_case("chute_40:small")
    p = E.external_path(tmp / "results", case, "old")
    p.parent.mkdir(parents=True, exist_ok=True)
    w = ResultWriter(p, case=case, solver="external:old", solver_version="1", numerics={}, dt=math.nan,
                     dt_reason="t", channel_width_m=0.15, extra={"external": {"code": "old"}})
    with w:
        for i in range(rows_):
            row = {"time_s": 0.01 * i, "kinetic_energy_J": math.nan, "front_x_m": math.nan, "mass_lost_kg": math.nan}
            for wall in ("base", "lateral_left", "lateral_right", "retaining"):
                row[f"force_{wall}_N"] = np.array([value, math.nan, math.nan])
            w.append_timeseries(**row)
    return p


@pytest.mark.parametrize("rows_,value,why", [(2, 1.0, "not enough rows"), (3, math.inf, "non-finite")])
def test_stored_short_or_infinite_imports_are_measured_as_nan(tmp_path, capsys, rows_, value, why):
    p = _old_import(tmp_path, rows_, value)
    r = granbench.load(p)
    m = r.metrics().set_index("metric")["value"]
    assert math.isnan(m["peak_kN_m"]) and math.isnan(m["static_kN_m"])
    assert why in r.info["force_note"]
    rc = main(["baseline", "check", "chute_40:small", "--external", "old", "--solver", "dem",
               "--results", str(tmp_path / "results")])
    out, err = capsys.readouterr()
    assert rc in (0, 1) and "Traceback" not in out + err and "not given" in out


def test_three_rows_import_is_measured(tmp_path, capsys):
    f = tmp_path / "f.csv"
    f.write_text(GOOD)
    rep = E.import_external(f, "three", tmp_path / "results")
    m = granbench.load(rep.path).metrics().set_index("metric")["value"]
    assert m["peak_kN_m"] > 0
    rc = main(["baseline", "check", "chute_40:small", "--external", "three", "--solver", "dem",
               "--results", str(tmp_path / "results")])
    out, err = capsys.readouterr()
    assert rc in (0, 1) and "Traceback" not in out + err


# ------------------------------------------------------------------ snapshots without volume (a round trip)
def test_snapshots_without_volume_import_and_read_back(tmp_path):
    """The documented "not given" volume (NaN) is stored and read back (the reader must not call it damage)."""
    f = tmp_path / "f.csv"
    f.write_text(GOOD)
    z = tmp_path / "s.npz"
    snap()(z)
    rep = E.import_external(f, "novol", tmp_path / "results", snapshots=z)
    r = granbench.load(rep.path)
    assert np.isnan(r.snapshots["volume_m3"]).all() and len(r.snapshots) > 0


# ------------------------------------------------------------------ clean on a read-only folder (item 10)
def test_clean_on_a_read_only_folder_says_why(tmp_path, monkeypatch, capsys):
    use_fake(monkeypatch)
    res = tmp_path / "results"
    assert main(["run", "chute_40:small", "--solver", "dem", "-q", "--results", str(res)]) == 0
    capsys.readouterr()

    def erofs(self, *a, **k):
        raise OSError(30, "Read-only file system", str(self))
    monkeypatch.setattr(Path, "unlink", erofs)
    rc = main(["clean", "chute_40:small", "--solver", "dem", "--results", str(res)])
    out, err = capsys.readouterr()
    assert rc == 1 and "Traceback" not in out + err
    assert "could not remove" in err and "read-only file system" in err.lower()


# ------------------------------------------------------------------ the capability hook (item 10)
def test_the_mpm_capability_check_is_registered_and_light():
    from granbench.cases.runner.capability import solver_refusal
    from granbench.cases.solvers import descriptor
    from granbench.mpm import capability
    assert descriptor("mpm").check is capability.check and descriptor("dem").check is None
    assert solver_refusal("mpm", load_case("drum:small")) is None
    assert solver_refusal("mpm", load_case("chute_40:small")) is None
    import subprocess   # in a fresh process: the check imports mpm.bodies, never Taichi
    code = ("import sys; from granbench.cases.runner.capability import solver_refusal; from granbench.cases import load_case; "
            "solver_refusal('mpm', load_case('drum:small')); print('taichi' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=LIB.parents[1], timeout=120)
    assert out.stdout.strip() == "False", out.stderr


def test_show_warns_about_what_a_solver_cannot_run(tmp_path, capsys):
    panel_case(tmp_path / "p.toml")
    assert main(["show", str(tmp_path / "p.toml")]) == 0
    err = capsys.readouterr().err
    assert "warning:" in err and "bodies[1] 'shelf'" in err and "MPM" in err
