"""Hand runner targets to a dask.distributed cluster (``--scheduler ADDRESS``).

Each target becomes one dask task that calls :func:`cases.runner.run_target` on
a dask worker: that takes the target's lock, runs the same worker subprocess
(``python -m cases.runner.worker``) as a local run and writes the same failure record,
so results land atomically (the writer's ``.tmp`` → rename, then the worker's
stamped ``.partial.h5`` → final rename) and a target is never written twice.

Requirements on the cluster: every dask worker sees the same results folder
(a shared filesystem) and the same granbench source — the task carries the key
the client computed and is refused (a failed record naming both keys) if the
dask worker computes another one. The client's ``$GRANBENCH_*`` variables (the
solver-module seam, checkpoint interval, the fake solver's switches) travel with
the task; the results folder travels as an absolute path.

Progress: the task forwards the worker's progress lines to the client through
dask's event log (topic ``granbench-progress``), at most one a second per task.
Ctrl-C cancels the tasks not yet started; a task already running on a dask
worker runs to its end (its result is kept, it holds the lock meanwhile).
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

from .execute import run_target
from .records import Interrupted, report
from .targets import Target

TOPIC = "granbench-progress"


def _env() -> dict:
    """The GRANBENCH_* variables that travel with a task (all but the results folder, which is explicit)."""
    return {k: v for k, v in os.environ.items() if k.startswith("GRANBENCH_") and k != "GRANBENCH_RESULTS"}


_ENV_LOCK = threading.Lock()


def payload(target, *, force=False, timeout=None, checkpoint_interval=None) -> dict:
    """A plain dict describing one task (what is sent to the cluster)."""
    return {"spec": target.spec, "solver": target.solver, "overrides": list(target.overrides),
            "results_dir": str(Path(target.results_dir).resolve()), "key": target.key, "name": target.name,
            "force": force, "timeout": timeout, "checkpoint_interval": checkpoint_interval,
            "env": _env()}


def execute(task: dict) -> dict:
    """Run one task on a dask worker (also callable locally); returns the runner's record."""
    with _ENV_LOCK:  # the seam variables are process-wide; every task of one run carries the same
        for k in set(_env()) - set(task["env"]):
            os.environ.pop(k, None)
        os.environ.update(task["env"])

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
    client = Client(scheduler, timeout=30)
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
            recs = [r or {"target": t.name, "status": "interrupted", "why": "cancelled (interrupted)", "path": "",
                          "seconds": 0.0} for r, t in zip(recs, targets)]
            raise Interrupted(recs) from None
    finally:
        try:
            client.unsubscribe_topic(TOPIC)
        except Exception:  # noqa: BLE001
            pass
        client.close()
    return recs
