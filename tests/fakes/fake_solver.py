"""A fake solver for the runner tests: a toy, deterministic 'simulation' that
runs through the one run driver (:mod:`cases.driver`, model protocol) and writes a
valid result file in well under a second.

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
    diskfull  raise OSError ENOSPC half-way, as a write to a full disk does (worker exit 1)

``$GRANBENCH_FAKE_STEP_S``: wall seconds slept per step (default 0), to make a
run slow enough to interrupt. ``$GRANBENCH_FAKE_DT`` (default 2e-3 s) and
``$GRANBENCH_FAKE_N`` (default 32) set the step and the number of points.
"""

from __future__ import annotations

import errno
import json
import math
import os
import signal
import time

import numpy as np

from granbench.cases.derived import G
from granbench.cases.driver import BlowUp, Setup, TimeStep

VERSION = "fake-1"


class FakeBlowUp(BlowUp):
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

    def save_file(self, path):
        np.savez(path, x=self.x, v=self.v, impulse=self.impulse,
                 scalars=json.dumps({"rng": self.rng.bit_generator.state, "step": self.step,
                                     "acc_time": self.acc_time}))

    def load_file(self, path):
        with np.load(path, allow_pickle=False) as z:
            sc = json.loads(str(z["scalars"]))
            self.x, self.v, self.impulse = z["x"].copy(), z["v"].copy(), z["impulse"].copy()
        self.rng.bit_generator.state = sc["rng"]
        self.step, self.acc_time = sc["step"], sc["acc_time"]


class FakeModel:
    """The toy as a model of the run driver (cases/driver.py)."""

    version = VERSION

    def __init__(self, case, log=None):
        self.solver = os.environ.get("GRANBENCH_WORKER_SOLVER", "dem")
        print(f"fake pid {os.getpid()}", flush=True)
        dt = float(os.environ.get("GRANBENCH_FAKE_DT", 2e-3))
        self.n = int(os.environ.get("GRANBENCH_FAKE_N", 32))
        self.step_s = float(os.environ.get("GRANBENCH_FAKE_STEP_S", 0))
        self.mode = _mode(case)
        self.case = case
        self.toy = _Toy(case, self.n, dt)
        self.nsteps = int(round(case.run.end_time_s / dt))
        self.time_step = TimeStep(dt, "fake: fixed", dt)

    dt = property(lambda self: self.toy.dt)
    time = property(lambda self: self.toy.step * self.toy.dt)
    steps = property(lambda self: self.toy.step)

    def prepare(self, progress, resuming):
        pass

    def release(self):
        pass

    def setup(self):
        return Setup(numerics={"dt": self.toy.dt, "n": self.n}, channel_width_m=self.case.geometry.chute_width_m)

    def advance(self, t_target):
        toy = self.toy
        n = max(1, int(math.ceil((t_target - self.time) / toy.dt - 1e-6)))
        for _ in range(n):
            if toy.step == self.nsteps // 2 and self.mode:
                if self.mode == "crash":
                    raise RuntimeError("fake crash requested by GRANBENCH_FAKE_MODE")
                if self.mode == "segv":
                    os.kill(os.getpid(), signal.SIGSEGV)
                if self.mode == "hang":
                    time.sleep(1e6)
                if self.mode == "diskfull":
                    raise OSError(errno.ENOSPC, "No space left on device", "fake.partial.h5.tmp")
                if self.mode == "nan":
                    raise FakeBlowUp(f"non-finite velocity at step {toy.step} (requested)")
            toy.advance()
            if self.step_s:
                time.sleep(self.step_s)

    def check_health(self):
        if not np.isfinite(self.toy.v).all():
            raise FakeBlowUp(f"non-finite velocity at step {self.toy.step}")

    def row(self, initial=False):
        return self.toy.row()

    def snapshot(self):
        return self.toy.snapshot()

    def save_state(self, path):
        self.toy.save_file(path)

    def load_state(self, path):
        self.toy.load_file(path)

    def final_attrs(self, loop_wall_s):
        return {}

    def summary(self):
        return f"fake: {self.toy.step} steps"


def make_model(case, log=None) -> FakeModel:
    return FakeModel(case, log)
