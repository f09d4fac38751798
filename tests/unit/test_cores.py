"""A fair share of the cores for every granbench run on the machine (cases/cores.py): the registry
of live runs, the share, and a DEM run started by hand beside another run taking half the cores
(issue 16: two runs that each took every core collapsed)."""

import os
import subprocess
import sys

import numba
import pytest

from granbench.cases import cores, load_case
from granbench.cases.results import read_result


@pytest.fixture
def registry(tmp_path, monkeypatch):
    d = tmp_path / "runs"
    monkeypatch.setenv("GRANBENCH_RUNS_DIR", str(d))
    return d


@pytest.fixture
def other_run(registry):
    """Another live process registered as a run (a sleeping child), removed afterwards."""
    p = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    registry.mkdir(parents=True, exist_ok=True)
    (registry / str(p.pid)).write_text("other\n")
    yield p.pid
    p.kill()
    p.wait()


def _dead_pid():
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_share_counts_live_runs_and_drops_dead_entries(registry, other_run):
    dead = _dead_pid()
    (registry / str(dead)).write_text("killed run\n")
    (registry / "notes.txt").write_text("not an entry")
    assert cores.live_runs() == [other_run]               # the dead one is gone, the stray file ignored
    assert not (registry / str(dead)).exists() and (registry / "notes.txt").exists()
    assert cores.share(cores=4) == 2 and cores.share(cores=2) == 1 and cores.share(cores=1) == 1
    with cores.RunSlot("me") as slot:                     # registering does not count this process twice
        assert (registry / str(os.getpid())).read_text() == "me\n"
        assert sorted(cores.live_runs()) == sorted([other_run, os.getpid()])
        assert cores.share(cores=4) == 2 and slot.threads(8) <= cores.usable_cores()
        assert slot.due() and not slot.due()                # at most every RECHECK_S
    assert not (registry / str(os.getpid())).exists()


def test_an_unwritable_registry_never_stops_a_run(tmp_path, monkeypatch):
    f = tmp_path / "file"
    f.write_text("")
    monkeypatch.setenv("GRANBENCH_RUNS_DIR", str(f / "sub"))     # below a file: cannot be created
    with cores.RunSlot("x") as slot:
        assert not slot.registered and slot.threads(2) >= 1
    assert cores.live_runs() == []


@pytest.mark.skipif(cores.usable_cores() < 2 or numba.config.NUMBA_NUM_THREADS < 2,
                    reason="needs 2 cores to see a share")
def test_a_dem_run_by_hand_takes_its_share_beside_another_run(tmp_path, registry, other_run, monkeypatch):
    from granbench.dem import solver
    monkeypatch.delenv("NUMBA_NUM_THREADS", raising=False)
    full = min(numba.config.NUMBA_NUM_THREADS, cores.usable_cores())
    try:
        spec = ("impact_block:small", ["run.end_time_s=0.03"])      # 500 grains hitting the wall
        r = read_result(solver.run(load_case(*spec), tmp_path / "b.h5"))
        assert r.attrs["dem_threads_max"] == max(1, full // 2) < full
        alone = tmp_path / "alone"
        monkeypatch.setenv("GRANBENCH_RUNS_DIR", str(alone))     # nobody else: every core
        r2 = read_result(solver.run(load_case(*spec), tmp_path / "c.h5"))
        assert r2.attrs["dem_threads_max"] == full
        # the share changes the thread count, never the answer (fixed particle chunks)
        for k in r.timeseries:
            assert (r.timeseries[k] == r2.timeseries[k]).all(), k
        assert (r.snapshots[-1]["position_m"] == r2.snapshots[-1]["position_m"]).all()
        # a thread count the case fixes is kept whatever the others do
        monkeypatch.setenv("GRANBENCH_RUNS_DIR", str(registry))
        r3 = read_result(solver.run(load_case(spec[0], spec[1] + [f"numerics.dem.threads={full}"]),
                                    tmp_path / "d.h5"))
        assert r3.attrs["dem_threads_max"] == full
    finally:
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
