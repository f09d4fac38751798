"""Verification 6: a rigid-like block on a frictional incline.

An elastic block (10 cm x 5 cm, E = 1 MPa, plasticity off) on the base with gravity
tilted by theta = 30 deg, geostatic initial stress. With mu = 0.3 < tan(theta) it slides
with a = g (sin theta - mu cos theta) (cases.derived.sliding_acceleration); the grid-node
Coulomb contact transmits exactly mu times the normal reaction once every base node
slides. Measured from the centre-of-mass velocity between 0.05 s and 0.2 s (after the
elastic start-up transient, ~4 h / c_p = 6 ms). Tolerance 2 % (the issue's).
With mu = 0.7 > tan(theta) it must stay put. Known limitation found here: started by a
sudden tilt, the undamped elastic block rings, the unilateral node contact lets the
normal reaction drop at the troughs and the block ratchets down at ~2.5 cm/s. So the
sticking test first settles the tilted block with grid damping (0.05 s), then switches
damping off: over the next 0.2 s the centre of mass must move < 0.1 mm (elastic shear
alone is ~0.02 mm) and the base force ratio |F_x / F_z| must equal tan(theta) to 1e-3
(static friction mobilised exactly to the gravity component, not mu).
"""
import math

import numpy as np
import pytest

from granbench.cases.derived import sliding_acceleration
from granbench.mpm import runtime
from granbench.mpm.boundary import BASE

G_ = 9.81


@pytest.fixture(scope="module", autouse=True)
def _ti():
    runtime.init("cpu", "f64")


def _run(mu, theta=math.radians(30.0), settle=0.0):
    from granbench.mpm.sim import MpmSim, SimConfig, fill_box
    dx, rho, E, nu, h = 0.01, 1000.0, 1e6, 0.3, 0.05
    g = (G_ * math.sin(theta), -G_ * math.cos(theta))
    cfg = SimConfig(dim=2, dx=dx, lo=(-dx, -dx), hi=(0.5, 0.2), gravity=g, density=rho,
                    E=E, nu=nu, phi=math.radians(30.0), psi=0.0, cohesion=0.0, plastic=False,
                    mu_base=mu)
    x, vol = fill_box((0.05, 0.0), (0.15, h), dx, 2)
    sim = MpmSim(cfg, len(x))
    szz = -rho * G_ * math.cos(theta) * (h - x[:, 1])
    sig = np.zeros((len(x), 2, 2))
    sig[:, 1, 1] = szz
    sig[:, 0, 0] = nu / (1 - nu) * szz
    sim.set_particles(x, vol, sig=sig, syy=nu / (1 - nu) * szz)
    M = E * (1 - nu) / ((1 + nu) * (1 - 2 * nu))
    sim.set_dt(0.3 * dx / math.sqrt(M / rho))
    if settle:
        sim.set_params(damping=300.0)
        sim.step(int(round(settle / sim.dt)))
        sim.set_params(damping=0.0)
        sim.time = 0.0
    m = sim.get("mass")
    xs = m @ sim.get("x")[:, 0] / m.sum()
    out = []
    for t_mark in (0.05, 0.2):
        sim.step(int(round((t_mark - sim.time) / sim.dt)))
        out.append((sim.time, m @ sim.get("v")[:, 0] / m.sum(), m @ sim.get("x")[:, 0] / m.sum()))
    sim.reset_impulses()
    sim.step(20)
    F = sim.wall_impulse()[BASE] / sim.imp_time
    return out, xs, F


def test_block_slides_with_coulomb_acceleration():
    theta, mu = math.radians(30.0), 0.3
    (t1, v1, _), (t2, v2, _) = _run(mu, theta)[0]
    a = (v2 - v1) / (t2 - t1)
    expect = sliding_acceleration(theta, mu)
    assert abs(a / expect - 1) <= 0.02, (a, expect)


def test_block_sticks_when_mu_exceeds_tan_theta():
    theta = math.radians(30.0)
    out, x0, F = _run(0.7, theta, settle=0.05)
    (_, _, _), (t2, v2, xc) = out
    assert abs(xc - x0) < 1e-4, xc - x0
    assert abs(v2) < 1e-3
    assert abs(abs(F[0] / F[2]) / math.tan(theta) - 1) <= 1e-3, F
