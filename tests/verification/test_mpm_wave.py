"""Verification 5: 1-D elastic bar, period of the first mode.

A free-free bar (L = 1 m along x, 2 cells high, dx = 2 cm, nu = 0 so that it stays
uniaxial in plane strain and c = sqrt(E/rho)), no gravity, no walls, started in its
first mode v = v0 cos(pi x / L). Period T = 2 L / c. Measured from the zero crossings
of the mean x-velocity of the left half (proportional to cos(2 pi t / T)).
Tolerance 2 % (the issue's): the quadratic B-spline MPM dispersion error at
L/dx = 50 is ~0.1 %, the crossing interpolation error far smaller.
"""
import math

import numpy as np
import pytest

from granbench.mpm import runtime


@pytest.fixture(scope="module", autouse=True)
def _ti():
    runtime.init("cpu", "f64")


def measure_period():
    """(measured period, exact 2L/c, first zero crossing) of the free-free bar."""
    from granbench.mpm.sim import MpmSim, SimConfig, fill_box
    L, dx, rho, E = 1.0, 0.02, 1000.0, 1e5
    c = math.sqrt(E / rho)
    T = 2 * L / c
    cfg = SimConfig(dim=2, dx=dx, lo=(-0.2, 0.0), hi=(1.2, 0.2), gravity=(0.0, 0.0),
                    density=rho, E=E, nu=0.0, phi=math.radians(30.0), psi=0.0, cohesion=0.0,
                    plastic=False, mu_base=None)
    x, vol = fill_box((0.0, 0.08), (L, 0.12), dx, 2)
    v = np.zeros_like(x)
    v[:, 0] = 1e-3 * c * np.cos(math.pi * x[:, 0] / L)
    sim = MpmSim(cfg, len(x))
    sim.set_particles(x, vol, v=v)
    dt = 0.3 * dx / c
    sim.set_dt(dt)
    left = x[:, 0] < L / 2
    t, vm = [0.0], [sim.get("v")[left, 0].mean()]
    for _ in range(int(1.3 * T / dt)):
        sim.step(1)
        t.append(sim.time)
        vm.append(sim.get("v")[left, 0].mean())
    t, vm = np.array(t), np.array(vm)
    i = np.flatnonzero(np.sign(vm[1:]) != np.sign(vm[:-1]))
    assert len(i) >= 2
    tz = t[i] - vm[i] * (t[i + 1] - t[i]) / (vm[i + 1] - vm[i])
    return 2 * (tz[1] - tz[0]), T, tz[0]


def test_bar_first_mode_period():
    T_meas, T, t0 = measure_period()
    assert abs(T_meas / T - 1) <= 0.02, (T_meas, T)
    assert abs(t0 / (T / 4) - 1) <= 0.02
