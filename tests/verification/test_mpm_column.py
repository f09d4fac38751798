"""Verification 4: elastic column under gravity, laterally confined by smooth walls.

A 2-D plane-strain column (H = 0.2 m, 5 cm wide, dx = 1 cm, 4 points per cell), zero
initial stress, settled with grid viscous damping (critical for the first mode) for six
first-mode periods. Expected static state (Lagrangian: the weight above a point does not
change as the column compresses): sigma_zz = -rho g (H - z0), sigma_xx = sigma_yy =
nu/(1-nu) sigma_zz, base reaction = weight.
Tolerances: 2 % of rho g H on sigma_zz for every point above the first two cells (the
issue's 2 %); within two cells of the base the node-contact boundary leaves a stress
null-space mode (the points there can trade load with the constrained nodes: -18 % in
the upper half of the first cell, +3 % in the second) and we only require 20 % there. sigma_h/sigma_v: mean over the bulk within 1 %. Base force = weight
to 1e-4 (static equilibrium of the nodal reactions, limited only by the residual motion).
"""
import math

import numpy as np
import pytest

from granbench.cases.derived import constrained_modulus, k0_elastic, p_wave_speed
from granbench.mpm import runtime
from granbench.mpm.boundary import BASE

G_ = 9.81


@pytest.fixture(scope="module", autouse=True)
def _ti():
    runtime.init("cpu", "f64")


def test_elastic_column_settles_to_geostatic():
    from granbench.mpm.sim import MpmSim, SimConfig, fill_box
    dx, H, Wd, rho, E, nu = 0.01, 0.2, 0.05, 1000.0, 1e5, 0.25
    cfg = SimConfig(dim=2, dx=dx, lo=(-dx, -dx), hi=(Wd + dx, 0.3), gravity=(0.0, -G_),
                    density=rho, E=E, nu=nu, phi=math.radians(30.0), psi=0.0, cohesion=0.0,
                    plastic=False, mu_base=0.0, mu_back=0.0,
                    mu_gate=0.0, gate_x=Wd)
    x, vol = fill_box((0, 0), (Wd, H), dx, 2)
    sim = MpmSim(cfg, len(x))
    sim.set_particles(x, vol)
    cp = p_wave_speed(constrained_modulus(E, nu), rho)
    T1 = 4 * H / cp
    sim.set_params(damping=2 * (2 * math.pi / T1))
    sim.set_dt(0.3 * dx / cp)
    sim.step(int(6 * T1 / sim.dt))
    sim.read_stats()
    sim.reset_impulses()
    sim.step(50)
    F = sim.wall_impulse() / sim.imp_time
    z0 = sim.x0[:, 1]
    szz = sim.get("sig")[:, 1, 1]
    sxx = sim.get("sig")[:, 0, 0]
    syy = sim.get("syy")
    exact = -rho * G_ * (H - z0)
    err = np.abs(szz - exact) / (rho * G_ * H)
    bulk = z0 > 2 * dx
    assert err[bulk].max() <= 0.02, err[bulk].max()
    assert err[~bulk].max() <= 0.20, err[~bulk].max()
    mid = (z0 > dx) & (z0 < H - dx)
    k_expect = k0_elastic(nu)
    assert abs(np.mean(sxx[mid] / szz[mid]) / k_expect - 1) <= 0.01
    assert abs(np.mean(syy[mid] / szz[mid]) / k_expect - 1) <= 0.01
    weight = sim.get("mass").sum() * G_
    assert abs(-F[BASE, 2] / weight - 1) <= 1e-4, (F[BASE], weight)
    assert sim.read_stats()["vmax"] < 1e-4
