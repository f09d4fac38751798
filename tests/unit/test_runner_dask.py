"""The dask path: the same task list on a distributed.LocalCluster (2 worker processes, loopback only)."""

import json

import pytest

from granbench.cases.results import read_result
from granbench.cases.runner import Lock, Target, run_targets
from tests.fakes.util import case_copy, use_fake

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, silence_logs=40) as c:
        yield c


@pytest.fixture(autouse=True)
def forward_seams(monkeypatch):
    """The test seams reach the dask workers only because the client names them (opt-in)."""
    monkeypatch.setenv("GRANBENCH_DASK_FORWARD_ENV", "GRANBENCH_SOLVER_MODULE_*,GRANBENCH_FAKE_*")


def test_targets_run_on_a_local_cluster(tmp_path, monkeypatch, cluster):
    use_fake(monkeypatch, mode="nan@geometry.inclination_deg=45")
    case, res = case_copy(tmp_path), tmp_path / "res"
    tt = [Target(f"{case}:small", s, (f"geometry.inclination_deg={i}",), results_dir=res)
          for i in (35, 40, 45) for s in ("dem", "mpm")]
    locked = tt[2]                                   # 40° / dem: another runner holds it
    with Lock(locked.lock_path):
        recs = run_targets(tt, scheduler=cluster.scheduler_address, quiet=True)
    status = [r["status"] for r in recs]
    assert status == ["done", "done", "locked", "done", "failed", "failed"], recs
    assert {r["host"] for r in recs if "host" in r}                  # ran in the dask workers
    for t, r in zip(tt, recs):
        if r["status"] == "done":
            assert read_result(t.path).attrs["target_key"] == t.key
    assert not locked.path.exists()                                  # the lock was respected
    fail = json.loads(tt[4].failure_path.read_text())
    assert fail["exit_status"] == 3 and "FakeBlowUp" in fail["log_tail"]
    assert not list(res.rglob("*.tmp")) and not list(res.rglob("*.lock"))

    # second pass: only the locked and the failed points run again
    use_fake(monkeypatch)
    recs = run_targets(tt, scheduler=cluster.scheduler_address, quiet=True)
    assert [r["status"] for r in recs] == ["skipped", "skipped", "done", "skipped", "done", "done"]


def test_a_worker_with_other_sources_refuses(tmp_path, monkeypatch, cluster):
    """The task carries the client's key; a dask worker computing another one does not run it."""
    from granbench.cases.runner import distributed as gd
    use_fake(monkeypatch)
    t = Target(f"{case_copy(tmp_path)}:small", "dem", results_dir=tmp_path / "res")
    task = gd.payload(t)
    task["key"] = "f" * 16
    with distributed.Client(cluster.scheduler_address) as c:
        rec = c.submit(gd.execute, task, pure=False).result()
    assert rec["status"] == "failed" and "differ" in rec["why"]
    assert not t.path.exists()
