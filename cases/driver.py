"""The one simulation driver: the run semantics of every solver, written once.

A solver supplies a *model* (the protocol :class:`Model` below); :func:`run`
turns it into one result file. Run semantics, in order:

1. **Time step.** ``model.time_step`` is a :class:`TimeStep` (dt, the reason, the
   stability bound); the solver derives it from the physics and refuses a
   configured dt above the bound (it raises before the driver starts). It is
   logged and written into the result (``dt_s``, ``dt_reason``).
2. **Preparation** (phase ``"preparation"``): ``model.prepare(progress, resuming)``
   makes the sample (DEM: random placement + settling; MPM: geostatic stress or
   damped settling). With ``resuming`` true, a model may skip work whose result the
   checkpoint holds anyway (MPM skips the settling).
3. **Release at t = 0**: ``model.release()`` (gate removed, gravity tilted, or the
   initial velocity given).
4. **Result file**: a new :class:`cases.results.ResultWriter`, or — resuming — the
   writer reopened on the checkpoint's copy of the result, the model's state loaded
   from the checkpoint and the output schedule restored.
5. **t = 0 output** (new runs only): the row ``model.row(initial=True)`` holds the
   instantaneous forces of the released state; the t = 0 snapshot follows.
6. **Loop** (phase ``"run"``) while t < end (tolerance 1e-9 dt): advance to the next
   output time (:meth:`OutputSchedule.next_time`: the next row or snapshot time, or
   the end), run the model's health checks, then write a row when one is due (and at
   the end) and a snapshot when one is due. A row holds interval means: impulses
   over the interval divided by its length. Then record the step count, save a
   checkpoint when ``checkpoint_interval_s`` of wall time has passed, and report
   progress (at most every 0.5 s of wall time).
7. **Completion**: the model's final attributes are written and the file is closed
   as completed (renamed from ``.h5.tmp`` to its name). Any exception — a
   :class:`BlowUp` (NaN, overlap beyond the bound, speed limit, particles leaving)
   or anything else — closes it as incomplete (``….incomplete.h5``, ``completed =
   False``, the reason in ``failure``) with every row and snapshot written so far,
   and propagates.

The model protocol (duck-typed; ``tests/fakes/fake_solver.py`` is a minimal one):

``solver`` (str), ``version`` (str)
    the solver's registered name (cases/solvers.py) and source version.
``time_step`` (:class:`TimeStep`), ``dt`` (float, s)
    the step chosen and why; ``dt`` is the step in use now (adaptive solvers change it).
``time`` (float, s), ``steps`` (int)
    simulated time since release and steps taken since release.
``prepare(progress, resuming)``, ``release()``
    steps 2 and 3 above; ``progress(sim_t, end_t, steps, steps_per_s)`` may be called.
``setup()`` → :class:`Setup`
    what the writer records: numerics used, channel width, pressure-bin edges, extra.
``advance(t_target)``
    step until ``time`` ≥ ``t_target`` (to within the model's own rounding); may raise
    :class:`BlowUp`.
``check_health()``
    called after every advance; raises :class:`BlowUp`.
``row(initial=False)`` → dict, ``snapshot()`` → dict
    a time-series row (columns of :data:`cases.results.TIMESERIES`) and the point
    fields of a snapshot (:data:`cases.results.SNAPSHOT_FIELDS`).
``save_state(path)``, ``load_state(path)``
    the model's full state as a ``.npz`` (read with ``allow_pickle=False``, through
    :func:`cases.integrity.read_npz`). ``load_state`` checks every array's dtype, shape and
    index range and every scalar against the model as built for the case, and raises
    :class:`cases.checkpoint.CheckpointError` *before changing anything* when the file does not
    fit; the driver then discards the checkpoint and runs from t = 0 (it also compares the
    loaded ``time`` with the manifest's, and returns the model to its fresh state with a
    ``save_state``/``load_state`` round trip made before the attempt).
``check_state(path)`` → float (optional)
    the same checks without loading, callable before ``prepare``; returns the state's simulated
    time (s). A model whose ``prepare`` does less when ``resuming`` (MPM skips its settling)
    must have it: its checkpoint is checked before ``prepare`` and no fresh state is kept.
``cache_folder`` (optional attribute)
    set by the driver before ``prepare`` to ``<the result's folder>/.packings``
    (:data:`CACHE_FOLDER`), where a model may keep what it prepares and can reuse (DEM: settled
    packings, each with its own checksum and key); ``granbench clean`` removes it
    (:func:`remove_cache`).
``share_cores(slot)`` (optional)
    called between advances when the machine-wide run registry (:class:`cases.cores.RunSlot`)
    says the run's fair share of the cores may have changed (``slot.due()``): the model sets its
    thread count to ``slot``'s share (DEM: numba threads; results are bitwise the same for any count).
``final_attrs(loop_wall_s)`` → dict, ``summary()`` → str
    root attributes added at completion, and one closing log line.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from .checkpoint import CheckpointError, Checkpoints, ResumePlan
from .cores import RunSlot
from .results import ResultWriter

CACHE_FOLDER = ".packings"   # beside the results of one case: a model's reusable preparation


class BlowUp(RuntimeError):
    """A run stopped because its state became invalid (NaN, an overlap beyond the
    bound, a speed above the limit, ...). The worker exits with status 3."""


@dataclass(frozen=True)
class TimeStep:
    """dt (s), why it has that value, and the stability bound it respects (s)."""

    dt: float
    reason: str
    bound: float


@dataclass(frozen=True)
class Setup:
    """What the result file records about a model before its first row."""

    numerics: dict
    channel_width_m: float
    wall_pressure_edges_m: object = None
    extra: dict = field(default_factory=dict)


class OutputSchedule:
    """When to write: time-series rows every ``timeseries_interval_s`` and snapshots
    every ``snapshot_interval_s`` after release, both at t = 0 too (s).

    ``due(t)`` is asked after each advance with the current time t; it returns
    (row_due, snapshot_due) and moves past every output time ≤ t + tol
    (tol = 1e-9·interval, so that t = k·interval computed by repeated addition
    still counts). ``next_time()`` is where the next advance should stop.
    """

    def __init__(self, timeseries_interval_s: float, snapshot_interval_s: float, end_time_s: float):
        self.dt_ts, self.dt_snap, self.end = float(timeseries_interval_s), float(snapshot_interval_s), float(end_time_s)
        self.k_ts = 0    # index of the next row time (row k at k·dt_ts)
        self.k_snap = 0

    def due(self, t: float) -> tuple[bool, bool]:
        row = t >= self.k_ts * self.dt_ts - 1e-9 * self.dt_ts
        snap = t >= self.k_snap * self.dt_snap - 1e-9 * self.dt_snap
        while self.k_ts * self.dt_ts - 1e-9 * self.dt_ts <= t:
            self.k_ts += 1
        while self.k_snap * self.dt_snap - 1e-9 * self.dt_snap <= t:
            self.k_snap += 1
        return row, snap

    def next_time(self) -> float:
        """The next output time: the next row time, or the next snapshot time when it
        comes earlier by more than the tolerance, capped at the end time (s)."""
        t = self.k_ts * self.dt_ts
        ts = self.k_snap * self.dt_snap
        if ts < t - 1e-9 * self.dt_ts:
            t = ts
        return min(t, self.end)

    def state(self) -> dict:
        return {"k_ts": self.k_ts, "k_snap": self.k_snap}

    def restore(self, state: dict):
        self.k_ts, self.k_snap = int(state["k_ts"]), int(state["k_snap"])

    def at(self, t: float) -> dict:
        """The counters :meth:`due` leaves after output at every time up to ``t`` (s): the state a
        run that has reached ``t`` must have saved."""
        return {"k_ts": _next_k(t, self.dt_ts), "k_snap": _next_k(t, self.dt_snap)}

    def check(self, state, t: float, rows: int, snapshots: int) -> str | None:
        """Why the saved schedule ``state`` cannot continue a run at ``t`` (s) whose result holds
        ``rows`` rows and ``snapshots`` snapshots (None: it can): it must be {k_ts, k_snap} with
        integer values equal to :meth:`at` (t), the result must hold k_ts rows (k_ts + 1 at the end
        time: the last row is written off the interval) and k_snap snapshots."""
        if not isinstance(state, dict) or set(state) != {"k_ts", "k_snap"}:
            return "the driver state has no output schedule {k_ts, k_snap}"
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in state.values()):
            return f"the output schedule {state} does not hold integers"
        want = self.at(t)
        if state != want:
            return f"the output schedule {state} does not match t = {t!r} s (the case's schedule gives {want})"
        final = t >= self.end - 1e-9 * self.dt_ts
        if not (rows == want["k_ts"] or (final and rows == want["k_ts"] + 1)):
            return f"the result copy holds {rows} rows, the schedule at t = {t!r} s {want['k_ts']}"
        if snapshots != want["k_snap"]:
            return f"the result copy holds {snapshots} snapshots, the schedule at t = {t!r} s {want['k_snap']}"
        return None


def _next_k(t: float, dt: float) -> int:
    """The smallest k ≥ 0 with k·dt − 1e-9·dt > t (the same float test as :meth:`OutputSchedule.due`,
    which is monotone in k)."""
    k = max(0, int(math.floor(t / dt)) - 2)
    while k > 0 and (k - 1) * dt - 1e-9 * dt > t:
        k -= 1
    while k * dt - 1e-9 * dt <= t:
        k += 1
    return k


def cache_folder(result_folder) -> Path:
    """The preparation cache of the results in ``result_folder``: ``<result_folder>/.packings``."""
    return Path(result_folder) / CACHE_FOLDER


def remove_cache(result_folder) -> list[str]:
    """Remove the preparation cache of ``result_folder`` (what ``granbench clean`` calls): its regular
    files and then the folder; a symlink there is removed itself, never followed. Returns the names
    removed (``.packings/<file>``)."""
    d = cache_folder(result_folder)
    if d.is_symlink():
        d.unlink()
        return [d.name]
    if not d.is_dir():
        return []
    removed = []
    for q in sorted(d.iterdir()):
        if q.is_symlink() or q.is_file():
            q.unlink(missing_ok=True)
            removed.append(f"{d.name}/{q.name}")
    try:
        d.rmdir()
    except OSError:
        pass
    return removed


def _quiet(*_a, **_k):
    return None


def run_case(make_model, case, out_path, *, progress=None, log=None, checkpoint_path=None,
             checkpoint_interval_s=None, resume=False) -> Path:
    """``run(make_model(case, log), case, out_path, ...)`` with checkpoints at ``checkpoint_path``
    every ``checkpoint_interval_s`` wall seconds: what a solver's ``run`` convenience is (tests,
    scripts); the runner's worker builds its Checkpoints and calls :func:`run` itself."""
    ck = Checkpoints(checkpoint_path, checkpoint_interval_s) if checkpoint_path else None
    return run(make_model(case, log=log), case, out_path, progress=progress, log=log, checkpoints=ck, resume=resume)


def run(model, case, out_path, *, progress=None, log=None, checkpoints: Checkpoints | None = None,
        resume: bool = False) -> Path:
    """Run ``model`` (built for ``case``) and write its result file at ``out_path``.

    ``progress(sim_t, end_t, steps, steps_per_s, phase)`` (phase "preparation" or
    "run") is called at most every 0.5 s of wall time; ``log(str)`` receives the dt
    line and the closing summary; ``checkpoints`` saves restartable state every
    ``checkpoints.interval_s`` wall seconds and, with ``resume``, the run continues
    from the last usable one. Returns the path of the completed file; raises what the
    model raised (the file is then kept as ``….incomplete.h5``).
    """
    # every run holds a slot in the machine-wide registry of granbench runs (cases/cores.py); a model
    # with ``share_cores(slot)`` (DEM) follows its fair share of the cores as runs come and go
    with RunSlot(f"{case.label} {model.solver}") as slot:
        return _run(model, case, out_path, progress=progress, log=log, checkpoints=checkpoints, resume=resume,
                    slot=slot)


def _run(model, case, out_path, *, progress, log, checkpoints, resume, slot) -> Path:
    log = log or _quiet
    end = float(case.run.end_time_s)
    o = case.output
    ts = model.time_step
    log(f"dt = {ts.dt:.4g} s ({ts.reason}; stability bound {ts.bound:.4g} s)")
    sched = OutputSchedule(o.timeseries_interval_s, o.snapshot_interval_s, end)
    plan = None
    if checkpoints is not None and resume and checkpoints.exists():
        plan = _checked_plan(model, case, sched, checkpoints, log)
    if hasattr(model, "cache_folder"):
        model.cache_folder = cache_folder(Path(out_path).parent)
    share_cores = getattr(model, "share_cores", None)

    def retune():
        if share_cores is not None and slot.due():
            share_cores(slot)

    retune()

    def prep_progress(sim_t, end_t, steps, steps_per_s):
        retune()
        if progress is not None:
            progress(sim_t, end_t, steps, steps_per_s, "preparation")

    model.prepare(prep_progress, plan is not None)
    model.release()
    if plan is not None:
        plan = _load_checked(model, plan, checkpoints, log)
    got = plan
    if plan is not None:
        writer = checkpoints.reopen(out_path, plan)
        sched.restore(plan.driver["schedule"])
        log(f"resumed at t = {model.time:.6g} s (step {model.steps})")
    else:
        s = model.setup()
        writer = ResultWriter(out_path, case=case, solver=model.solver, solver_version=model.version,
                              numerics=s.numerics, dt=ts.dt, dt_reason=ts.reason,
                              channel_width_m=s.channel_width_m, wall_pressure_edges_m=s.wall_pressure_edges_m,
                              extra=s.extra)
    with writer as w:
        if got is None:
            sched.due(0.0)
            w.append_timeseries(**model.row(initial=True))
            w.write_snapshot(model.time, **model.snapshot())
        loop_t0 = t_last = time.perf_counter()
        s_last = model.steps
        while model.time < end - 1e-9 * model.dt:
            model.advance(sched.next_time())
            model.check_health()
            retune()
            row_due, snap_due = sched.due(model.time)
            if row_due or model.time >= end - 1e-9 * model.dt:
                w.append_timeseries(**model.row())
            if snap_due:
                w.write_snapshot(model.time, **model.snapshot())
            w.set_steps(model.steps)
            if checkpoints is not None:
                checkpoints.maybe_save(w, model.save_state, lambda: {"schedule": sched.state()}, model.time)
            now = time.perf_counter()
            if progress is not None and now - t_last > 0.5:
                progress(model.time, end, model.steps, (model.steps - s_last) / (now - t_last), "run")
                t_last, s_last = now, model.steps
        loop_wall = time.perf_counter() - loop_t0
        if progress is not None:  # the last report: the mean rate of the whole loop
            progress(model.time, end, model.steps, model.steps / max(loop_wall, 1e-9), "run")
        path = w.close(completed=True, steps=model.steps, attrs=model.final_attrs(loop_wall))
    log(model.summary())
    return Path(path)


def _checked_plan(model, case, sched: OutputSchedule, checkpoints: Checkpoints, log) -> ResumePlan | None:
    """The checkpoint to resume, checked before the model prepares anything (manifest, state file,
    result copy, schedule, and the model's own ``check_state`` where it has one); None, with the
    checkpoint discarded and a log line, when a check fails."""
    try:
        plan = checkpoints.check(case, model.solver)
        why = sched.check(plan.driver.get("schedule"), plan.sim_t, plan.rows, plan.snapshots)
        if why:
            raise CheckpointError(why)
        if plan.last_row_time > plan.sim_t:
            raise CheckpointError(f"the result copy has a row at t = {plan.last_row_time!r} s, after the "
                                  f"checkpoint's t = {plan.sim_t!r} s")
        check_state = getattr(model, "check_state", None)
        if check_state is not None:
            t = check_state(plan.state_file)
            if t != plan.sim_t:
                raise CheckpointError(f"the model state is at t = {t!r} s, the manifest at {plan.sim_t!r} s")
        return plan
    except CheckpointError as e:
        checkpoints.discard(str(e), log)
        return None


def _load_checked(model, plan: ResumePlan, checkpoints: Checkpoints, log) -> ResumePlan | None:
    """Load the checkpoint's state into the prepared and released model; None when it does not
    fit (the checkpoint discarded, the model back in its fresh state through a save/load round
    trip made first). A model with ``check_state`` was checked before its preparation (which it may
    have shortened for the resume), so a failure here is an error, not a restart."""
    fresh = None if hasattr(model, "check_state") else checkpoints.rollback_file()
    try:
        if fresh is not None:
            if os.path.lexists(fresh):
                fresh.unlink()
            model.save_state(str(fresh))
        try:
            model.load_state(plan.state_file)
            if model.time != plan.sim_t:
                raise CheckpointError(f"the model state is at t = {model.time!r} s, the manifest at {plan.sim_t!r} s")
            return plan
        except Exception as e:  # noqa: BLE001 — CheckpointError, or what a damaged state made load_state raise
            why = str(e) if isinstance(e, CheckpointError) else f"{type(e).__name__}: {e}"
            if fresh is None:
                checkpoints.discard(why, log)
                raise RuntimeError(f"the checkpoint passed its checks but did not load ({why}); it was "
                                   "discarded: the next run starts from t = 0") from None
            model.load_state(str(fresh))
            checkpoints.discard(why, log)
            return None
    finally:
        if fresh is not None:
            fresh.unlink(missing_ok=True)
