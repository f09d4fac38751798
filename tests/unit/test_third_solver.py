"""A third solver added without touching a production file (issue 25 item 3).

The test makes an entry point ``granbench.solvers: fake = tests.fakes.fake_descriptor:DESCRIPTOR`` in
a distribution of its own (a ``.dist-info`` folder in tmp_path, put on the path of every process it
starts: the command line and its workers), and runs the solver through ``run``, ``status``,
``report``, ``sweep`` and ``baseline`` as a user would. Nothing in cases/, compare/, dem/, mpm/ or
granbench/ names "fake": ``test_no_production_file_names_the_third_solver`` checks that too.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import h5py
import pytest

from tests.fakes.util import ROOT

PRODUCTION = ("cases", "compare", "dem", "mpm", "granbench", "benchmarks")


def _plugin(tmp: Path) -> Path:
    """A folder holding one installed distribution whose only content is the entry point."""
    dist = tmp / "plug" / "granbench_fake_solver-1.0.dist-info"
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: granbench-fake-solver\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[granbench.solvers]\nfake = tests.fakes.fake_descriptor:DESCRIPTOR\n")
    return dist.parent


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("third")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(_plugin(tmp)), str(ROOT), os.environ.get("PYTHONPATH", "")]),
               GRANBENCH_RESULTS=str(tmp / "results"), GRANBENCH_BASELINES=str(tmp / "baselines"))
    for k in [k for k in env if k.startswith("GRANBENCH_SOLVER_MODULE_") or k == "GRANBENCH_FAKE_MODE"]:
        env.pop(k)

    def gb(*argv, ok=True):
        p = subprocess.run([sys.executable, "-m", "granbench.cli", *argv], capture_output=True, text=True,
                           env=env, cwd=tmp, timeout=600)
        if ok:
            assert p.returncode == 0, f"granbench {' '.join(argv)} → {p.returncode}\n{p.stdout}\n{p.stderr}"
        return p
    return tmp, gb


def test_the_registry_lists_the_third_solver(world):
    tmp, gb = world
    p = gb("run", "--help")
    assert "{dem,mpm,fake,both,all}" in p.stdout.replace("\n", "").replace(" ", "")
    show = gb("show", "chute_40:small").stdout
    assert "[numerics.fake]" in show and "points" in show          # its numerics block, from its descriptor
    # a family it does not run (bodies) leaves it out of the case's default solvers, without a note
    assert "[numerics.fake]" not in gb("show", "drum:small").stdout
    bad = gb("run", "drum:small", "--solver", "fake", ok=False)
    assert bad.returncode == 2 and "FAKE does not run bodies cases (it runs chute cases" in bad.stderr, bad.stderr
    st = gb("status", "drum:small", "--solver", "both").stdout       # dem and mpm listed, fake excluded and why
    assert "excluded drum:small / fake" in st and "FAKE does not run bodies cases" in st and "drum:small / mpm" in st, st


def test_run_status_report_sweep_baseline(world):
    tmp, gb = world
    gb("run", "chute_40:small", "--solver", "fake", "-q")
    [h5] = list((tmp / "results" / "chute_40__small").glob("fake-*.h5"))
    with h5py.File(h5) as f:
        assert f.attrs["solver"] == "fake" and bool(f.attrs["completed"])
    assert "done" in gb("status", "chute_40:small", "--solver", "fake").stdout

    gb("report", "chute_40:small", "--solver", "fake", "--out", str(tmp / "rep"), "--no-run")
    page = next((tmp / "rep").rglob("report.md")).read_text()
    assert "FAKE" in page and "the fake toy: sliding point masses" in page     # its label and describe_model
    metrics = next((tmp / "rep").rglob("metrics.csv")).read_text()
    assert "fake" in metrics

    out = gb("sweep", "chute_40:small", "--grid", "geometry.inclination_deg=35,40", "--solver", "fake",
             "--out", str(tmp / "sweep"), "-q").stdout
    assert out.count("fake") >= 2, out
    assert list((tmp / "sweep").glob("*.png"))

    gb("baseline", "update", "chute_40:small", "--solver", "fake", "--reason", "a third solver's first baseline")
    stored = json.loads(next((tmp / "baselines").glob("chute_40__small__fake.json")).read_text())
    assert stored["solver"] == "fake" and stored["variability"] == [["run.seed=2"], ["run.seed=3"]], stored
    check = gb("baseline", "check", "chute_40:small", "--solver", "fake")
    assert "fake" in check.stdout and "FAIL" not in check.stdout.upper().replace("FAILED 0", ""), check.stdout


def test_no_production_file_names_the_third_solver():
    hits = [str(p.relative_to(ROOT)) for d in PRODUCTION for p in (ROOT / d).rglob("*.py")
            if "fake_descriptor" in p.read_text() or "FakeNumerics" in p.read_text()]
    assert not hits, hits
    toml = (ROOT / "pyproject.toml").read_text()
    assert "fake" not in toml.lower()


@pytest.mark.parametrize("value, says", [("nosuch.module:DESCRIPTOR", "No module named 'nosuch'"),
                                         ("os:sep", "must name a SolverDescriptor called 'evil', not str")])
def test_a_broken_plugin_entry_point_is_one_error_line(tmp_path, value, says):
    dist = tmp_path / "evil-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: evil\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text(f"[granbench.solvers]\nevil = {value}\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), str(ROOT)]))
    p = subprocess.run([sys.executable, "-m", "granbench.cli", "show", "chute_40:small"], capture_output=True,
                       text=True, env=env, cwd=tmp_path, timeout=300)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert p.stderr.startswith("error: solver 'evil': entry point") and says in p.stderr, p.stderr
