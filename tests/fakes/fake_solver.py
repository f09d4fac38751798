"""A fake solver for the runner tests: a toy, deterministic 'simulation' that
writes a valid result file through :class:`cases.results.ResultWriter` in well
under a second, and implements the checkpoint protocol of :mod:`cases.runner`.

Select it with ``GRANBENCH_SOLVER_MODULE_DEM=tests.fakes.fake_solver`` (or
``_MPM``). Its source (every .py of tests/fakes/) counts in the target key like
a real solver's package does, so editing it stales its targets.

The toy: N point masses start at rest in the sample box and slide down the
chute (a = g sin θ − μ_b g cos θ, floored at 0) with a small random lateral
jiggle drawn from a seeded generator each step (so the RNG state matters for
resume equality); a damped penalty spring (damping ratio = contact.damping_ratio)
pushes them back from the retaining wall. The retaining-wall force therefore has
an impact peak and a static plateau, both depending on the case.

Misbehaviour, for failure tests — ``$GRANBENCH_FAKE_MODE``: comma-separated
``MODE`` or ``MODE@block.key=value`` (only runs whose case has that value):

    crash   raise RuntimeError half-way (worker exit 1, traceback in the log)
    segv    SIGSEGV itself half-way (worker killed by a signal)
    hang    sleep forever half-way (needs the runner's --timeout)
    nan     raise FakeBlowUp half-way (worker exit 3, "blow-up")

``$GRANBENCH_FAKE_CKPT_STYLE=file``: checkpoint through a state file the solver
writes itself (``maybe_save(writer, lambda path: …)``) instead of a state dict.
``$GRANBENCH_FAKE_STEP_S``: wall seconds slept per step (default 0), to make a
run slow enough to interrupt. ``$GRANBENCH_FAKE_DT`` (default 2e-3 s) and
``$GRANBENCH_FAKE_N`` (default 32) set the step and the number of points.
"""

from __future__ import annotations

import json
import math
import os
import signal
import time

import numpy as np

from cases.derived import G
from cases.results import OutputSchedule, ResultWriter
from cases.worker import Checkpoints

VERSION = "fake-1"


class FakeBlowUp(RuntimeError):
    """The fake's stand-in for a NaN / instability stop (worker exit 3)."""


def _lookup(case, dotted: str):
    node = case
    for part in dotted.split("."):
        node = getattr(node, part)
    return node


def _mode(case) -> str:
    for item in filter(None, (s.strip() for s in os.environ.get("GRANBENCH_FAKE_MODE", "").split(","))):
        mode, _, cond = item.partition("@")
        if not cond:
            return mode
        key, _, want = cond.partition("=")
        have = _lookup(case, key.strip())
        try:
            hit = float(have) == float(want)
        except (TypeError, ValueError):
            hit = str(have) == want.strip()
        if hit:
            return mode
    return ""


class _Toy:
    def __init__(self, case, n: int, dt: float):
        g, m = case.geometry, case.material
        self.dt, self.n = dt, n
        rng = np.random.default_rng(case.run.seed)
        self.rng = rng
        lo = np.array([0.0, -g.chute_width_m / 2, 0.0])
        hi = np.array([g.gate_x_m, g.chute_width_m / 2, g.sample_height_m])
        self.x = lo + (hi - lo) * rng.random((n, 3))
        self.v = np.zeros((n, 3))
        self.mass = np.full(n, m.bulk_density_kg_m3 * g.sample_volume_m3 / n)
        th = g.inclination_rad
        self.acc = max(G * math.sin(th) - m.friction_base * G * math.cos(th), 0.0)
        self.normal_g = G * math.cos(th)
        self.wall_x = g.wall_x_m if g.retaining_wall else math.inf
        self.width = g.chute_width_m
        mref = float(self.mass[0])
        self.k = mref * (0.2 / dt) ** 2                       # ω dt = 0.2: stable
        self.c = 2.0 * case.contact.damping_ratio * math.sqrt(mref * self.k)
        self.step = 0
        self.impulse = np.zeros(3)                             # on the retaining wall, this interval
        self.acc_time = 0.0

    def advance(self):
        pen = np.maximum(self.x[:, 0] - self.wall_x, 0.0)
        touching = pen > 0
        f_wall = np.where(touching, self.k * pen + self.c * np.maximum(self.v[:, 0], 0.0), 0.0)
        ax = self.acc - f_wall / self.mass
        self.v[:, 0] += ax * self.dt
        self.v[:, 1] += 1e-3 * self.rng.standard_normal(self.n)
        self.x += self.v * self.dt
        out = np.abs(self.x[:, 1]) > self.width / 2
        self.v[out, 1] *= -1.0
        self.x[:, 1] = np.clip(self.x[:, 1], -self.width / 2, self.width / 2)
        self.impulse += np.array([f_wall.sum(), 0.0, 0.0]) * self.dt
        self.acc_time += self.dt
        self.step += 1

    def row(self) -> dict:
        f = self.impulse / self.acc_time if self.acc_time > 0 else np.zeros(3)
        self.impulse[:] = 0.0
        self.acc_time = 0.0
        zero = np.zeros(3)
        return dict(time_s=self.step * self.dt,
                    kinetic_energy_J=0.5 * float((self.mass[:, None] * self.v ** 2).sum()),
                    front_x_m=float(self.x[:, 0].max()), mass_lost_kg=0.0,
                    force_base_N=np.array([0.0, 0.0, -self.normal_g * self.mass.sum()]),
                    force_lateral_left_N=zero, force_lateral_right_N=zero, force_retaining_N=f)

    def snapshot(self) -> dict:
        return dict(position_m=self.x, velocity_m_s=self.v, mass_kg=self.mass,
                    volume_m3=self.mass / 2650.0, id=np.arange(self.n))

    # the two methods the checkpoint protocol asks of a solver
    def save_state(self) -> dict:
        return {"x": self.x.copy(), "v": self.v.copy(), "rng": self.rng.bit_generator.state,
                "step": self.step, "impulse": self.impulse.copy(), "acc_time": self.acc_time}

    def load_state(self, s: dict):
        self.x, self.v = s["x"].copy(), s["v"].copy()
        self.rng.bit_generator.state = s["rng"]
        self.step, self.impulse, self.acc_time = s["step"], s["impulse"].copy(), s["acc_time"]

    # the file style (like dem/mpm's save_state(sim, path, extra)): the solver writes its own .npz
    def save_file(self, path, schedule_state):
        s = self.save_state()
        np.savez(path, x=s["x"], v=s["v"], impulse=s["impulse"],
                 scalars=json.dumps({"rng": s["rng"], "step": s["step"], "acc_time": s["acc_time"],
                                     "schedule": schedule_state}))

    def load_file(self, path) -> dict:
        with np.load(path, allow_pickle=False) as z:
            sc = json.loads(str(z["scalars"]))
            self.load_state({"x": z["x"], "v": z["v"], "impulse": z["impulse"], "rng": sc["rng"],
                             "step": sc["step"], "acc_time": sc["acc_time"]})
        return sc["schedule"]


def run(case, out_path, progress=None, checkpoint_path=None, checkpoint_interval_s=None, resume=False):
    solver = os.environ.get("GRANBENCH_WORKER_SOLVER", "dem")
    print(f"fake pid {os.getpid()}", flush=True)
    dt = float(os.environ.get("GRANBENCH_FAKE_DT", 2e-3))
    n = int(os.environ.get("GRANBENCH_FAKE_N", 32))
    step_s = float(os.environ.get("GRANBENCH_FAKE_STEP_S", 0))
    mode = _mode(case)
    toy = _Toy(case, n, dt)
    end = case.run.end_time_s
    nsteps = int(round(end / dt))
    sched = OutputSchedule(case.output.timeseries_interval_s, case.output.snapshot_interval_s, end)
    ck = Checkpoints(checkpoint_path, checkpoint_interval_s) if checkpoint_path else None
    resumed = ck.resume(out_path) if (ck is not None and resume) else None
    file_style = os.environ.get("GRANBENCH_FAKE_CKPT_STYLE") == "file"
    if resumed:
        state, w = resumed
        if file_style:
            sched.restore(toy.load_file(state))
        else:
            toy.load_state(state["toy"])
            sched.restore(state["schedule"])
    else:
        w = ResultWriter(out_path, case=case, solver=solver, solver_version=VERSION,
                         numerics={"dt": dt, "n": n}, dt=dt, dt_reason="fake: fixed",
                         channel_width_m=case.geometry.chute_width_m)
        row, snap = sched.due(0.0)
        w.append_timeseries(**toy.row())
        w.write_snapshot(0.0, **toy.snapshot())
    t_start = time.time()
    steps0 = toy.step
    with w:
        while toy.step < nsteps:
            if toy.step == nsteps // 2 and mode:
                if mode == "crash":
                    raise RuntimeError("fake crash requested by GRANBENCH_FAKE_MODE")
                if mode == "segv":
                    os.kill(os.getpid(), signal.SIGSEGV)
                if mode == "hang":
                    time.sleep(1e6)
                if mode == "nan":
                    raise FakeBlowUp(f"non-finite velocity at step {toy.step} (requested)")
            toy.advance()
            t = toy.step * dt
            row, snap = sched.due(t)
            if row:
                w.append_timeseries(**toy.row())
            if snap:
                w.write_snapshot(t, **toy.snapshot())
            w.set_steps(toy.step)
            if progress:
                progress(t, end, toy.step, (toy.step - steps0) / max(time.time() - t_start, 1e-9))
            if ck is not None and file_style:
                ck.maybe_save(w, lambda path: toy.save_file(path, sched.state()), t)
            elif ck is not None:
                ck.maybe_save(w, lambda: {"toy": toy.save_state(), "schedule": sched.state()}, t)
            if step_s:
                time.sleep(step_s)
        return w.close(completed=True, steps=toy.step)
