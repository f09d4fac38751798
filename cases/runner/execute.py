"""Running one target: the worker subprocess, its timeout, its log and failure record.

Each run executes in its own worker process (``python -m cases.runner.worker``,
which runs the solver through :mod:`cases.driver`), so numba's and Taichi's
process state never mix. The target's lock (:mod:`cases.runner.locks`) is held
while it runs; the worker's output goes to ``<target>.log`` and to ``on_line``
(progress); a failure leaves ``<target>.failed.json`` (exit status, error, log
tail). Checkpoints are :class:`cases.checkpoint.Checkpoints` at ``<target>.ckpt``
(JSON manifest + ``.ckpt.<gen>.state.npz`` + ``.ckpt.<gen>.h5``), written and
resumed by the worker; ``--force`` removes them first.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from ..checkpoint import Checkpoints
from .locks import Lock, Locked
from .sources import ROOT
from .targets import Target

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


def _tail(path: Path, n: int = 40) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return ""


def _describe_exit(rc: int, timed_out: bool, timeout) -> str:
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
    return f"worker crashed, exit status {rc}"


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
    state, why = target.state()
    if state == "done" and not force:
        return {**rec, "status": "skipped", "why": why}
    if control.cancelled:
        return {**rec, "status": "interrupted", "why": "not started (interrupted)"}
    t0 = time.time()
    fail_path, log_path = path.with_suffix(".failed.json"), path.with_suffix(".log")
    ck_path = path.with_suffix(".ckpt")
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
        fail_path.unlink(missing_ok=True)
        cmd = [sys.executable, "-u", "-m", "cases.runner.worker", "--case", target.spec, "--solver", target.solver,
               "--out", str(path), "--key", key, "--checkpoint", str(ck_path),
               "--checkpoint-interval", str(checkpoint_interval or DEFAULT_CHECKPOINT_INTERVAL_S),
               "--stamp-json", json.dumps(target.stamp())]
        for o in target.overrides:
            cmd += ["--set", o]
        env = worker_env(threads)
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(log_path, "w") as log:
            log.write(f"# {target.name}  key {key}  (python -m cases.runner.worker …)\n")
            log.flush()
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                                    cwd=ROOT, start_new_session=True)
            control.add(proc, target.name)
            timer = None
            if timeout:
                def _kill():
                    timed_out.set()
                    proc.kill()
                timer = threading.Timer(timeout, _kill)
                timer.daemon = True
                timer.start()
            try:
                for line in proc.stdout:
                    log.write(line)
                    log.flush()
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
                raise
            finally:
                if timer:
                    timer.cancel()
                control.discard(proc)
    finally:
        lock.__exit__(None, None, None)
    seconds = time.time() - t0
    rec["seconds"] = seconds
    if rc == 0 and path.exists():
        return {**rec, "status": "done", "why": why}
    if control.cancelled and not timed_out.is_set():
        return {**rec, "status": "interrupted", "why": "stopped by Ctrl-C"
                + ("; its checkpoint will be resumed" if Checkpoints(ck_path, key=key).exists() else ""),
                "exit_status": rc}
    error = _describe_exit(rc, timed_out.is_set(), timeout)
    if rc == 0:
        error = "worker exited 0 but wrote no result"
    tail = _tail(log_path)
    fail = {"target": target.name, "spec": target.spec, "solver": target.solver,
            "overrides": list(target.overrides), "key": key, "status": "failed", "exit_status": rc,
            "timed_out": timed_out.is_set(), "error": error, "seconds": seconds, "host": os.uname().nodename,
            "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "log": str(log_path), "log_tail": tail,
            "checkpoint": str(ck_path) if Checkpoints(ck_path, key=key).exists() else None,
            "command": cmd}
    fail_path.write_text(json.dumps(fail, indent=2))
    return {**rec, "status": "failed", "why": error, "record": str(fail_path), "exit_status": rc,
            "log_tail": tail}
