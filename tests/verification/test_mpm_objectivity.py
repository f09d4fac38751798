"""Verification 7: rotation objectivity of the stress update.

(a) MPM level, 2-D: a block under a uniform, non-isotropic stress inside the yield
surface is carried by a grid velocity field prescribed as a rigid rotation (rate w about
+y) through a quarter turn with the production step kernel. The grid gradient of a
linear field is exact for quadratic B-splines, so C_p = W and the strain rate is zero:
the stress must rotate with the material, sigma = Q sigma0 Q^T with the Hughes-Winget
angle 2 atan(w dt / 2) per step, and keep its invariants. Round-off over ~800 steps:
~1e-13; we require 1e-9 relative. A non-objective update (no rotation term) would leave
sigma_xx and sigma_zz unswapped after the quarter turn — an error of 50 % here.
(b) Constitutive level, 3-D: the same through drive_3d about a random axis.
"""
import math

import numpy as np
import pytest

from granbench.mpm import runtime


@pytest.fixture(scope="module", autouse=True)
def _ti():
    runtime.init("cpu", "f64")


def _inv(s3):
    return np.sort(np.linalg.eigvalsh(s3))


def test_rigid_rotation_keeps_stress_2d():
    from granbench.mpm.sim import MpmSim, SimConfig, fill_box
    w, dt = 2.0, 1.0e-3
    n = int(round((math.pi / 2) / (2 * math.atan(w * dt / 2))))
    cfg = SimConfig(dim=2, dx=0.02, lo=(0.0, 0.0), hi=(1.0, 1.0), gravity=(0.0, 0.0),
                    mu_base=None, density=1000.0, E=1e6, nu=0.3, phi=math.radians(30.0), psi=0.0,
                    cohesion=0.0, plastic=True,
                    rotation_rate=w, rotation_center=(0.5, 0.5))
    x, vol = fill_box((0.45, 0.45), (0.55, 0.55), 0.02, 2)
    sim = MpmSim(cfg, len(x))
    s0 = np.array([[-1000.0, 300.0], [300.0, -2000.0]])
    syy0 = -1500.0
    sim.set_particles(x, vol, sig=np.broadcast_to(s0, (len(x), 2, 2)), syy=np.full(len(x), syy0))
    sim.set_dt(dt)
    sim.step(n)
    sig = sim.get("sig")
    syy = sim.get("syy")
    a = n * 2 * math.atan(w * dt / 2)
    Q = np.array([[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]])
    expect = Q @ s0 @ Q.T
    scale = np.abs(s0).max()
    assert abs(a - math.pi / 2) < 1e-3
    assert np.abs(sig - expect).max() <= 1e-9 * scale
    assert np.abs(syy - syy0).max() <= 1e-9 * scale
    full0 = np.array([[s0[0, 0], 0, s0[0, 1]], [0, syy0, 0], [s0[1, 0], 0, s0[1, 1]]])
    i0 = _inv(full0)
    for k in range(0, len(x), 17):
        fk = np.array([[sig[k, 0, 0], 0, sig[k, 0, 1]], [0, syy[k], 0], [sig[k, 1, 0], 0, sig[k, 1, 1]]])
        assert np.abs(_inv(fk) - i0).max() <= 1e-9 * scale
    # the quarter turn really swapped the normal stresses (the check can fail)
    assert abs(sig[:, 0, 0].mean() - s0[1, 1]) < 0.01 * scale


def test_rigid_rotation_keeps_stress_3d_constitutive():
    from granbench.mpm.constitutive import drive_3d
    from granbench.mpm.constitutive_ref import elastic_moduli, stress_update
    rng = np.random.default_rng(5)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    w, dt, n = 3.0, 1e-3, 600
    W = w * np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    s0 = np.array([[-1000.0, 200.0, -100.0], [200.0, -1500.0, 50.0], [-100.0, 50.0, -2000.0]])
    K, G = elastic_moduli(1e6, 0.3)
    sig = s0[None].copy()
    drive_3d(sig, np.broadcast_to(W, (n, 3, 3)).copy(), np.zeros(1, np.int32), dt, K, G, 0.5, 0.0, 0.0, 0.0, 1)
    # exact material rotation with the Hughes-Winget increment R = (I - W dt/2)^-1 (I + W dt/2)
    I = np.eye(3)
    R = np.linalg.solve(I - 0.5 * W * dt, I + 0.5 * W * dt)
    Rn = np.linalg.matrix_power(R, n)
    assert np.abs(sig[0] - Rn @ s0 @ Rn.T).max() <= 1e-9 * 2000
    assert np.abs(_inv(sig[0]) - _inv(s0)).max() <= 1e-9 * 2000
    # the NumPy twin agrees step by step
    s = s0.copy()
    for _ in range(n):
        s, _k = stress_update(s, np.zeros((3, 3)), 1e6, 0.3, math.radians(30), 0.0, 0.0, dW=W * dt)
    assert np.abs(s - sig[0]).max() <= 1e-9 * 2000
