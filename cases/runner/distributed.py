"""Hand runner targets to a dask.distributed cluster (``--scheduler ADDRESS``).

Each target becomes one dask task that calls :func:`cases.runner.run_target` on
a dask worker: that takes the target's lock, runs the same worker subprocess
(``python -m granbench.cases.runner.worker``) as a local run and writes the same failure record,
so results land atomically (the writer's ``.tmp`` → rename, then the worker's
stamped ``.partial.h5`` → final rename) and a target is never written twice.

Requirements on the cluster: every dask worker sees the same results folder
(a shared filesystem) and the same granbench source — the task carries the key
the client computed and is refused (a failed record naming both keys) if the
dask worker computes another one. The results folder travels as an absolute
path. Of the client's environment only :data:`FORWARD` (the checkpoint interval)
travels with a task; test seams (``$GRANBENCH_SOLVER_MODULE_*``, the fake
solver's ``$GRANBENCH_FAKE_*``) and anything else only when the client names
them in ``$GRANBENCH_DASK_FORWARD_ENV`` (comma-separated names or ``fnmatch``
patterns of ``GRANBENCH_*`` variables). A dask worker applies forwarded
variables to its process environment (the key it computes depends on them) and
removes them again when no task carrying them runs; it never removes its own.

Security model: dask pickles tasks and results and, over ``tcp://``, neither
authenticates nor encrypts; whoever can reach the scheduler can run code on
the workers and the client unpickles what comes back. Use ``--scheduler`` only
with a trusted cluster on a trusted network, or a ``tls://`` address with
dask's TLS certificates configured (``distributed.comm.tls.*``,
``distributed.comm.require-encryption``). The runner warns when a ``tcp://``
scheduler is not on this machine.

Progress: the task forwards the worker's progress lines to the client through
dask's event log (topic ``granbench-progress``), at most one a second per task.
Ctrl-C cancels the tasks not yet started; a task already running on a dask
worker runs to its end (its result is kept, it holds the lock meanwhile).
"""

from __future__ import annotations

import fnmatch
import os
import threading
import time
from pathlib import Path
from urllib.parse import urlparse

from .execute import run_target
from .records import Interrupted, report
from .targets import Target

TOPIC = "granbench-progress"


FORWARD = ("GRANBENCH_CHECKPOINT_INTERVAL_S",)   # what always travels with a task (no code is named by it)
OPT_IN = "GRANBENCH_DASK_FORWARD_ENV"               # the client's explicit list of further variables to forward


def _env() -> dict:
    """The client's variables that travel with a task: :data:`FORWARD` and the ``GRANBENCH_*``
    names or patterns listed in ``$GRANBENCH_DASK_FORWARD_ENV`` (never the results folder,
    which is explicit, nor the opt-in list itself)."""
    pats = [p.strip() for p in os.environ.get(OPT_IN, "").split(",") if p.strip()]
    out = {}
    for k, v in os.environ.items():
        if not k.startswith("GRANBENCH_") or k in ("GRANBENCH_RESULTS", OPT_IN):
            continue
        if k in FORWARD or any(fnmatch.fnmatchcase(k, p) for p in pats):
            out[k] = v
    return out


_ENV_LOCK = threading.Lock()
_APPLIED: dict = {}      # variable → (value, tasks running with it, the worker's own value before)


def payload(target, *, force=False, timeout=None, checkpoint_interval=None) -> dict:
    """A plain dict describing one task (what is sent to the cluster)."""
    return {"spec": target.spec, "solver": target.solver, "overrides": list(target.overrides),
            "results_dir": str(Path(target.results_dir).resolve()), "key": target.key, "name": target.name,
            "force": force, "timeout": timeout, "checkpoint_interval": checkpoint_interval,
            "env": _env()}


def _apply(env: dict):
    with _ENV_LOCK:
        for k, v in env.items():
            val, n, before = _APPLIED.get(k, (None, 0, os.environ.get(k)))
            _APPLIED[k] = (v, n + 1, before)
            os.environ[k] = v


def _unapply(env: dict):
    with _ENV_LOCK:
        for k in env:
            val, n, before = _APPLIED.get(k, (None, 1, None))
            if n > 1:
                _APPLIED[k] = (val, n - 1, before)
                continue
            _APPLIED.pop(k, None)
            if before is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = before


def execute(task: dict) -> dict:
    """Run one task on a dask worker (also callable locally); returns the runner's record.
    The variables the task forwards are set for its duration (see the module docstring)."""
    env = dict(task.get("env") or {})
    _apply(env)
    try:
        return _execute(task)
    finally:
        _unapply(env)


def _execute(task: dict) -> dict:
    try:
        from distributed import get_worker
        worker = get_worker()
    except (ImportError, ValueError):
        worker = None
    last = [0.0]

    def on_line(t, line):
        if worker is None or not line.startswith("progress "):
            return
        now = time.time()
        if now - last[0] >= 1.0:
            last[0] = now
            try:
                worker.log_event(TOPIC, {"name": task["name"], "line": line})
            except Exception:  # noqa: BLE001 — progress is best effort
                pass

    t = Target(task["spec"], task["solver"], tuple(task["overrides"]), results_dir=Path(task["results_dir"]))
    rec = run_target(t, force=task["force"], timeout=task["timeout"], on_line=on_line,
                     checkpoint_interval=task["checkpoint_interval"], expected_key=task["key"])
    rec["host"] = os.uname().nodename
    return rec


CONNECT_TIMEOUT_S = 30.0   # dask's Client retries a refused address until then


class SchedulerUnreachable(RuntimeError):
    """No dask scheduler at the ``--scheduler`` address: nothing was handed over (the CLI exits 2)."""


def insecure(scheduler: str) -> str | None:
    """A warning when ``scheduler`` is a plain ``tcp://`` address off this machine (see the docstring)."""
    u = urlparse(scheduler if "://" in scheduler else f"tcp://{scheduler}")
    if u.scheme != "tcp" or (u.hostname or "") in ("localhost", "127.0.0.1", "::1"):
        return None
    return (f"warning: {scheduler} is plain tcp://: dask neither authenticates nor encrypts it, and runs "
            "what it unpickles; use it only on a trusted network, or a tls:// scheduler (README: "
            "security model of --scheduler)")


def run_on_cluster(targets, scheduler: str, *, force=False, timeout=None, progress=None,
                   checkpoint_interval=None) -> list[dict]:
    """Run targets on the dask cluster at ``scheduler``; one record per target, in order."""
    try:
        from distributed import Client, as_completed
    except ImportError as e:  # pragma: no cover - the dist extra is missing
        raise RuntimeError("--scheduler needs dask.distributed: pip install 'granbench[dist]'") from e

    targets = list(targets)
    recs: list = [None] * len(targets)
    todo = []
    for i, t in enumerate(targets):
        state, why = t.state()
        if state == "done" and not force:
            recs[i] = {"target": t.name, "key": t.key, "status": "skipped", "why": why, "path": str(t.path),
                       "seconds": 0.0}
            if progress:
                report(progress, recs[i])
        else:
            todo.append((i, t, state, why))
    if not todo:
        return recs
    warn = insecure(scheduler)
    if warn and progress is not None:
        progress.log(warn, important=True)
    if progress is not None:
        progress.log(f"connecting to {scheduler} (gives up after {CONNECT_TIMEOUT_S:.0f} s)")
    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as e:   # refused, unresolvable, or no answer in time
        raise SchedulerUnreachable(
            f"--scheduler {scheduler}: no dask scheduler answered within {CONNECT_TIMEOUT_S:.0f} s "
            f"({type(e).__name__}: {str(e).splitlines()[0] if str(e) else 'no detail'}); nothing was run. "
            "Start one (dask scheduler) and its workers, or run without --scheduler on this machine") from None
    try:
        if progress is not None:
            def handler(event):
                msg = event[1] if isinstance(event, tuple) else event
                try:
                    progress.update(msg["name"], msg["line"])
                except (KeyError, TypeError):
                    pass
            try:
                client.subscribe_topic(TOPIC, handler)
            except Exception:  # noqa: BLE001 — an old distributed: no live progress
                pass
        futs = {}
        for i, t, state, why in todo:
            if progress:
                progress.start(t.name, f"{state} ({why}) → {scheduler}")
            f = client.submit(execute, payload(t, force=force, timeout=timeout,
                                               checkpoint_interval=checkpoint_interval),
                              pure=False, key=f"granbench-{t.key}-{t.solver}-{i}-{time.time_ns()}")
            futs[f] = i
        try:
            for f in as_completed(list(futs)):
                i = futs[f]
                t = targets[i]
                try:
                    rec = f.result()
                except Exception as e:  # noqa: BLE001 — the task itself failed (worker lost, …)
                    rec = {"target": t.name, "key": t.key, "status": "failed", "path": str(t.path),
                           "seconds": 0.0, "why": f"dask task failed: {type(e).__name__}: {e}", "exit_status": None}
                recs[i] = rec
                if progress:
                    report(progress, rec)
        except KeyboardInterrupt:
            client.cancel([f for f in futs if not f.done()])
            for i, t in enumerate(targets):
                if recs[i] is None:
                    recs[i] = {"target": t.name, "status": "interrupted", "path": "", "seconds": 0.0,
                               "why": "cancelled (interrupted): a task already running on a dask worker "
                                      "finishes there and keeps its result"}
                    if progress:
                        report(progress, recs[i])
            raise Interrupted(recs) from None
    finally:
        try:
            client.unsubscribe_topic(TOPIC)
        except Exception:  # noqa: BLE001
            pass
        client.close()
    return recs
