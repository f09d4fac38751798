"""Running one target: the worker subprocess, its timeout, its log and failure record.

Each run executes in its own worker process (``python -m granbench.cases.runner.worker``,
which runs the solver through :mod:`cases.driver`), so numba's and Taichi's
process state never mix. The target's lock (:mod:`cases.runner.locks`) is held
while it runs; the worker's output goes to ``<target>.log`` and to ``on_line``
(progress); a failure leaves ``<target>.failed.json`` (exit status, error, log
tail). Checkpoints are :class:`cases.checkpoint.Checkpoints` at ``<target>.ckpt``
(JSON manifest + ``.ckpt.<gen>.state.npz`` + ``.ckpt.<gen>.h5``), written and
resumed by the worker; ``--force`` removes them first.

The worker gets the case the runner validated and keyed as canonical JSON on
its stdin (``--case-json -`` with the expected solver hash), never a path it
would resolve from its own working directory.

Each run keeps its log: the previous ``<target>.log`` is rotated to ``.log.1``
(… ``.log.5``, the oldest dropped) before a new run starts, so an interrupted
rerun never overwrites the log of the complete result it would have replaced.
The runner's own files (log, failure record, lock) follow the output rule of
:mod:`cases.outputs` (regular files, ``O_NOFOLLOW``, a FIFO never blocks), and a
target with a symlink on the way to its folder or among its files, or a file that
is not a regular file, is refused (a ``failed`` record with ``refused``, no failure
record written). An ``OSError`` of the runner's own writes (disk full, permissions)
becomes a ``failed`` record naming it (the failure record is still attempted; the
record says when that failed too), and the other targets go on; a worker that died
of an exception has its last traceback line in the record's ``why``.

After the worker exits, with the lock still held, :func:`tidy` removes what it
cannot have finished (a killed or timed-out worker's ``.partial.h5.tmp``, checkpoint
files the manifest does not name, e.g. a save cut short by a full disk) and, when the
run completed, the ``.incomplete.h5`` of an earlier failed run; an incomplete result
of a failed run (``NAME.incomplete.h5``) is kept. It also runs once the lock is taken,
before the worker starts, for what a runner killed from outside (``timeout -s KILL``)
could not tidy. ``--timeout`` kills the worker's whole process group.
"""

from __future__ import annotations

import collections
import errno
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from ..checkpoint import Checkpoints
from ..outputs import check_output, describe_unsafe, open_regular
from ..results import incomplete_path, tmp_path
from .locks import Lock, Locked
from .sources import ROOT
from .targets import LOG_KEEP, Target

DEFAULT_CHECKPOINT_INTERVAL_S = float(os.environ.get("GRANBENCH_CHECKPOINT_INTERVAL_S", 300))


class RunControl:
    """The live worker processes of one run and whether it was cancelled (Ctrl-C / SIGTERM).

    :func:`cases.runner.run_targets` makes one per call and passes it to every
    :func:`run_target` it starts; cancelling terminates the registered workers and
    makes targets not yet started report ``interrupted``."""

    def __init__(self):
        self._procs: dict = {}        # Popen → target name
        self._lock = threading.Lock()
        self._cancel = threading.Event()
        self.reason = "Ctrl-C"        # what stopped the run ("SIGTERM" when the pool got one)
        self.stopped: dict = {}       # result path → record of a target stopped while it ran

    @property
    def cancelled(self) -> bool:
        return self._cancel.is_set()

    def add(self, proc, name: str):
        with self._lock:
            self._procs[proc] = name

    def discard(self, proc):
        with self._lock:
            self._procs.pop(proc, None)

    def cancel(self):
        self._cancel.set()

    def terminate_all(self):
        """Cancel, and send SIGTERM to every live worker."""
        self._cancel.set()
        with self._lock:
            procs = list(self._procs)
        for p in procs:
            try:
                p.terminate()
            except OSError:
                pass


def _oserror(e: OSError) -> str:
    hint = " (disk full?)" if e.errno in (errno.ENOSPC, errno.EDQUOT) else ""
    return f"OSError: {e}{hint}"


class _Log:
    """A target's log, opened without following a symlink (an OSError here is raised: no run
    starts without its log). A write that fails later (disk full) is remembered in ``error``,
    not raised, and the run goes on; the last lines are kept in memory (``tail``) for the
    failure record, whether or not they reached the file."""

    def __init__(self, path: Path, header: str, n: int = 40, checked: bool = False):
        self.path, self.error, self._f = path, None, None
        self.lines = collections.deque(maxlen=n)
        fd = open_regular(path, checked=checked)   # the output rule: regular file, no symlink, no FIFO
        self._f = os.fdopen(fd, "w")
        self.write(header)

    def write(self, line: str):
        self.lines.append(line.rstrip("\n"))
        if self._f is None:
            return
        try:
            self._f.write(line)
            self._f.flush()
        except OSError as e:
            self.error = self.error or e
            self.close()

    def close(self):
        f, self._f = self._f, None
        if f is not None:
            try:
                f.close()
            except OSError as e:
                self.error = self.error or e

    @property
    def tail(self) -> str:
        return "\n".join(self.lines)


def rotate_logs(log_path: Path, keep: int = LOG_KEEP):
    """``NAME.log`` → ``NAME.log.1`` → … → ``NAME.log.KEEP`` (the oldest dropped): each run keeps its log."""
    if not os.path.lexists(log_path):
        return
    for i in range(keep, 0, -1):
        src = log_path if i == 1 else log_path.with_name(f"{log_path.name}.{i - 1}")
        if os.path.lexists(src):
            os.replace(src, log_path.with_name(f"{log_path.name}.{i}"))


def write_record(path: Path, record: dict):
    """Write a failure record atomically (``NAME.tmp`` → rename), never through a symlink nor onto
    anything but a regular file (:func:`cases.outputs.check_output`; an OutputError is an OSError)."""
    check_output(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW, 0o644)
        with os.fdopen(fd, "w") as f:
            f.write(json.dumps(record, indent=2))
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise


def _stopped_why(path: Path, key: str, ck_path: Path, reason: str) -> str:
    """What an interrupted run stopped and what it kept."""
    stopped = f"stopped while running ({reason})"
    if path.exists():  # a forced rerun of a complete result: that result stays
        return f"{stopped}; the complete {path.name} written before is kept (still up to date)"
    ck = Checkpoints(ck_path, key=key)
    if ck.exists():
        t = (ck.meta() or {}).get("sim_t")
        kept = f"its checkpoint at t = {t:.4g} s is kept" if t is not None else "its checkpoint is kept"
        return f"{stopped}; {kept} and the next run resumes it"
    return f"{stopped}; no checkpoint yet: the next run starts over"


_EXC_LINE = re.compile(r"^(?:[A-Za-z_][\w.]*\.)?[A-Z]\w*(?:Error|Exception)\b(?::.*)?$")


def _cause(tail: str) -> str:
    """The exception line that ends a traceback in the log tail (``OSError: [Errno 28] …``), with
    a hint for a full disk, or ""."""
    for line in reversed(tail.splitlines()):
        line = line.strip()
        if not line:
            continue
        if not _EXC_LINE.match(line):
            return ""
        return line if len(line) <= 300 else line[:300] + "…"
    return ""


_DISK_FULL = ("[Errno 28]", "No space left on device", "[Errno 122]", "Disk quota exceeded")


def disk_full_cause(rc: int, tail: str, log_error: OSError | None = None) -> str:
    """The evidence that a failed worker (exit status ``rc`` ≠ 0: an exception, or a signal: h5py
    can segfault after a write failed with ENOSPC) was stopped by a full disk: the last line of its
    log ``tail`` naming ENOSPC / EDQUOT, else the runner's own failed log write when that was one
    (the worker's words then never reached the log); "" when nothing says so."""
    if rc == 0:
        return ""
    for line in reversed(tail.splitlines()):
        if any(m in line for m in _DISK_FULL):
            line = line.strip()
            if _EXC_LINE.match(line):   # the worker's exception line
                return line if len(line) <= 300 else line[:300] + "…"
            # a fragment of HDF5's diagnostics (", filename = '…', errno = 28, …"): said plainly
            what = "Disk quota exceeded" if ("122" in line or "quota" in line) else "No space left on device"
            m = re.search(r"filename = '([^']+)'", line)
            return f"HDF5: {what}" + (f" writing {m.group(1)}" if m else "")
    if log_error is not None and getattr(log_error, "errno", None) in (errno.ENOSPC, errno.EDQUOT):
        return f"the runner's own log write: OSError: {log_error}"
    return ""


def _disk_full_why(cause: str, folder: Path, resumable: bool, kept: Path | None) -> str:
    """The plain message of a worker stopped by a full disk (or quota): what happened, what to do,
    what is kept. ``cause`` is the worker's exception line (its traceback stays in the log)."""
    then = ("it resumes from the last checkpoint, which is kept" if resumable
            else "no checkpoint had been saved, so it starts again")
    part = f"; the part written so far is kept as {kept.name}" if kept is not None else ""
    return (f"the disk is full: the worker could not write ({cause}); free space in {folder} "
            f"and rerun the same command: {then}{part}")


def _describe_exit(rc: int, timed_out: bool, timeout, tail: str = "") -> str:
    if timed_out:
        return f"timed out after {timeout:g} s (worker killed)"
    if rc == 3:
        return "solver stopped: blow-up (non-finite values or instability), exit status 3"
    if rc == 2:
        return "bad case, exit status 2"
    if rc < 0:
        try:
            name = signal.Signals(-rc).name
        except ValueError:
            name = f"signal {-rc}"
        return f"worker killed by {name}"
    cause = _cause(tail)
    return f"worker crashed, exit status {rc}" + (f": {cause}" if cause else "")


def tidy(path: Path, key: str, completed: bool):
    """After the worker exited, with the target's lock held: remove what it cannot have finished.
    Always: the unstamped ``.partial.h5`` and its ``.tmp`` (a killed or timed-out worker's; a
    resume starts from the checkpoint's copy, never from them), a ``.partial.incomplete.h5`` is
    given the target's name (``.incomplete.h5``), and checkpoint files that the manifest does not
    name (a save cut short by a full disk: ``.ckpt.N.h5.part``, ``.ckpt.N.state.npz``; all of them
    when no manifest is usable). On a completed run also the ``.incomplete.h5`` of an earlier
    failed one. Errors (a read-only folder) are ignored: this only tidies."""
    work = path.with_name(path.stem + ".partial.h5")   # worker.partial_path (not imported: the worker runs as -m)
    try:
        for q in (tmp_path(work), work):
            if os.path.lexists(q):
                os.unlink(q)
        if os.path.lexists(incomplete_path(work)):
            os.replace(incomplete_path(work), incomplete_path(path))
        if completed and os.path.lexists(incomplete_path(path)):
            os.unlink(incomplete_path(path))
        ck = Checkpoints(path.with_suffix(".ckpt"), key=key)
        m = ck.meta()
        keep = {ck.path.name, ck._h5(m["generation"]).name, ck._state_file(m["generation"]).name} if m else set()
        for q in ck.files():
            if q.name not in keep:
                q.unlink(missing_ok=True)
    except OSError:
        pass


def worker_env(threads: int | None = None) -> dict:
    """Environment of a worker process; ``threads`` caps its solver threads.

    With ``-j N`` on C cores each worker gets C // N threads (numba's
    NUMBA_NUM_THREADS for DEM, GRANBENCH_MPM_THREADS for Taichi), so N parallel
    runs do not oversubscribe the cores: an OpenMP barrier waiting on a
    descheduled thread slows a DEM step many times over. A value the user set
    in the environment is kept. Threads do not enter the target key: the DEM
    result is bitwise the same for any thread count; each file records the
    threads it used.
    """
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    if threads:
        env.setdefault("NUMBA_NUM_THREADS", str(threads))
        env.setdefault("GRANBENCH_MPM_THREADS", str(threads))
    return env


def run_target(target: Target, *, force: bool = False, timeout: float | None = None, on_line=None,
               checkpoint_interval: float | None = None, expected_key: str | None = None,
               threads: int | None = None, control: RunControl | None = None) -> dict:
    """Run one target in a worker process unless it is up to date.

    Returns a record {target, status, why, path, seconds[, log_tail, exit_status]}, status one of
    skipped | done | failed | locked | interrupted. ``on_line(target, line)`` receives the worker's
    output lines (progress). ``expected_key`` (dask path) refuses to run if this machine computes
    another key. ``checkpoint_interval``: wall seconds between checkpoints (default
    $GRANBENCH_CHECKPOINT_INTERVAL_S or 300). ``control``: the :class:`RunControl` of the
    run this target belongs to (the pool passes its own; default: one of this call only).
    """
    control = control or RunControl()
    key = target.key
    path = target.path_for(key)
    rec = {"target": target.name, "key": key, "path": str(path), "seconds": 0.0}
    if expected_key and expected_key != key:
        return {**rec, "status": "failed", "exit_status": None,
                "why": f"this machine computes key {key}, the runner {expected_key}: its source or case "
                       "files differ from the runner's"}
    bad = target.unsafe_files(key)   # the output rule (cases.outputs): symlinks, FIFOs, device nodes
    if bad:
        return {**rec, "status": "failed", "exit_status": None, "refused": True,
                "why": describe_unsafe(bad) + " (no failure record written)"}
    state, why = target.state()
    if state == "done" and not force:
        return {**rec, "status": "skipped", "why": why}
    if control.cancelled:
        return {**rec, "status": "interrupted", "why": "not started (interrupted)"}
    t0 = time.time()
    fail_path = path.with_suffix(".failed.json")
    cmd: list = []
    log: list = []   # _run appends its _Log, for the tail when the runner's own writes fail
    try:
        return _run(target, key, path, rec, why, t0, force=force, timeout=timeout, on_line=on_line,
                    checkpoint_interval=checkpoint_interval, threads=threads, control=control, cmd=cmd,
                    logs=log)
    except OSError as e:
        # the runner's own writes failed (disk full, permissions): record it, never crash the run
        error = f"the runner could not write the target's files: {_oserror(e)}"
        tail = log[0].tail if log else ""
        fail = {"target": target.name, "spec": target.spec, "solver": target.solver,
                "overrides": list(target.overrides), "key": key, "status": "failed", "exit_status": None,
                "timed_out": False, "error": error, "seconds": time.time() - t0, "host": os.uname().nodename,
                "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "log": str(path.with_suffix(".log")),
                "log_tail": tail, "checkpoint": None, "command": cmd}
        return _recorded_failure({**rec, "status": "failed", "why": error, "exit_status": None,
                                  "log_tail": tail, "seconds": time.time() - t0}, fail_path, fail)


def _run(target: Target, key: str, path: Path, rec: dict, why: str, t0: float, *, force, timeout, on_line,
         checkpoint_interval, threads, control: RunControl, cmd: list, logs: list) -> dict:
    """run_target past its checks: lock, worker process, log, failure record (OSError propagates)."""
    fail_path, log_path = path.with_suffix(".failed.json"), path.with_suffix(".log")
    ck_path = path.with_suffix(".ckpt")
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        ident = json.dumps({"spec": target.spec, "solver": target.solver, "overrides": list(target.overrides)})
        lock = Lock(path.with_suffix(".lock"), ident).__enter__()
    except Locked as e:
        return {**rec, "status": "locked", "why": str(e)}
    timed_out = threading.Event()
    try:
        st2, why2 = target.state()  # another runner may have finished it while we waited
        if st2 == "done" and not force:
            return {**rec, "status": "skipped", "why": why2}
        if force:
            Checkpoints(ck_path).remove()
        # a runner killed from outside (timeout -s KILL, a CI job's limit) tidied nothing: its worker
        # died by PDEATHSIG, leaving .partial.h5.tmp; with the lock ours, no worker writes them now
        tidy(path, key, completed=False)
        fail_path.unlink(missing_ok=True)
        cmd += [sys.executable, "-u", "-m", "granbench.cases.runner.worker", "--case", target.spec, "--solver", target.solver,
                "--case-json", "-", "--solver-hash", target.case_hash,
                "--out", str(path), "--key", key, "--checkpoint", str(ck_path),
                "--checkpoint-interval", str(checkpoint_interval or DEFAULT_CHECKPOINT_INTERVAL_S),
                "--stamp-json", json.dumps(target.stamp())]
        for o in target.overrides:
            cmd += ["--set", o]
        env = worker_env(threads)
        header = (f"# {target.name}  key {key}  started {time.strftime('%Y-%m-%dT%H:%M:%S%z')}  "
                  "(python -m granbench.cases.runner.worker …)\n")
        check_output(log_path)        # the output rule, before the rotation (so the new log follows at once)
        rotate_logs(log_path)
        log = _Log(log_path, header, checked=True)
        logs.append(log)
        try:
            proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                    text=True, env=env, cwd=ROOT, start_new_session=True)
        except BaseException:
            log.close()
            raise
        control.add(proc, target.name)
        try:
            try:  # the case the runner validated and keyed, as canonical JSON
                proc.stdin.write(target.case.to_json())
                proc.stdin.close()
            except OSError:  # the worker died before reading it: its exit status tells why
                pass
            timer = None
            if timeout:
                def _kill():   # the worker's whole process group (start_new_session): nothing of
                    timed_out.set()   # it outlives the kill and writes after tidy()
                    try:
                        os.killpg(proc.pid, signal.SIGKILL)
                    except OSError:
                        proc.kill()
                timer = threading.Timer(timeout, _kill)
                timer.daemon = True
                timer.start()
            try:
                for line in proc.stdout:
                    log.write(line)
                    if on_line:
                        on_line(target, line.rstrip("\n"))
                rc = proc.wait()
            except KeyboardInterrupt:
                control.cancel()
                proc.terminate()
                try:
                    proc.wait(10)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
                control.stopped[path] = {**rec, "status": "interrupted", "exit_status": proc.returncode,
                                         "seconds": time.time() - t0,
                                         "why": _stopped_why(path, key, ck_path, control.reason)}
                raise
            finally:
                if timer:
                    timer.cancel()
        finally:
            control.discard(proc)
            try:
                log.close()
            finally:   # tidied even when closing the log fails (disk full)
                if proc.poll() is not None:   # never under a live worker
                    tidy(path, key, completed=proc.returncode == 0 and path.exists())
    finally:
        lock.__exit__(None, None, None)
    seconds = time.time() - t0
    rec["seconds"] = seconds
    log_note = f" (the log is incomplete: {_oserror(log.error)})" if log.error else ""
    if rc == 0 and path.exists():
        return {**rec, "status": "done", "why": why + log_note}
    if control.cancelled and not timed_out.is_set():
        return {**rec, "status": "interrupted", "exit_status": rc,
                "why": _stopped_why(path, key, ck_path, control.reason)}
    error = _describe_exit(rc, timed_out.is_set(), timeout, log.tail)
    cause = "" if timed_out.is_set() or control.cancelled else disk_full_cause(rc, log.tail, log.error)
    disk_full = bool(cause)
    if disk_full:
        kept = incomplete_path(path)
        error = _disk_full_why(cause, path.parent, Checkpoints(ck_path, key=key).exists(),
                               kept if kept.exists() else None)
        if rc < 0:   # the worker then died of a signal (h5py after a failed write)
            error += f" (the worker was then {_describe_exit(rc, False, timeout)[7:]})"
    if rc == 0:
        error = "worker exited 0 but wrote no result"
    error += log_note
    tail = log.tail
    fail = {"target": target.name, "spec": target.spec, "solver": target.solver,
            "overrides": list(target.overrides), "key": key, "status": "failed", "exit_status": rc,
            "timed_out": timed_out.is_set(), "error": error, "seconds": seconds, "host": os.uname().nodename,
            "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "log": str(log_path), "log_tail": tail,
            "checkpoint": str(ck_path) if Checkpoints(ck_path, key=key).exists() else None,
            "command": cmd}
    out = {**rec, "status": "failed", "why": error, "exit_status": rc, "log_tail": tail, "log": str(log_path)}
    if disk_full:
        out["disk_full"] = fail["disk_full"] = True   # the CLI names the log instead of quoting its traceback
    return _recorded_failure(out, fail_path, fail)


def _recorded_failure(out: dict, fail_path: Path, fail: dict) -> dict:
    """Write the failure record ``fail`` at ``fail_path`` and return the run record ``out``
    naming it; a record that cannot be written (disk full) is said in ``out['why']``."""
    try:
        write_record(fail_path, fail)
        out["record"] = str(fail_path)
    except OSError as e:
        out["why"] += f"; the failure record could not be written either ({_oserror(e)})"
    return out
