"""Runner: target keys and staleness, parallel runs, failure records, locks, status/clean, Ctrl-C.

Every run goes through the real worker subprocess with the fake solver
(tests/fakes/fake_solver.py, selected by $GRANBENCH_SOLVER_MODULE_*), on a copy
of chute_40:small shortened to 0.3 s of simulated time.
"""

import json
import os
import signal
import subprocess
import sys

import pytest

from granbench.cases.results import read_result
from granbench.cases.runner import Interrupted, Lock, Locked, Target, run_target, run_targets, source_version
from tests.fakes.util import ROOT, case_copy, cli, copy_fake_package, edit, popen_cli, use_fake, wait_for


def _targets(case, res, solvers=("dem", "mpm"), overrides=()):
    return [Target(f"{case}:small", s, tuple(overrides), results_dir=res) for s in solvers]


def _span(path):
    """(start, end) of a result as the worker stamped them: ISO-8601 UTC, whole seconds (truncated, so a
    run that began after another ended never stamps an earlier start than that end)."""
    a = read_result(path).attrs
    return a["start_time"], a["end_time"]


def _ran(recs):
    return sorted(r["target"].rsplit(" / ", 1)[1] for r in recs if r["status"] == "done")


def test_staleness_reruns_exactly_the_affected_targets(tmp_path, monkeypatch):
    use_fake(monkeypatch)
    case, res = case_copy(tmp_path), tmp_path / "res"
    assert {t.state()[0] for t in _targets(case, res)} == {"missing"}
    assert _ran(run_targets(_targets(case, res), quiet=True)) == ["dem", "mpm"]
    assert _ran(run_targets(_targets(case, res), quiet=True)) == []          # nothing stale: nothing runs

    edit(case, r"^cfl = 0.4", "cfl = 0.3")                                    # MPM numerics
    dem, mpm = _targets(case, res)
    assert dem.state()[0] == "done"
    st, why = mpm.state()
    assert st == "stale" and "numerics.mpm.cfl 0.4→0.3" in why
    assert _ran(run_targets(_targets(case, res), quiet=True)) == ["mpm"]

    edit(case, r"^damping_ratio = 0.3", "damping_ratio = 0.2")                # DEM contact physics
    assert [t.state()[0] for t in _targets(case, res)] == ["stale", "done"]
    assert _ran(run_targets(_targets(case, res), quiet=True)) == ["dem"]

    edit(case, r"^inclination_deg = 40.0", "inclination_deg = 38.0")          # shared physics
    states = [t.state() for t in _targets(case, res)]
    assert [s for s, _ in states] == ["stale", "stale"]
    assert all("geometry.inclination_deg 40.0→38.0" in w for _, w in states)
    assert _ran(run_targets(_targets(case, res), quiet=True)) == ["dem", "mpm"]

    edit(case, r"^citation = .*$", 'citation = "edited"')                     # metadata only
    assert [t.state()[0] for t in _targets(case, res)] == ["done", "done"]


def test_solver_source_edit_stales_only_that_solvers_targets(tmp_path, monkeypatch):
    pkg = copy_fake_package(tmp_path, monkeypatch)
    use_fake(monkeypatch, dem="fakecopy.fake_solver")        # dem → the copy, mpm → tests.fakes
    case, res = case_copy(tmp_path), tmp_path / "res"
    v0 = source_version("dem")
    assert _ran(run_targets(_targets(case, res), quiet=True)) == ["dem", "mpm"]
    with open(pkg / "fake_solver.py", "a") as f:
        f.write("\n# an edit of the solver's source\n")
    assert source_version("dem") != v0
    dem, mpm = _targets(case, res)
    st, why = dem.state()
    assert st == "stale" and "dem source changed" in why
    assert mpm.state()[0] == "done"
    assert _ran(run_targets(_targets(case, res), quiet=True)) == ["dem"]
    r = read_result(dem.path)
    assert r.attrs["target_key"] == dem.key and r.attrs["target_module"] == "fakecopy.fake_solver"


def test_runner_modules_do_not_count_in_the_key(monkeypatch):
    use_fake(monkeypatch)
    from granbench.cases.runner import solver_source_files
    names = {p.name for p in solver_source_files("dem")}
    assert "fake_solver.py" in names and "results.py" in names and "worker.py" in names
    assert not names & {"runner.py", "cli.py", "sweep.py", "distributed.py", "progress.py"}


def test_overrides_share_results_of_equal_keys(tmp_path, monkeypatch):
    """A DEM-only override (contact.*) leaves the MPM key unchanged: that run is reused, not repeated."""
    use_fake(monkeypatch)
    case, res = case_copy(tmp_path), tmp_path / "res"
    run_targets(_targets(case, res), quiet=True)
    tt = _targets(case, res, overrides=("contact.damping_ratio=0.1",))
    assert [t.state()[0] for t in tt] == ["missing", "done"]     # a new point for DEM, not "stale"
    assert _ran(run_targets(tt, quiet=True)) == ["dem"]


def test_parallel_runs_overlap(tmp_path, monkeypatch):
    use_fake(monkeypatch, step_s=0.016)  # ~2.4 s of sleeping per run: longer than the stamps' 1 s resolution
    case, res = case_copy(tmp_path), tmp_path / "res"
    tt = [t for inc in (30, 35) for t in _targets(case, res, overrides=(f"geometry.inclination_deg={inc}",))]
    recs = run_targets(tt, jobs=4, quiet=True)
    assert [r["status"] for r in recs] == ["done"] * 4
    assert [r["target"] for r in recs] == [t.name for t in tt]                # order kept
    # overlap, not speed (a loaded machine makes any wall-clock ratio flaky): some run started before
    # another ended, read from the workers' own start/end stamps
    spans = sorted(_span(t.path) for t in tt)
    assert any(b[0] < a[1] for a, b in zip(spans, spans[1:])), spans
    assert all(read_result(t.path).attrs["target_key"] == t.key for t in tt)


@pytest.mark.parametrize("mode,exit_status,error,in_log", [
    ("crash", 1, "worker crashed, exit status 1", "RuntimeError: fake crash"),
    ("nan", 3, "blow-up", "FakeBlowUp"),
    ("segv", -signal.SIGSEGV, "worker killed by SIGSEGV", "fake pid"),
])
def test_failure_record(tmp_path, monkeypatch, mode, exit_status, error, in_log):
    use_fake(monkeypatch, mode=f"{mode}@geometry.inclination_deg=45")
    case, res = case_copy(tmp_path), tmp_path / "res"
    good, bad = (Target(f"{case}:small", "dem", (f"geometry.inclination_deg={i}",), results_dir=res)
                 for i in (40, 45))
    recs = run_targets([bad, good], quiet=True)
    assert [r["status"] for r in recs] == ["failed", "done"]       # the failure did not stop the others
    rec = json.loads(bad.failure_path.read_text())
    assert rec["exit_status"] == exit_status and error in rec["error"] and in_log in rec["log_tail"]
    assert rec["key"] == bad.key and rec["overrides"] == ["geometry.inclination_deg=45"]
    assert not bad.path.exists()
    st, why = bad.state()
    assert st == "failed" and error in why
    # fixed: the next run retries it and the record goes
    use_fake(monkeypatch)
    assert [r["status"] for r in run_targets([bad, good], quiet=True)] == ["done", "skipped"]
    assert not bad.failure_path.exists() and bad.state()[0] == "done"


def test_timeout_kills_a_hanging_run(tmp_path, monkeypatch):
    use_fake(monkeypatch, mode="hang")
    t = _targets(case_copy(tmp_path), tmp_path / "res", ("dem",))[0]
    rec = run_target(t, timeout=1.0)   # no wall-clock bound (slow beside other runs): the SIGKILL status proves it
    assert rec["status"] == "failed" and "timed out after 1 s" in rec["why"]
    f = json.loads(t.failure_path.read_text())
    assert f["timed_out"] and f["exit_status"] == -signal.SIGKILL
    assert not t.lock_path.exists()


def test_cli_run_reports_failures_with_nonzero_exit(tmp_path, monkeypatch):
    use_fake(monkeypatch, mode="nan@geometry.inclination_deg=40")
    case = case_copy(tmp_path)
    p = cli("run", f"{case}:small", "--solver", "both", "-j", "2", "--results", tmp_path / "res")
    assert p.returncode == 1
    assert "failed: chute_40:small / dem: solver stopped: blow-up" in p.stderr
    assert "FakeBlowUp" in p.stderr                        # the log tail is shown
    assert "done chute_40:small / mpm" not in p.stdout     # same mode applies to both solvers
    s = cli("status", f"{case}:small", "--results", tmp_path / "res")
    assert s.returncode == 0 and s.stdout.count("failed ") == 2


def test_held_lock_makes_the_second_runner_report_locked(tmp_path, monkeypatch):
    use_fake(monkeypatch)
    t = _targets(case_copy(tmp_path), tmp_path / "res", ("dem",))[0]
    with Lock(t.lock_path):
        assert t.state()[0] == "running"
        with pytest.raises(Locked):
            Lock(t.lock_path).__enter__()
        rec = run_target(t)
        assert rec["status"] == "locked" and "being written" in rec["why"]
        assert not t.path.exists() and not t.log_path.exists()
        p = cli("run", f"{t.spec}", "--solver", "dem", "--results", t.results_dir)
        assert p.returncode == 1 and "being written" in p.stderr
        s = cli("status", t.spec, "--solver", "dem", "--results", t.results_dir)
        assert s.stdout.startswith("running")
    assert not t.lock_path.exists()
    assert run_target(t)["status"] == "done"


def test_lock_of_a_killed_runner_does_not_block(tmp_path):
    lock = tmp_path / "x.lock"
    code = f"from granbench.cases.runner import Lock; import time; Lock({str(lock)!r}).__enter__(); print('held', flush=True); time.sleep(60)"
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, cwd=ROOT,
                         env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert p.stdout.readline().strip() == "held"
    assert Lock.holder(lock) == f"{p.pid}@{os.uname().nodename}"
    p.kill()
    p.wait()
    assert lock.exists() and Lock.holder(lock) is None      # file left behind, but nobody holds it
    with Lock(lock):
        assert Lock.holder(lock) is not None


def test_status_and_clean(tmp_path, monkeypatch):
    use_fake(monkeypatch)
    case, res = case_copy(tmp_path), tmp_path / "res"
    run_targets(_targets(case, res, overrides=("geometry.inclination_deg=35",)), quiet=True)
    # status without CASE lists the library cases and what the results folder holds
    s = cli("status", "--results", res)
    line = [ln for ln in s.stdout.splitlines() if "inclination_deg=35" in ln]
    assert len(line) == 2 and all(ln.startswith("done") for ln in line), s.stdout
    assert "missing  chute_30 / dem" in s.stdout
    s = cli("status", "--results", res, "--state", "done")
    assert all(ln.startswith("done") for ln in s.stdout.splitlines()[:-1])
    dem = _targets(case, res, ("dem",), ("geometry.inclination_deg=35",))[0]
    c = cli("clean", f"{case}:small", "--solver", "dem", "--set", "geometry.inclination_deg=35", "--results", res)
    assert c.returncode == 0 and dem.path.name in c.stdout and dem.log_path.name in c.stdout
    assert dem.state()[0] == "missing" and not dem.outputs()


def test_cli_run_says_what_it_skips_and_why(tmp_path, monkeypatch):
    use_fake(monkeypatch)
    case, res = case_copy(tmp_path), tmp_path / "res"
    cli("run", f"{case}:small", "--results", res, "-q")
    edit(case, r"^cfl = 0.4", "cfl = 0.3")
    p = cli("run", f"{case}:small", "--results", res)
    assert p.returncode == 0
    assert "skip chute_40:small / dem: up to date (dem-" in p.stdout
    assert "run  chute_40:small / mpm: stale (case changed (numerics.mpm.cfl 0.4→0.3))" in p.stdout
    assert "2 target(s): 1 done, 1 skipped" in p.stdout
    assert "\r" not in p.stdout                                   # not a TTY: plain lines


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_sigint_stops_cleanly_and_keeps_finished_results(tmp_path, monkeypatch, sig):
    use_fake(monkeypatch, step_s=0.01)
    fast, slow = case_copy(tmp_path, 0.05, "fast.toml"), case_copy(tmp_path, 30.0, "slow.toml")
    edit(slow, r'^name = "chute_40"', 'name = "slow"')
    res = tmp_path / "res"
    p = popen_cli("run", f"{fast}:small", f"{slow}:small", "--solver", "dem", "-j", "2", "--results", res,
                  "--checkpoint-interval", "0.2")
    tf, ts = Target(f"{fast}:small", "dem", results_dir=res), Target(f"{slow}:small", "dem", results_dir=res)
    wait_for(lambda: tf.path.exists() and ts.checkpoint_path.exists(), what="fast result + slow checkpoint")
    pid = int(wait_for(lambda: [ln for ln in ts.log_path.read_text().splitlines() if ln.startswith("fake pid")],
                       what="worker pid")[0].split()[-1])
    os.kill(p.pid, sig)
    out, _ = p.communicate(timeout=20)
    assert p.returncode == 130, out
    assert "interrupted" in out
    assert tf.state()[0] == "done"                                # the finished result is kept
    assert not ts.path.exists() and not ts.lock_path.exists()     # nothing half-written, no lock left
    st, why = ts.state()
    assert st == "missing" and "checkpoint" in why                # … and the run can resume
    assert not ts.failure_path.exists()
    with pytest.raises(ProcessLookupError):                       # the worker is gone
        wait_for(lambda: os.kill(pid, 0) and False, timeout=5)


def test_interrupt_in_process_raises_interrupted(tmp_path, monkeypatch):
    """run_targets itself: a KeyboardInterrupt in the main thread stops the workers and raises Interrupted."""
    use_fake(monkeypatch, step_s=0.01)
    # under a shell's background job SIGINT arrives ignored; this test needs Python's handler
    monkeypatch.setattr(signal, "_gb_prev", signal.signal(signal.SIGINT, signal.default_int_handler), raising=False)
    res = tmp_path / "res"
    t = Target(f"{case_copy(tmp_path, 30.0)}:small", "dem", results_dir=res)
    import threading
    threading.Timer(1.0, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
    with pytest.raises(Interrupted) as e:
        run_targets([t], jobs=2, quiet=True)
    assert e.value.records[0]["status"] == "interrupted"
    assert not t.lock_path.exists() and not t.path.exists() and not t.failure_path.exists()
