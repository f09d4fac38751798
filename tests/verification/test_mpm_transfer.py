"""Verification 3: P2G / G2P conserve mass and linear momentum to round-off, and the
APIC transfer reproduces affine velocity fields exactly.

Random particles in a box, random masses, velocities and affine matrices, zero stress,
no gravity, no walls. Quadratic B-spline weights are a partition of unity with
sum_i w_ip (x_i - x_p) = 0, so
  P2G:  sum_i m_i = sum_p m_p,  sum_i (mv)_i = sum_p m_p v_p (the APIC term drops out);
  G2P (PIC): sum_p m_p v_p' = sum_i m_i v_i.
All are sums of ~1e4 terms: round-off ~1e-13 relative; we require 1e-11.
"""
import math

import numpy as np
import pytest

from granbench.mpm import runtime


@pytest.fixture(scope="module", autouse=True)
def _ti():
    runtime.init("cpu", "f64")


def _sim(transfer, n, rng, dim=2):
    from granbench.mpm.sim import MpmSim, SimConfig
    cfg = SimConfig(dim=dim, dx=0.05, lo=(0.0,) * dim, hi=(1.0,) * dim, gravity=(0.0,) * dim,
                    density=1000.0, E=1e5, nu=0.25, phi=math.radians(30.0), psi=0.0, cohesion=0.0,
                    mu_base=None, transfer=transfer, plastic=False)
    sim = MpmSim(cfg, n)
    x = rng.uniform(0.1, 0.9, (n, dim))
    m = rng.uniform(0.5, 2.0, n)
    v = rng.normal(size=(n, dim))
    sim.set_particles(x, vol=m / 1000.0, v=v, mass=m)
    s = sim.export_state()
    s["C"] = rng.normal(size=(n, dim, dim)) * 3.0
    sim.import_state(s)
    sim.set_dt(1e-4)
    return sim, x, m, v


@pytest.mark.parametrize("transfer", ["apic", "pic", "flip"])
def test_p2g_g2p_conserve_mass_and_momentum(transfer):
    """One full step of the production kernel; after it the grid holds the nodal mass
    (column 0) and the nodal velocity (columns 1..dim)."""
    rng = np.random.default_rng(1)
    n = 5000
    sim, x, m, v = _sim(transfer, n, rng)
    P = m @ v
    scale = np.abs(m[:, None] * v).sum()
    sim.step(1)
    G = sim.Gr.to_numpy()
    gm, gv = G[:, 0], G[:, 1:3]
    assert abs(gm.sum() - m.sum()) <= 1e-11 * m.sum()
    node_P = gm @ gv
    assert np.abs(node_P - P).max() <= 1e-11 * scale           # P2G (+ force-free grid)
    P_new = m @ sim.get("v")
    assert np.abs(P_new - P).max() <= 1e-11 * scale            # G2P
    if transfer != "flip":
        # PIC and APIC carry back exactly the grid momentum
        assert np.abs(P_new - node_P).max() <= 1e-11 * scale


@pytest.mark.parametrize("dim", [2, 3])
def test_apic_reproduces_affine_field(dim):
    """v(x) = a + B x on the particles -> after P2G, grid solve, G2P: v_p and C_p = B
    exactly (APIC with quadratic B-splines preserves affine motion), to 1e-12."""
    from granbench.mpm.sim import MpmSim, SimConfig
    rng = np.random.default_rng(2)
    n = 4000 if dim == 2 else 3000
    cfg = SimConfig(dim=dim, dx=0.05, lo=(0.0,) * dim, hi=(1.0,) * dim, gravity=(0.0,) * dim,
                    density=1000.0, E=1e5, nu=0.25, phi=math.radians(30.0), psi=0.0, cohesion=0.0,
                    mu_base=None, transfer="apic", plastic=False)
    sim = MpmSim(cfg, n)
    x = rng.uniform(0.2, 0.8, (n, dim))
    a = rng.normal(size=dim)
    B = rng.normal(size=(dim, dim))
    v = a + x @ B.T
    sim.set_particles(x, vol=1e-3, v=v, mass=np.full(n, 1.0))
    s = sim.export_state()
    s["C"] = np.broadcast_to(B, (n, dim, dim)).copy()
    sim.import_state(s)
    sim.set_dt(1e-12)  # positions practically unchanged (moves ~1e-12 m)
    sim.step(1)
    assert np.abs(sim.get("v") - v).max() <= 1e-11 * np.abs(v).max()
    assert np.abs(sim.get("C") - B).max() <= 1e-11 * np.abs(B).max()
