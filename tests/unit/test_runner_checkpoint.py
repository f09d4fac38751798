"""Checkpoint/resume: SIGKILL a run mid-way, resume it, and get the same result file as an
uninterrupted run (fake solver through the run driver, cases/driver.py; checkpoint files
are cases/checkpoint.py's JSON manifest + npz state + result copy)."""

import json
import os
import pickle
import signal

import pytest

from granbench.cases.results import read_result
from granbench.cases.runner import Target, run_target, run_targets
from granbench.cases.checkpoint import Checkpoints
from tests.fakes.util import assert_results_equal, case_copy, popen_cli, use_fake, wait_for


def _pid_in_log(t):
    lines = [ln for ln in t.log_path.read_text().splitlines() if ln.startswith("fake pid")] \
        if t.log_path.exists() else []
    return int(lines[-1].split()[-1]) if lines else None


def test_sigkill_then_resume_equals_uninterrupted(tmp_path, monkeypatch):
    case = case_copy(tmp_path, end_time=1.0)
    spec = f"{case}:small"
    # reference: one uninterrupted run
    use_fake(monkeypatch)
    ref_t = Target(spec, "dem", results_dir=tmp_path / "ref")
    assert run_target(ref_t)["status"] == "done"
    ref = read_result(ref_t.path)

    # interrupted: a slow run, checkpointing every 0.2 s, killed with SIGKILL (runner and worker)
    use_fake(monkeypatch, step_s=0.005)  # 500 steps ≈ 2.5 s
    t = Target(spec, "dem", results_dir=tmp_path / "res")
    assert t.key == ref_t.key                              # FAKE_STEP_S is not physics
    p = popen_cli("run", spec, "--solver", "dem", "--results", t.results_dir, "--checkpoint-interval", "0.2")
    wait_for(lambda: (m := Checkpoints(t.checkpoint_path, key=t.key).meta()) and m["generation"] >= 2,
             what="a few checkpoints")
    ck = Checkpoints(t.checkpoint_path, key=t.key)
    pid = _pid_in_log(t)
    # the runner first: killed second, it could see its worker die and tidy the leftover away before
    # its own SIGKILL landed (it did, beside other runs with the newest libraries)
    os.kill(p.pid, signal.SIGKILL)
    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:   # already gone with its runner (PDEATHSIG)
        pass
    p.communicate(timeout=10)
    m = ck.meta()
    assert 0 < m["sim_t"] < 1.0 and m["key"] == t.key
    assert not t.path.exists()
    assert t.path.with_name(t.path.stem + ".partial.h5.tmp").exists()   # the killed run's leftover
    st, why = t.state()
    assert st == "missing" and "checkpoint at t =" in why, why

    assert list(t.folder.glob("*.ckpt.*.state.npz"))
    assert json.loads(t.checkpoint_path.read_text())["format"] == 2    # a JSON manifest, not a pickle
    # resume (fast now) → the same file as the uninterrupted run
    use_fake(monkeypatch)
    rec = run_targets([t], quiet=True)[0]
    assert rec["status"] == "done", rec
    assert "resuming from checkpoint" in t.log_path.read_text()
    assert_results_equal(read_result(t.path), ref)
    assert not list(t.folder.glob("*.ckpt*"))              # checkpoints removed after completion
    assert not list(t.folder.glob("*.partial*"))


def test_resume_after_a_timeout(tmp_path, monkeypatch):
    """A run killed by the runner's timeout leaves its checkpoint; the next run continues from it."""
    case = case_copy(tmp_path, end_time=1.0)
    use_fake(monkeypatch)
    ref_t = Target(f"{case}:small", "dem", results_dir=tmp_path / "ref")
    run_target(ref_t)
    use_fake(monkeypatch, step_s=0.02)                      # 500 steps ≈ 10 s: the timeout hits mid-way
    t = Target(f"{case}:small", "dem", results_dir=tmp_path / "res")
    rec = run_target(t, timeout=4.0, checkpoint_interval=0.1)
    assert rec["status"] == "failed" and "timed out" in rec["why"]
    st, why = t.state()
    assert st == "failed"
    use_fake(monkeypatch)
    assert run_target(t)["status"] == "done"
    assert "resuming from checkpoint" in t.log_path.read_text()
    assert_results_equal(read_result(t.path), read_result(ref_t.path))


def test_checkpoint_of_another_key_or_format_is_not_used(tmp_path, monkeypatch):
    use_fake(monkeypatch)
    t = Target(f"{case_copy(tmp_path)}:small", "dem", results_dir=tmp_path / "res")
    t.folder.mkdir(parents=True)
    (t.folder / (t.checkpoint_path.name + ".0.h5")).write_bytes(b"junk")
    (t.folder / (t.checkpoint_path.name + ".0.state.npz")).write_bytes(b"junk")
    t.checkpoint_path.write_text(json.dumps({"format": 2, "key": "0" * 16, "generation": 0}))
    assert not Checkpoints(t.checkpoint_path, key=t.key).exists()           # another key
    t.checkpoint_path.write_text(json.dumps({"format": 1, "key": t.key, "generation": 0}))
    assert not Checkpoints(t.checkpoint_path, key=t.key).exists()           # another format
    assert t.state()[0] == "missing"
    assert run_target(t)["status"] == "done"
    assert "resuming" not in t.log_path.read_text()


class _Boom:
    def __reduce__(self):
        return (os.system, ("touch PWNED",))


def test_a_planted_pickle_checkpoint_is_never_unpickled(tmp_path, monkeypatch):
    """A .ckpt whose unpickling would run code is just an unusable manifest: nothing runs."""
    use_fake(monkeypatch)
    monkeypatch.chdir(tmp_path)
    t = Target(f"{case_copy(tmp_path)}:small", "dem", results_dir=tmp_path / "res")
    t.folder.mkdir(parents=True)
    t.checkpoint_path.write_bytes(pickle.dumps(_Boom()))
    assert not Checkpoints(t.checkpoint_path, key=t.key).exists()
    assert t.state()[0] == "missing"
    assert run_target(t)["status"] == "done"
    assert not (tmp_path / "PWNED").exists()


def test_force_discards_the_checkpoint(tmp_path, monkeypatch):
    case = case_copy(tmp_path, end_time=1.0)
    use_fake(monkeypatch, step_s=0.02)
    t = Target(f"{case}:small", "dem", results_dir=tmp_path / "res")
    run_target(t, timeout=4.0, checkpoint_interval=0.1)
    assert Checkpoints(t.checkpoint_path, key=t.key).exists()
    use_fake(monkeypatch)
    assert run_target(t, force=True)["status"] == "done"
    assert "resuming" not in t.log_path.read_text()
