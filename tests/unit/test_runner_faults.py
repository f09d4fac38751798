"""Runner faults: the worker simulates the validated case (not a path), symlinks in a results
folder are refused, a full disk is recorded, clean removes only owned files, an interrupted
run says what it stopped and kept and keeps every run's log, dask forwards no test seam
unless asked. Every run uses the fake solver through the real worker subprocess."""

import errno
import json
import os
import signal
import subprocess
import sys

import pytest

from granbench.cases.results import read_result
from granbench.cases.runner import Target, execute, run_targets
from granbench.cases.runner import distributed as gd
from tests.fakes.util import ROOT, case_copy, cli, edit, popen_cli, use_fake, wait_for


# ---------------------------------------------------------------- item 2: a relative case path
def test_worker_simulates_the_validated_case_whatever_its_cwd(tmp_path, monkeypatch):
    """The worker runs in the repository root; a decoy demo.toml there must not be simulated."""
    use_fake(monkeypatch)
    here, fake_root = tmp_path / "elsewhere", tmp_path / "root"
    here.mkdir(), fake_root.mkdir()
    case_copy(here, name="demo.toml")
    decoy = case_copy(fake_root, name="demo.toml")
    edit(decoy, r"^inclination_deg = 40.0", "inclination_deg = 30.0")
    monkeypatch.setattr(execute, "ROOT", fake_root)                 # the worker's cwd holds the decoy
    monkeypatch.setenv("PYTHONPATH", str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    monkeypatch.chdir(here)
    t = Target("demo.toml:small", "dem", results_dir=tmp_path / "res")
    assert t.spec == f"{here / 'demo.toml'}:small"                  # made absolute at construction
    rec = run_targets([t], quiet=True)[0]
    assert rec["status"] == "done", rec
    r = read_result(t.path)
    assert r.case.geometry.inclination_deg == 40.0 and r.attrs["target_key"] == t.key
    assert r.case.solver_hash("dem") == t.case_hash


def test_worker_refuses_a_case_of_another_hash(tmp_path):
    case = case_copy(tmp_path)
    from granbench.cases.loader import load_case
    c = load_case(f"{case}:small")
    out = tmp_path / "res" / "dem-0000000000000000.h5"
    p = subprocess.run([sys.executable, "-m", "granbench.cases.runner.worker", "--case", f"{case}:small", "--solver", "dem",
                        "--case-json", "-", "--solver-hash", "f" * 16, "--out", str(out)],
                       input=c.to_json(), capture_output=True, text=True, cwd=ROOT, timeout=60,
                       env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert p.returncode == 2, p.stderr
    assert f"key 'solver_hash' = '{c.solver_hash('dem')}'" in p.stderr and "f" * 16 in p.stderr, p.stderr
    assert "refusing" in p.stderr and not out.parent.exists()


# ---------------------------------------------------------------- item 4: symlinks
@pytest.mark.parametrize("suffix", [".log", ".lock", ".failed.json", ".h5", ".h5.tmp", ".partial.h5.tmp"])
def test_symlinked_file_is_refused_and_its_target_untouched(tmp_path, monkeypatch, suffix):
    use_fake(monkeypatch)
    case, res = case_copy(tmp_path), tmp_path / "res"
    t = Target(f"{case}:small", "dem", results_dir=res)
    outside = tmp_path / "outside.txt"
    outside.write_text("precious notes\n")
    t.folder.mkdir(parents=True)
    link = t.folder / f"{t.path.stem}{suffix}"
    link.symlink_to(outside)
    st, why = t.state()
    assert st == "stale" and f"refusing symlinked {link.name}" in why, why
    p = cli("run", f"{case}:small", "--solver", "dem", "--results", res)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stdout + p.stderr
    assert f"error: chute_40:small / dem: refusing symlinked {link}" in p.stderr, p.stderr
    assert outside.read_text() == "precious notes\n"
    assert link.is_symlink()
    if suffix != ".failed.json":
        assert not os.path.lexists(t.failure_path)                  # no failure record for a refusal
    assert not (t.path.exists() and not t.path.is_symlink())         # nothing reads as complete


# ---------------------------------------------------------------- item 10: disk full
def _fail_open(monkeypatch, names, how="raise"):
    """os.open of files named in ``names`` fails with ENOSPC (or, how='devfull', opens /dev/full)."""
    real = os.open

    def fake(path, flags, *a, **kw):
        if os.path.basename(str(path)) in names:
            if how == "raise":
                raise OSError(errno.ENOSPC, "No space left on device", str(path))
            return real("/dev/full", os.O_WRONLY)
        return real(path, flags, *a, **kw)
    monkeypatch.setattr(os, "open", fake)


def test_disk_full_is_recorded_and_the_other_targets_go_on(tmp_path, monkeypatch):
    use_fake(monkeypatch)
    case, res = case_copy(tmp_path), tmp_path / "res"
    bad, good = (Target(f"{case}:small", "dem", (f"geometry.inclination_deg={i}",), results_dir=res) for i in (45, 40))
    _fail_open(monkeypatch, {bad.log_path.name})
    recs = run_targets([bad, good], quiet=True)
    assert [r["status"] for r in recs] == ["failed", "done"], recs
    assert "No space left on device" in recs[0]["why"] and "(disk full?)" in recs[0]["why"]
    fail = json.loads(bad.failure_path.read_text())
    assert fail["status"] == "failed" and "disk full?" in fail["error"] and fail["key"] == bad.key
    assert bad.state()[0] == "failed" and not bad.path.exists() and not bad.lock_path.exists()


def test_disk_full_for_the_failure_record_too(tmp_path, monkeypatch):
    use_fake(monkeypatch)
    case, res = case_copy(tmp_path), tmp_path / "res"
    t = Target(f"{case}:small", "dem", results_dir=res)
    _fail_open(monkeypatch, {t.log_path.name, t.failure_path.name + ".tmp"})
    rec = run_targets([t], quiet=True)[0]
    assert rec["status"] == "failed" and "the failure record could not be written either" in rec["why"], rec
    assert "record" not in rec and not t.failure_path.exists() and not t.path.exists()
    assert not list(res.rglob("*.tmp")) and not t.lock_path.exists()


def test_log_writes_failing_mid_run_do_not_stop_it(tmp_path, monkeypatch):
    use_fake(monkeypatch)
    case, res = case_copy(tmp_path), tmp_path / "res"
    t = Target(f"{case}:small", "dem", results_dir=res)
    _fail_open(monkeypatch, {t.log_path.name}, how="devfull")      # every write: ENOSPC
    rec = run_targets([t], quiet=True)[0]
    assert rec["status"] == "done" and "the log is incomplete" in rec["why"] and "disk full?" in rec["why"], rec
    assert t.state()[0] == "done"


@pytest.mark.parametrize("interval,then", [(None, "no checkpoint had been saved, so it starts again"),
                                            (0.05, "it resumes from the last checkpoint, which is kept")])
def test_a_worker_stopped_by_a_full_disk_says_so_plainly(tmp_path, monkeypatch, capsys, interval, then):
    """The worker's own write fails with ENOSPC half-way: before, "worker crashed, exit status 1" and
    the worker's traceback quoted; now what happened, what to do and what is kept, and the log's path
    instead of the traceback; the rerun after space was freed completes (from the checkpoint when
    one was saved)."""
    from granbench.cli.main import main
    case, res = case_copy(tmp_path), tmp_path / "res"
    use_fake(monkeypatch, mode="diskfull", step_s=0.01 if interval else 0)
    argv = ["run", f"{case}:small", "--solver", "dem", "--results", str(res), "-q"]
    if interval:
        argv += ["--checkpoint-interval", str(interval)]
    assert main(argv) == 1
    err = capsys.readouterr().err
    t = Target(f"{case}:small", "dem", results_dir=res)
    assert f"the disk is full: the worker could not write (OSError: [Errno 28] No space left on device" in err
    assert f"free space in {t.folder} and rerun the same command: {then}" in err, err
    assert "kept as " + t.path.stem + ".incomplete.h5" in err
    assert f"(the worker's traceback is in {t.log_path})" in err
    assert "Traceback" not in err and "| " not in err                   # the log is named, not quoted
    assert "Traceback" in t.log_path.read_text()                         # … and it has the traceback
    assert json.loads(t.failure_path.read_text())["disk_full"] is True
    use_fake(monkeypatch)
    assert main(argv) == 0 and t.state()[0] == "done"
    assert ("resuming from checkpoint" in t.log_path.read_text()) == bool(interval)


def test_a_full_disk_is_recognised_when_the_worker_then_segfaults():
    """A real 2 MB tmpfs (the issue-24 re-probe): h5py segfaulted after its flush failed with ENOSPC,
    so the worker died of SIGSEGV and the user read "worker killed by SIGSEGV" and 40 quoted lines;
    the evidence is in the tail or, when the runner's own log write failed too, in that error."""
    tail = ("progress sim_t=0.71 …\nTraceback (most recent call last):\n  File \"h5py/_objects.pyx\"\n"
            "OSError: [Errno 28] Can't write data (file write failed: errno = 28, error message = 'No space left "
            "on device')\nHDF5-DIAG: Error detected in HDF5 (1.14.2): Slist already enabled?\n")
    got = execute.disk_full_cause(-signal.SIGSEGV, tail)
    assert got.startswith("OSError: [Errno 28] Can't write data") and "No space left on device" in got
    full = OSError(errno.ENOSPC, "No space left on device")
    assert execute.disk_full_cause(-signal.SIGSEGV, "HDF5-DIAG: Slist already enabled?", full) == \
        "the runner's own log write: OSError: [Errno 28] No space left on device"
    assert execute.disk_full_cause(-signal.SIGSEGV, "Segmentation fault") == ""        # no evidence: not said
    diag = (", filename = '/r/c/dem-k.partial.h5.tmp', file descriptor = 3, errno = 28, error message = 'No space "
            "left on device', buf = 0x557d, total write size = 352")            # the tail of the real tmpfs run
    assert execute.disk_full_cause(-signal.SIGSEGV, "HDF5-DIAG: …\n" + diag) == \
        "HDF5: No space left on device writing /r/c/dem-k.partial.h5.tmp"
    assert execute.disk_full_cause(0, tail) == ""                                        # a finished run
    assert execute.disk_full_cause(1, "", OSError(errno.EACCES, "Permission denied")) == ""


# ---------------------------------------------------------------- item 12: clean
def test_clean_removes_exactly_the_owned_files(tmp_path, monkeypatch):
    use_fake(monkeypatch)
    case, res = case_copy(tmp_path), tmp_path / "res"
    t = Target(f"{case}:small", "dem", results_dir=res)
    run_targets([t], quiet=True)
    stem = t.path.stem
    owned = [f"{stem}.log.1", f"{stem}.partial.h5.tmp", f"{stem}.failed.json.tmp", f"{stem}.ckpt",
             f"{stem}.ckpt.3.h5", f"{stem}.ckpt.3.state.npz", f"{stem}.xdmf"]
    foreign = [f"{stem}.h5.backup", f"{stem}.my-notes.txt", f"{stem}.ckpt.notes.h5", f"{stem}.log.old",
               f"{stem}-copy.h5"]
    for n in owned + foreign:
        (t.folder / n).write_text("x")
    p = cli("clean", f"{case}:small", "--solver", "dem", "--results", res)
    assert p.returncode == 0, p.stderr
    left = sorted(q.name for q in t.folder.iterdir())
    assert left == sorted(foreign), left
    for n in owned + [t.path.name, t.log_path.name]:
        assert n in p.stdout
    assert t.state()[0] == "missing"


# ---------------------------------------------------------------- item 14: interrupted runs
def test_sigterm_says_what_it_stopped_and_each_run_keeps_its_log(tmp_path, monkeypatch):
    use_fake(monkeypatch)
    case, res = case_copy(tmp_path, 0.3), tmp_path / "res"
    dem, mpm = (Target(f"{case}:small", s, results_dir=res) for s in ("dem", "mpm"))
    assert run_targets([dem], quiet=True)[0]["status"] == "done"
    first_log = dem.log_path.read_text()
    use_fake(monkeypatch, step_s=0.02)
    p = popen_cli("run", f"{case}:small", "--force", "--results", res)
    rotated = dem.log_path.with_name(dem.log_path.name + ".1")
    wait_for(lambda: rotated.exists() and "progress" in dem.log_path.read_text(), what="rerun started")
    os.kill(p.pid, signal.SIGTERM)
    out, _ = p.communicate(timeout=30)
    assert p.returncode == 130, out
    assert "nothing to do" not in out
    assert "stop chute_40:small / dem: stopped while running (SIGTERM)" in out, out
    assert f"the complete {dem.path.name} written before is kept" in out
    assert "stop chute_40:small / mpm: not started (interrupted)" in out
    assert "2 target(s): 2 interrupted" in out
    assert dem.state()[0] == "done"                                  # the complete result survives …
    assert rotated.read_text() == first_log and "wrote" in first_log  # … with its log
    assert dem.log_path.read_text() != first_log
    assert not mpm.path.exists()


def test_logs_rotate_and_stay_bounded(tmp_path):
    log = tmp_path / "dem-0.log"
    for i in range(8):
        execute.rotate_logs(log, keep=3)
        log.write_text(f"run {i}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dem-0.log", "dem-0.log.1", "dem-0.log.2", "dem-0.log.3"]
    assert [(tmp_path / f"dem-0.log.{i}").read_text() for i in (1, 2, 3)] == ["run 6", "run 5", "run 4"]


# ---------------------------------------------------------------- item 16: dask environment
def test_dask_task_forwards_no_test_seam_unless_asked(tmp_path, monkeypatch):
    use_fake(monkeypatch, mode="crash")
    monkeypatch.delenv("GRANBENCH_DASK_FORWARD_ENV", raising=False)
    monkeypatch.setenv("GRANBENCH_CHECKPOINT_INTERVAL_S", "12")
    t = Target(f"{case_copy(tmp_path)}:small", "dem", results_dir=tmp_path / "res")
    assert gd.payload(t)["env"] == {"GRANBENCH_CHECKPOINT_INTERVAL_S": "12"}
    monkeypatch.setenv("GRANBENCH_DASK_FORWARD_ENV", "GRANBENCH_SOLVER_MODULE_*, GRANBENCH_FAKE_MODE,PATH")
    env = gd.payload(t)["env"]
    assert env == {"GRANBENCH_CHECKPOINT_INTERVAL_S": "12", "GRANBENCH_SOLVER_MODULE_DEM": "tests.fakes.fake_solver",
                   "GRANBENCH_SOLVER_MODULE_MPM": "tests.fakes.fake_solver", "GRANBENCH_FAKE_MODE": "crash"}


def test_dask_execute_applies_forwarded_variables_only_while_it_runs(tmp_path, monkeypatch):
    use_fake(monkeypatch)
    monkeypatch.setenv("GRANBENCH_DASK_FORWARD_ENV", "GRANBENCH_FAKE_*")
    t = Target(f"{case_copy(tmp_path)}:small", "dem", results_dir=tmp_path / "res")
    task = gd.payload(t)
    task["env"] = {"GRANBENCH_FAKE_MODE": "nan"}                     # what a client asked for
    monkeypatch.delenv("GRANBENCH_FAKE_MODE", raising=False)
    monkeypatch.setenv("GRANBENCH_OWN_SETTING", "mine")              # the dask worker's own
    rec = gd.execute(task)
    assert rec["status"] == "failed" and rec["exit_status"] == 3, rec  # the forwarded switch applied
    assert "GRANBENCH_FAKE_MODE" not in os.environ                   # … and removed afterwards
    assert os.environ["GRANBENCH_OWN_SETTING"] == "mine"             # its own variables are kept


def test_insecure_scheduler_warning():
    assert gd.insecure("tcp://10.0.0.5:8786") and "tls://" in gd.insecure("tcp://10.0.0.5:8786")
    assert gd.insecure("tcp://127.0.0.1:8786") is None and gd.insecure("tls://10.0.0.5:8786") is None


def test_an_unreachable_scheduler_is_one_error_line_exit_2(tmp_path, monkeypatch, capsys):
    """Nobody listens on port 1: before, 30 s then a 55-line dask traceback, exit 1 and a summary
    "1 target(s): nothing to do"; now one error line naming the address, exit 2, nothing written
    (the connect timeout is shortened to keep the test short; the path is the same)."""
    pytest.importorskip("distributed")   # in the lock and CI's install; a bare environment lacks it
    from granbench.cli.main import main
    use_fake(monkeypatch)
    monkeypatch.setattr(gd, "CONNECT_TIMEOUT_S", 1.0)
    res = tmp_path / "res"
    rc = main(["run", f"{case_copy(tmp_path)}:small", "--solver", "dem", "--scheduler", "tcp://127.0.0.1:1",
               "--results", str(res)])
    out, err = capsys.readouterr()
    assert rc == 2, (out, err)
    assert "Traceback" not in out + err and "nothing to do" not in out + err
    assert "error: --scheduler tcp://127.0.0.1:1: no dask scheduler answered within 1 s" in err
    assert "nothing was run" in err
    assert not res.exists() or not any(res.rglob("*.h5"))


# ---- a timed-out run leaves no .partial.h5.tmp (issue 30 item 3) ----
def test_a_timed_out_run_leaves_no_partial_tmp_and_keeps_the_incomplete_result(tmp_path, monkeypatch):
    """--timeout kills the worker mid-run (its .partial.h5.tmp is open); the runner removes the
    unstamped file, and the NAME.incomplete.h5 an earlier failed run left (kept by the rules)
    stays."""
    use_fake(monkeypatch, mode="hang")
    t = Target(f"{case_copy(tmp_path)}:small", "dem", results_dir=tmp_path / "res")
    t.folder.mkdir(parents=True)
    kept = t.path.with_suffix(".incomplete.h5")
    kept.write_bytes(b"an earlier failed run's partial result")
    # watched from a thread, not from the progress lines (rate-limited: none may come after the file
    # opens); the fake hangs half-way for ever, so the kill comes at the timeout: 15 s lets a worker on
    # a loaded machine reach its .partial.h5.tmp first (2 s did not, beside the check runs)
    import threading
    partial, seen, done = t.path.with_name(t.path.stem + ".partial.h5.tmp"), [], threading.Event()

    def watch():
        while not done.is_set():
            seen.append(partial.exists())
            done.wait(0.05)
    w = threading.Thread(target=watch, daemon=True)
    w.start()
    try:
        rec = execute.run_target(t, timeout=15.0)
    finally:
        done.set()
        w.join()
    assert rec["status"] == "failed" and "timed out" in rec["why"]
    assert any(seen), "the worker had its .partial.h5.tmp open when it was killed"
    names = sorted(p.name for p in t.folder.iterdir())
    assert not [n for n in names if ".partial" in n], names
    assert kept.read_bytes() == b"an earlier failed run's partial result"
    assert not t.lock_path.exists()


def test_a_killed_runner_s_leftovers_go_before_the_next_worker_starts(tmp_path, monkeypatch):
    """A runner killed from outside (timeout -s KILL, a CI job's limit) tidies nothing: its
    worker dies by PDEATHSIG and leaves .partial.h5.tmp and a dead lock. The next run removes
    them under the lock before its worker starts, keeping NAME.incomplete.h5."""
    use_fake(monkeypatch)
    t = Target(f"{case_copy(tmp_path)}:small", "dem", results_dir=tmp_path / "res")
    t.folder.mkdir(parents=True)
    stem = t.path.stem
    left = [t.folder / f"{stem}.partial.h5.tmp", t.folder / f"{stem}.partial.h5"]
    planted = b"a killed worker's unstamped file"
    for p in left:
        p.write_bytes(planted)
    kept = t.folder / f"{stem}.incomplete.h5"
    kept.write_bytes(b"kept")
    first = []

    def _planted(p):
        try:
            return p.read_bytes() == planted
        except FileNotFoundError:
            return False

    def on_line(tt, line):
        # the new worker opens its own NAME.partial.h5.tmp soon after its first line: on a loaded machine
        # that file may exist by the time the line is read, so a leftover is a file still holding the
        # planted bytes (failed once in CI that way)
        if not first:
            first.append([p.name for p in left if _planted(p)])
    assert execute.run_target(t, on_line=on_line)["status"] == "done"
    assert first == [[]], f"still there while the new worker ran: {first}"
    assert not any(p.exists() for p in left)
