"""The μ(I) rheology in MPM (issue 14, items 1–2): the single-point update against its NumPy
twin, the Drucker-Prager limit I → 0, the steady shear limit, and the Bagnold profile of a
steady uniform flow down a rough incline (a periodic MPM layer).

Bagnold profile (derived again here). A layer of depth h on a rough plane inclined at θ,
x-invariant and steady, solid fraction φ, bulk density ρ = φ ρs. The momentum balance
gives, at height z above the base,
    σ_xz = ρ g sin θ (h − z),     p = −σ_zz = ρ g cos θ (h − z)
(the μ(I) flow rule is co-axial, so in simple shear the normal stresses are isotropic:
p = −σ_zz), hence μ = τ/p = tan θ at every depth. μ(I) = tan θ fixes the inertial number
    I_θ = I0 (tan θ − μs) / (μ2 − tan θ)
(from μs + (μ2 − μs) I / (I0 + I) = tan θ), the same at every depth, and I = γ̇ d / √(p/ρs)
gives the shear rate
    du/dz = (I_θ / d) √(p / ρs) = (I_θ / d) √(φ g cos θ (h − z)).
Integrated from u(0) = 0 (no slip on the rough base):
    u(z) = (2/3) (I_θ / d) √(φ g cos θ) [h^{3/2} − (h − z)^{3/2}].
Below θ = atan μs no I > 0 satisfies μ(I) = tan θ: the layer does not flow.
"""
import math

import numpy as np
import pytest

from granbench.mpm import runtime
from granbench.mpm.constitutive import APEX, ELASTIC, MU_I_FLOW
from granbench.mpm.constitutive_ref import mu_i_friction, mu_i_return

G_ = 9.81
# glass-bead-like μ(I) parameters (Jop, Forterre & Pouliquen 2006: μs = tan 20.9°, μ2 = tan 32.76°, I0 = 0.279)
MUS, MU2, I0 = 0.38, 0.64, 0.28
RHOS, PHI = 2650.0, 0.6


@pytest.fixture(scope="module", autouse=True)
def _ti():
    runtime.init("cpu", "f64")


def _trial_stresses(n, seed=1):
    """Random symmetric trial stresses (Pa): mostly compressive, some tensile, a spread of
    shear so that all three branches (elastic, flow, tension cut) occur."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, 3, 3))
    return 0.5 * (A + A.transpose(0, 2, 1)) * 1e3 - np.eye(3) * rng.uniform(-200.0, 3000.0, (n, 1, 1))


def _taichi_return(sig, **k):
    from granbench.mpm.constitutive import batch_mu_i_return
    n = len(sig)
    out, kind, gd = np.zeros_like(sig), np.zeros(n, np.int32), np.zeros(n)
    batch_mu_i_return(sig, out, kind, gd, k["G"], k["dt"], k["mu_s"], k["mu_2"], k["I0"], k["d"], k["rho_s"])
    return out, kind, gd


PARS = dict(G=4e6, dt=1e-4, mu_s=MUS, mu_2=MU2, I0=I0, d=0.01, rho_s=RHOS)


def test_single_point_update_equals_the_numpy_twin():
    """Taichi's closed-form root against the twin's bisection (1e-15 relative bracket): the
    same stress to a few ulps of the largest component (1e-13 relative), the same branch."""
    sig = _trial_stresses(300)
    out, kind, gd = _taichi_return(sig, **PARS)
    kinds = set()
    for i in range(len(sig)):
        r, k, g = mu_i_return(sig[i], **PARS)
        kinds.add(k)
        assert k == kind[i]
        scale = np.abs(sig[i]).max()
        np.testing.assert_allclose(out[i], r, rtol=0, atol=1e-13 * scale)
        assert gd[i] == pytest.approx(g, rel=1e-9, abs=1e-12)
    assert kinds == {ELASTIC, MU_I_FLOW, APEX}


def test_returned_state_satisfies_the_flow_rule():
    """On every flowing point: p unchanged, the deviator keeps its direction (radial return),
    τ̄ = τ̄_tr − G dt γ̇p and τ̄ = μ(I) p with I = γ̇p d √(ρs / p), to round-off."""
    sig = _trial_stresses(300, seed=2)
    out, kind, gd = _taichi_return(sig, **PARS)
    flow = np.flatnonzero(kind == MU_I_FLOW)
    assert len(flow) > 100
    for i in flow:
        p_tr, p = -np.trace(sig[i]) / 3, -np.trace(out[i]) / 3
        s_tr, s = sig[i] + p_tr * np.eye(3), out[i] + p * np.eye(3)
        t_tr, t = math.sqrt(0.5 * (s_tr * s_tr).sum()), math.sqrt(0.5 * (s * s).sum())
        assert p == pytest.approx(p_tr, rel=1e-13)
        np.testing.assert_allclose(s / t, s_tr / t_tr, atol=1e-12)
        assert t == pytest.approx(t_tr - PARS["G"] * PARS["dt"] * gd[i], rel=1e-11)
        I = gd[i] * PARS["d"] * math.sqrt(RHOS / p)
        assert t == pytest.approx(p * float(mu_i_friction(I, MUS, MU2, I0)), rel=1e-11)
        assert MUS * p < t < MU2 * p


def test_vanishing_inertial_number_is_a_drucker_prager_cone_of_friction_mu_s():
    """d → 0 makes I → 0 for any rate: every returned flowing state lies on √J2 = μs p
    (√J2 = τ̄), to round-off; a trial inside the cone is left alone."""
    sig = _trial_stresses(300, seed=3)
    out, kind, _ = _taichi_return(sig, **dict(PARS, d=1e-14))
    flow = np.flatnonzero(kind == MU_I_FLOW)
    assert len(flow) > 100
    for i in flow:
        p = -np.trace(out[i]) / 3
        s = out[i] + p * np.eye(3)
        assert math.sqrt(0.5 * (s * s).sum()) == pytest.approx(MUS * p, rel=1e-9)
    inside = np.flatnonzero(kind == ELASTIC)
    np.testing.assert_array_equal(out[inside], sig[inside])


def test_steady_simple_shear_reaches_mu_of_I():
    """Plane strain, a point sheared at a constant rate γ̇ (u_x = γ̇ z, L = [[0, γ̇], [0, 0]])
    under its pressure: its stress ratio settles at τ̄/p = μ(I) with I = γ̇ d / √(p/ρs), for
    three rates across the μ(I) curve. The objective (Hughes-Winget) rotation adds normal-stress
    differences of order τ̄²/G, i.e. a relative error ~ p/G = 1e-4 here: tolerance 1e-3."""
    from granbench.mpm.constitutive import drive_mu_i_ps
    K, G, p0, dt, d = 1e7, 1e7, 1e3, 1e-5, 0.01
    for gdot in (0.5, 5.0, 50.0):
        n_steps = int(20 * max(1.0, p0 / (G * gdot * dt)))   # many times the elastic loading time
        s2 = np.array([[[-p0, 0.0], [0.0, -p0]]])
        syy = np.array([-p0])
        Ls = np.tile(np.array([[0.0, gdot], [0.0, 0.0]]), (n_steps, 1, 1))
        kind = np.zeros(1, np.int32)
        drive_mu_i_ps(s2, syy, Ls, kind, dt, K, G, MUS, MU2, I0, d, RHOS)
        s3 = np.array([[s2[0, 0, 0], 0, s2[0, 0, 1]], [0, syy[0], 0], [s2[0, 1, 0], 0, s2[0, 1, 1]]])
        p = -np.trace(s3) / 3
        dev = s3 + p * np.eye(3)
        ratio = math.sqrt(0.5 * (dev * dev).sum()) / p
        want = float(mu_i_friction(gdot * d / math.sqrt(p / RHOS), MUS, MU2, I0))
        assert kind[0] == MU_I_FLOW
        assert p == pytest.approx(p0, rel=1e-12)          # simple shear is isochoric
        assert ratio == pytest.approx(want, rel=1e-3), gdot


def _make_layer(theta_deg, nz, d, h=0.1):
    """A periodic MPM layer (8 cells along x) of depth h on a no-slip base (μ = 1e6) with
    gravity tilted by θ, at rest in its elastic equilibrium (σ_xz = ρ g sin θ (h − z),
    isotropic normal stresses ρ g cos θ (h − z), so τ̄/p = tan θ). Returns (sim, z0, dx)."""
    from granbench.mpm.sim import MpmSim, SimConfig, fill_box
    th = math.radians(theta_deg)
    rho, dx = RHOS * PHI, h / nz
    E, nu = 1e6, 0.3          # p/K ≈ 1.4 kPa / 0.83 MPa: the layer compresses by < 0.2 %
    cfg = SimConfig(dim=2, dx=dx, lo=(0.0, 0.0), hi=(8 * dx, 2 * h),
                    gravity=(G_ * math.sin(th), -G_ * math.cos(th)), density=rho, E=E, nu=nu,
                    model="mu_i", mu_s=MUS, mu_2=MU2, I0=I0, grain_diameter=d, grain_density=RHOS,
                    mu_base=1e6, periodic_x=True)
    x, vol = fill_box((0.0, 0.0), (8 * dx, h), dx, 2)
    sim = MpmSim(cfg, len(x))
    z = x[:, 1]
    pz = rho * G_ * math.cos(th) * (h - z)
    sig = np.zeros((len(x), 2, 2))
    sig[:, 0, 0] = sig[:, 1, 1] = -pz
    sig[:, 0, 1] = sig[:, 1, 0] = rho * G_ * math.sin(th) * (h - z)
    sim.set_particles(x, vol, sig=sig, syy=-pz)
    cp = math.sqrt(E * (1 - nu) / ((1 + nu) * (1 - 2 * nu)) / rho)
    sim.set_dt(0.3 * dx / (cp + 1.0))
    return sim, z, dx


def _layer(theta_deg, nz, d, end_time, h=0.1):
    """:func:`_make_layer` run for end_time. Returns (z (n,) of the points, u_x (n,), the top
    points' mean u_x every 0.25 s, dx)."""
    sim, z, dx = _make_layer(theta_deg, nz, d, h)
    top = z > h - dx
    hist = []
    chunk = int(round(0.25 / sim.dt))
    while sim.time < end_time - 1e-9:
        sim.step(chunk)
        hist.append(float(sim.get("v")[top, 0].mean()))
    xx = sim.get("x")
    assert np.all((xx[:, 0] >= 0.0) & (xx[:, 0] < 8 * dx))     # wrapped into one period
    return xx[:, 1], sim.get("v")[:, 0], hist, dx


def test_steady_flow_down_a_rough_incline_follows_the_bagnold_profile():
    """θ = 25° (tan θ = 0.466 between μs = 0.38 and μ2 = 0.64): I_θ = 0.139. With d = 2.5 cm,
    h = 10 cm (h/d = 4: a continuum parameter here, chosen for a short relaxation time ~0.4 s)
    the surface speed is 0.27 m/s. After 2.5 s:
    - steady: the top speed changes by < 0.5 % over the last 0.25 s;
    - x-invariant: at each height all points move alike (periodic layer);
    - the shear rate in the bulk (between 0.25 h and 0.8 h) equals the Bagnold one to 1.5 %:
      measured (Δu/Δz over that span, from points) against the analytic Δu — this is
      μ(I) = tan θ holding across the depth;
    - the profile u(z) itself to 1.5 (dx/2)/h of the surface speed (+ 0.5 % for what is left of
      the transient): the no-slip base acts on the grid nodes at and below z = 0, whose B-spline
      support reaches the first cell, which shifts the effective base up by up to dx/2, and
      u(z) − u_ana(z) ≈ −γ̇(0) δ with γ̇(0) δ / u_s = 1.5 δ / h.
    """
    theta, d, nz, h = 25.0, 0.025, 20, 0.1
    z, u, hist, dx = _layer(theta, nz, d, 2.5, h)
    t = math.tan(math.radians(theta))
    I_th = I0 * (t - MUS) / (MU2 - t)
    k = (2.0 / 3.0) * (I_th / d) * math.sqrt(PHI * G_ * math.cos(math.radians(theta)))
    ana = k * (h ** 1.5 - (h - z) ** 1.5)
    u_s = k * h ** 1.5
    assert abs(hist[-1] - hist[-2]) < 5e-3 * hist[-1]
    for zz in np.unique(np.round(z, 9)):
        sel = np.abs(z - zz) < 1e-9
        assert np.ptp(u[sel]) < 1e-9 * u_s
    lo, hi = np.argmin(np.abs(z - 0.25 * h)), np.argmin(np.abs(z - 0.8 * h))
    assert (u[hi] - u[lo]) == pytest.approx(ana[hi] - ana[lo], rel=0.015)
    assert np.abs(u - ana).max() < (1.5 * 0.5 * dx / h + 0.005) * u_s
    assert hist[-1] == pytest.approx(k * (h ** 1.5 - (dx / 2) ** 1.5), rel=1.5 * 0.5 * dx / h + 0.005)


def test_no_flow_below_the_static_friction_angle():
    """θ = 18° (tan θ = 0.325 < μs = 0.38): started from its elastic equilibrium, the layer does
    not shear. It rings elastically (the discrete equilibrium differs from the continuum one
    near the base and the top: velocities ~1e-4 m/s, displacements ~1e-6 m), and the unilateral
    base contact lets it creep as a block (the incline test's known ratcheting,
    tests/verification/test_mpm_incline.py). So what is checked is the shear displacement of the
    top points relative to the bottom ones from 0.25 s to 0.5 s: below 2e-5 m (a layer flowing
    at 25° shears by 0.07 m in that time), and no point on the flowing branch meanwhile."""
    sim, z, dx = _make_layer(18.0, 16, 0.025)
    top, bottom = z > z.max() - 1e-9, z < z.min() + 1e-9
    sim.step(int(round(0.25 / sim.dt)))
    sim.read_stats()
    shear, n = 0.0, int(round(0.025 / sim.dt))
    for _ in range(10):                       # 10 windows of 0.025 s: no aliasing by the period
        x0 = sim.get("x")[:, 0]
        sim.step(n)
        L = 8 * dx
        dxp = np.mod(sim.get("x")[:, 0] - x0 + 0.5 * L, L) - 0.5 * L
        shear += dxp[top].mean() - dxp[bottom].mean()
    assert abs(shear) < 2e-5
    assert sim.read_stats()["plastic"] == 0
