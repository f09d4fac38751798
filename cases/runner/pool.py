"""Running many targets: the local parallel pool, Ctrl-C and SIGTERM, the dask hand-off.

``run_targets(jobs=N)`` runs N targets at a time in threads, each thread driving
one worker process (:func:`cases.runner.execute.run_target`); each worker gets
``cores // N`` solver threads. Targets with equal result paths run once and share
the record. ``run_targets(scheduler=ADDR)`` hands the same task list to a
dask.distributed cluster (:mod:`cases.runner.distributed`). Ctrl-C (or SIGTERM
in the main thread) terminates the workers, keeps finished results and
checkpoints, releases the locks and raises :class:`Interrupted` carrying the
records; every target gets its line (``stop NAME: stopped while running (SIGTERM);
its checkpoint … is kept`` or ``not started``) and the summary counts them.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait

from .distributed import SchedulerUnreachable, run_on_cluster
from .execute import RunControl, run_target
from .progress import Progress
from .records import Interrupted, not_started, report


def run_targets(targets, *, jobs: int = 1, force: bool = False, timeout: float | None = None,
                quiet: bool = False, out=None, scheduler: str | None = None,
                checkpoint_interval: float | None = None, progress=None,
                max_memory_GB: float | None = None) -> list[dict]:
    """Run targets, ``jobs`` at a time (or on the dask cluster at ``scheduler``);
    one record per target, in order. Raises :class:`Interrupted` on Ctrl-C after
    stopping the workers (finished results and checkpoints are kept, locks released).

    Before any worker starts, every target is checked against the memory limit
    (:meth:`Target.check_memory`; ``max_memory_GB`` overrides the case key and the
    default): a run that cannot fit raises :class:`cases.loader.CaseError`, whatever
    command (run, report, sweep, baseline) asked for it."""
    all_targets = list(targets)
    for t in all_targets:
        t.check_memory(max_memory_GB)
    # targets with equal result paths (e.g. sweep points differing only in another solver's keys)
    # run once; the others share that record
    first: dict = {}
    dup_of: dict = {}
    for i, t in enumerate(all_targets):
        j = first.setdefault(t.path, i)
        if j != i:
            dup_of[i] = j
    targets = [t for i, t in enumerate(all_targets) if i not in dup_of]
    prog = progress or Progress(len(targets), stream=out or sys.stdout, quiet=quiet)
    for t in targets:  # say up front what is skipped and why
        state, why = t.state()
        if state == "done" and not force:
            prog.log(f"skip {t.name}: up to date ({why})")
    for i, j in dup_of.items():
        prog.log(f"same {all_targets[i].name}: equal key, shares the result of {all_targets[j].name}")

    def _expand(recs):
        by_idx = dict(zip([i for i in range(len(all_targets)) if i not in dup_of], recs))
        out = []
        for i, t in enumerate(all_targets):
            if i in dup_of:
                r = dict(by_idx[dup_of[i]])
                r["target"] = t.name
                r["shared_with"] = all_targets[dup_of[i]].name
                if r["status"] in ("done", "skipped"):
                    r["status"], r["why"] = "skipped", f"equal key: the result of {r['shared_with']}"
                out.append(r)
            else:
                out.append(by_idx[i])
        return out

    if scheduler:
        unreachable = False
        try:
            recs = run_on_cluster(targets, scheduler, force=force, timeout=timeout, progress=prog,
                                  checkpoint_interval=checkpoint_interval)
        except Interrupted as e:
            prog.log("interrupted: tasks not started were cancelled; running ones finish on the cluster",
                     important=True)
            raise Interrupted(_expand(e.records)) from None
        except SchedulerUnreachable:
            unreachable = True   # no summary ("N targets: nothing to do" read as if all were done)
            raise
        finally:
            if progress is None and not unreachable:
                prog.close()
        return _expand(recs)

    todo = sum(1 for t in targets if force or t.state()[0] != "done")
    parallel = min(jobs, todo)
    threads = max(1, (os.cpu_count() or 1) // parallel) if parallel > 1 else None

    control = RunControl()

    def one(t):
        state, why = t.state()
        if state != "done" or force:
            prog.start(t.name, f"{state} ({why})" if state != "done" else "forced")
        rec = run_target(t, force=force, timeout=timeout, checkpoint_interval=checkpoint_interval,
                         on_line=lambda tt, line: prog.update(tt.name, line), threads=threads, control=control)
        report(prog, rec)
        return rec

    recs: list = [None] * len(targets)
    old_term = _sigterm_as_interrupt(control)
    try:
        if jobs <= 1:
            for i, t in enumerate(targets):
                recs[i] = one(t)
        else:
            with ThreadPoolExecutor(max_workers=jobs) as ex:
                futs = {ex.submit(one, t): i for i, t in enumerate(targets)}
                try:
                    pending = set(futs)
                    while pending:
                        done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                        for f in done:
                            recs[futs[f]] = f.result()
                except KeyboardInterrupt:
                    control.terminate_all()
                    for f, i in futs.items():
                        f.cancel()
                    for f, i in futs.items():
                        if not f.cancelled():
                            try:
                                recs[i] = f.result()
                            except KeyboardInterrupt:
                                pass
                    raise
    except KeyboardInterrupt:
        control.terminate_all()
        for i, t in enumerate(targets):  # those whose thread did not report: stopped while running, or never started
            if recs[i] is None:
                recs[i] = control.stopped.get(t.path) or not_started(t)
                report(prog, recs[i])
        prog.log(f"interrupted ({control.reason}): finished results and checkpoints are kept, locks released",
                 important=True)
        if progress is None:
            prog.close()
        raise Interrupted(_expand(recs)) from None
    finally:
        _restore_sigterm(old_term)
    if progress is None:
        prog.close()
    return _expand(recs)


def _sigterm_as_interrupt(control=None):
    """In the main thread, SIGTERM (CI cancel, ``timeout``) stops a run like Ctrl-C does."""
    if threading.current_thread() is not threading.main_thread():
        return None

    def _raise(signum, frame):
        if control is not None:
            control.reason = "SIGTERM"
        raise KeyboardInterrupt

    try:
        return signal.signal(signal.SIGTERM, _raise)
    except (ValueError, OSError):
        return None


def _restore_sigterm(old):
    if old is not None:
        try:
            signal.signal(signal.SIGTERM, old)
        except (ValueError, OSError):
            pass
