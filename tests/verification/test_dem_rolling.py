"""DEM verification: rolling resistance, types A and C of Ai, Chen, Rotter & Ooi 2011 (issue 15, item 1).

Torque only (no net force), on particle–particle and particle–wall/body contacts, on the rolling part
ω_r = ω_rel − (ω_rel·n) n of ω_rel = ω_i − ω_j (ω_i − ω_body against a body); limit M_max = μ_r R* F_n,
R* = r_i r_j/(r_i + r_j) for pairs, = r against a wall (dem.contact.rolling_torque).

* type A ("constant_torque"): M = −min(M_max, I_A |ω_r|/dt) ω̂_r, I_A = (1/I_i + 1/I_j)⁻¹;
* type C ("elastic_plastic"): spring k_r = k_t R*², M_k −= k_r ω_r dt, |M_k| ≤ M_max (rescaled), dashpot
  −C_r ω_r below the limit, C_r = 2 η_r √(I_r k_r), I_r = (1/(I_i + m_i r_i²) + 1/(I_j + m_j r_j²))⁻¹
  (I_r = 7/5 m r² against a wall).

Solid sphere (I = 2/5 m R²) rolling without slip on a plane, resisting torque M (about the centre),
contact-point friction F along the motion (the spring holds the no-slip): m a = F and I α = −F R − M with
a = R α, so a (I/R + m R) = −M and

    a = −M R / (I + m R²) = −M / (7/5 m R).                                                   (1)

With M = μ_r R F_n = μ_r R m g on a level plane: **a = −(5/7) μ_r g** (the friction force is F = m a =
−(5/7) μ_r m g, within the Coulomb cap for μ ≥ 5/7 μ_r: the sphere keeps rolling without slip). On an
incline θ (gravity component g sin θ down-slope, F_n = m g cos θ) the same balance with the weight gives
a = (5/7) g (sin θ − μ_r cos θ) while it rolls, and it can stand still only if the torque the friction
needs, F R = m g sin θ R, is at most M_max = μ_r R m g cos θ: **threshold tan θ = μ_r**.
"""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from granbench.cases.derived import G, contact_duration_clamped
from granbench.cases.loader import CaseError, load_case
from granbench.dem import solver
from granbench.dem.system import System, Wall, box_walls
from tests.fakes.util import LIB

RHO, KN, KS = 2650.0, 4.0e5, 1.0e5
R = 0.00705
M = RHO * 4.0 / 3.0 * math.pi * R ** 3
I = 0.4 * M * R * R
DT = contact_duration_clamped(KN, M, 0.3) / 40
MU_R = 0.2
MODELS = [("constant_torque", 0.0), ("elastic_plastic", 0.3)]


def _cpar(beta=0.3, gt=None, mu=0.5):
    return np.array([KN, 0.0, KS, 0.0, 2 * beta, 2 * beta if gt is None else gt, mu], float).reshape(7, 1, 1)


def _sphere(theta_deg, model, mu_r=MU_R, eta=0.0, v0=0.0, om0=None, gt=None, dt=DT):
    """One sphere on the plane z = 0 in normal equilibrium, gravity tilted by θ about y (an incline
    along +x); initial velocity v0 along x and spin ω_y = v0/R (rolling without slip) unless ``om0``."""
    th = math.radians(theta_deg)
    g = np.array([G * math.sin(th), 0.0, -G * math.cos(th)])
    d0 = M * G * math.cos(th) / KN
    om = np.array([[0.0, v0 / R if om0 is None else om0, 0.0]])
    return System(np.array([[0.0, 0.0, R - d0]]), np.array([R]), density=RHO, cpar=_cpar(gt=gt),
                  walls=[Wall("base", (0, 0, 0), (0, 0, 1), 0.5)], gravity=g, dt=dt, skin=0.2 * R,
                  vel=np.array([[v0, 0.0, 0.0]]), omega=om, rolling_model=model, rolling_friction=mu_r,
                  rolling_damping=eta)


def _trace(s, nsteps, every=1):
    t, x, v, w = [], [], [], []
    for _ in range(nsteps // every):
        s.step(every)
        t.append(s.time)
        x.append(s.state.pos[0, 0])
        v.append(s.state.vel[0, 0])
        w.append(s.state.omega[0, 1])
    return np.array(t), np.array(x), np.array(v), np.array(w)


# ------------------------------------------------------------------ a) rolling on a level plane
@pytest.mark.parametrize("model,eta", MODELS)
def test_rolling_sphere_decelerates_at_five_sevenths_mu_r_g(model, eta):
    """a = −(5/7) μ_r g (eq. 1) for both models once the type-C spring is at its limit (here after
    one step: θ_y = M_max/k_r = μ_r m g/(k_s R) = 1.1e-5 rad, while ω dt = 1.8e-5 rad). The fit over
    the rolling phase measured 2e-5 (A) and 1.1e-4 (C) off: the tangential spring's oscillation about
    its static value and (C) the first step's dashpot impulse; rtol 1e-3. Rolls without slip once
    the start-up transient of the tangential spring has decayed (250 steps): |v − ωR| ≤ 1e-4 v0
    (measured 3e-5 v0 at 250 steps, 1e-17 m/s later)."""
    v0 = 0.05
    s = _sphere(0.0, model, eta=eta, v0=v0)
    t, _, v, w = _trace(s, 12000, 50)
    sel = v > 0.2 * v0
    a = np.polyfit(t[sel], v[sel], 1)[0]
    assert a == pytest.approx(-5.0 / 7.0 * MU_R * G, rel=1e-3)
    assert np.abs(v - w * R)[sel][5:].max() < 1e-4 * v0
    # at rest afterwards, no chatter: type A holds ω_r at 0 (the cap I_A|ω_r|/dt); type C damps its
    # rebound (η_r = 0.3): both well below 1e-9 m/s after 0.03 s at rest
    assert np.abs(v[-20:]).max() < 1e-9 and np.abs(w[-20:]).max() * R < 1e-9


def test_type_c_stop_point_and_time():
    """Type C with η_r = 0, v0 = 0.05 m/s. The spring loads elastically over θ_y = M_max/k_r (stored
    ½ M_max θ_y), then the torque is M_max: energy ½ I_c ω0² = ½ M_max θ_y + M_max θ_p (I_c = 7/5 m R²)
    gives the first stop at x₁ = R (θ_y/2 + I_c ω0²/(2 M_max)) = R θ_y/2 + v0²/(2 a), a = (5/7) μ_r g,
    after t₁ = t_y + ω_y/α with t_y ≈ θ_y/ω0 (a fraction of a step here) and α = a/R. Measured
    x₁: +1.6e-4 relative, t₁: +1.7e-4 (the loading step and the contact compliance): rtol 1e-3.
    Afterwards the spring unloads elastically: the sphere rocks back by at most R θ_y + the tangential
    compliance, never rolls on."""
    v0 = 0.05
    a = 5.0 / 7.0 * MU_R * G
    thy = MU_R * M * G / (KS * R)
    s = _sphere(0.0, "elastic_plastic", eta=0.0, v0=v0)
    t, x, v, _ = _trace(s, 16000)
    k = int(np.argmax(v <= 0.0))
    assert k > 0
    assert t[k] == pytest.approx(v0 / a, rel=1e-3)
    assert x[k] == pytest.approx(R * thy / 2 + v0 ** 2 / (2 * a), rel=1e-3)
    assert x[k:].max() - x[k:].min() < 4 * R * thy


def _two_dof(eta, om0, t):
    """Exact solution of the linearised type-C rocking of a sphere on a plane, below the limit:
    x the centre, θ the rotation about y, tangential spring ξ = x − R θ (k_s, no dashpot), rolling
    spring −k_r θ, dashpot −C_r θ̇:
        m ẍ = −k_s (x − R θ),   I θ̈ = k_s R (x − R θ) − k_r θ − C_r θ̇,
    k_r = k_s R², C_r = 2 η_r √(I_r k_r), I_r = I + m R²; from x = θ = 0, ẋ = R ω0, θ̇ = ω0.
    Returns (ẋ(t), θ̇(t))."""
    kr = KS * R * R
    cr = eta * 2.0 * math.sqrt((I + M * R * R) * kr)
    mm = np.diag([M, I])
    k = np.array([[KS, -KS * R], [-KS * R, KS * R * R + kr]])
    c = np.array([[0.0, 0.0], [0.0, cr]])
    a = np.zeros((4, 4))
    a[:2, 2:] = np.eye(2)
    a[2:, :2] = -np.linalg.solve(mm, k)
    a[2:, 2:] = -np.linalg.solve(mm, c)
    lam, vec = np.linalg.eig(a)
    coef = np.linalg.solve(vec, np.array([0.0, 0.0, R * om0, om0]))
    y = np.real(np.exp(np.outer(t, lam)) * coef @ vec.T)
    return y[:, 2], y[:, 3]


@pytest.mark.parametrize("eta,order", [(0.0, 2), (0.3, 1)])
def test_type_c_elastic_rocking_matches_the_two_dof_model(eta, order):
    """Below the limit (ω0 = 0.02 rad/s: θ_max ≈ 3e-6 rad < θ_y = 1.1e-5) the sphere rocks as the
    linear 2-DOF model of :func:`_two_dof` (tangential dashpot off: gt = 0). The DEM converges to it
    at velocity Verlet's order: 2 without the rolling dashpot, 1 with it (the dashpot sees the
    half-step velocity). Measured max error / amplitude of ω over 3000 steps at dt = t_c/40:
    0.024 (η_r = 0) and 0.010 (η_r = 0.3), ratios 4.0 and 2.0 on halving dt. Asserted: error < 0.03
    at dt, and the ratio within 15 % of 2^order — a wrong k_r or C_r leaves an O(1) error that does
    not converge."""
    om0 = 0.02
    errs = []
    for div in (1, 2):
        s = _sphere(0.0, "elastic_plastic", eta=eta, v0=R * om0, gt=0.0, dt=DT / div)
        t, _, v, w = _trace(s, 3000 * div)
        _, w_exact = _two_dof(eta, om0, t)
        errs.append(np.abs(w - w_exact).max() / om0)
        theta = np.cumsum(w) * s.dt
        assert np.abs(theta).max() < MU_R * M * G / (KS * R)     # never at the limit: elastic
    assert errs[0] < 0.03
    assert errs[0] / errs[1] == pytest.approx(2.0 ** order, rel=0.15)


# ------------------------------------------------------------------ b) incline
def test_type_a_below_threshold_creeps_at_the_derived_rate_without_chatter():
    """tan θ = μ_r/2: the friction needs T = m g sin θ R < M_max, so the capped torque I_A ω_r/dt acts
    as a dashpot: the steady state ω = T dt/I (about the centre: the torque balance on the sphere
    with no acceleration), i.e. a creep v = R ω = 2.5 g sin θ dt = 1.6e-5 m/s (∝ dt: 0 as dt → 0), about
    1e-3 of the free rolling speed after the same time. Measured: that value to 1e-13; rtol 1e-6.
    No chatter: ω never changes sign."""
    th = math.atan(0.5 * MU_R)
    s = _sphere(math.degrees(th), "constant_torque")
    _, x, v, w = _trace(s, 20000, 10)        # every 10th step: a sign flip every step would show
    creep = 2.5 * G * math.sin(th) * DT
    assert v[-1] == pytest.approx(creep, rel=1e-6)
    assert w[100:].min() > 0
    t_end = 20000 * DT
    assert x[-1] < 2e-3 * 0.5 * 5.0 / 7.0 * G * (math.sin(th)) * t_end ** 2


def test_type_c_below_threshold_comes_to_rest_at_the_static_deflection():
    """tan θ = μ_r/2: static balance F_t = −m g sin θ = −k_s ξ and M_k = R F_t = −k_r θ_r, so the centre
    rests at x = ξ + R θ_r = m g sin θ/k_s + m g sin θ R²/k_r = 2 m g sin θ/k_s (k_r = k_s R²): 7.6e-8 m.
    Measured: that value to 1e-14 and zero velocity after 0.05 s (η_r = 0.3, β = 0.3); asserted rtol
    1e-9, and no drift over the last 10000 steps."""
    th = math.atan(0.5 * MU_R)
    s = _sphere(math.degrees(th), "elastic_plastic", eta=0.3)
    _, x, v, _ = _trace(s, 20000, 10)
    want = 2.0 * M * G * math.sin(th) / KS
    assert x[-1] == pytest.approx(want, rel=1e-9)
    assert abs(x[-1] - x[-1000]) < 1e-12 * R and abs(v[-1]) < 1e-12


@pytest.mark.parametrize("model,eta", MODELS)
def test_above_threshold_rolls_at_the_derived_rate(model, eta):
    """tan θ = 2 μ_r: a = (5/7) g (sin θ − μ_r cos θ). Measured to 2e-14 after the start-up (the
    tangential spring's transient, fitted from step 1000 on); rtol 1e-6."""
    th = math.atan(2 * MU_R)
    s = _sphere(math.degrees(th), model, eta=eta)
    t, _, v, _ = _trace(s, 10000, 100)
    a = np.polyfit(t[10:], v[10:], 1)[0]
    assert a == pytest.approx(5.0 / 7.0 * G * (math.sin(th) - MU_R * math.cos(th)), rel=1e-6)


# ------------------------------------------------------------------ pairs and bodies
def _gear_pair(model, eta=0.0):
    """Two spheres side by side along x, squeezed between two frictionless walls (overlap δ at each of
    the three contacts), no gravity, spinning about z in opposite senses (ω_i = −ω_j = ω0: the
    contact points move together, no slip, no tangential force). ω_rel = 2ω0 ẑ is all rolling part
    (n = x̂)."""
    d = 2e-6
    pos = np.array([[R - d, 0.0, 0.0], [3 * R - 2 * d, 0.0, 0.0]])
    walls = [Wall("x-", (0, 0, 0), (1, 0, 0), 0.0), Wall("x+", (4 * R - 3 * d, 0, 0), (-1, 0, 0), 0.0)]
    om = np.array([[0.0, 0.0, 50.0], [0.0, 0.0, -50.0]])
    return System(pos, np.full(2, R), density=RHO, cpar=_cpar(mu=0.5), walls=walls, gravity=(0, 0, 0), dt=DT,
                  skin=0.2 * R, omega=om, rolling_model=model, rolling_friction=MU_R, rolling_damping=eta,
                  nchunk=1), KN * d


@pytest.mark.parametrize("model,eta", MODELS)
def test_pair_and_wall_torques_spin_down_a_gear_pair(model, eta):
    """Each sphere feels the pair's couple μ_r R* F_n (R* = R/2) and its wall's μ_r R F_n, both against
    its spin, F_n = k_n δ the same at the three contacts: I ω̇ = −μ_r F_n (R/2 + R), the two mirror
    images of each other (ω_i = −ω_j throughout), no force. Measured: spin-down rate to 2e-13,
    ω_i + ω_j = 0 to 1e-12 rad/s; rtol 1e-6. (Pair couple missing: 1/3 off; its sign on j wrong: j
    would not slow down.)"""
    s, fn = _gear_pair(model, eta)
    w, t = [], []
    for _ in range(40):      # 200 of the ~350 steps to the stop
        s.step(5)
        w.append(s.state.omega[:, 2].copy())
        t.append(s.time)
    w = np.array(w)
    rate = np.polyfit(t[5:], w[5:, 0], 1)[0]
    assert rate == pytest.approx(-MU_R * fn * 1.5 * R / I, rel=1e-6)
    assert np.abs(w[:, 0] + w[:, 1]).max() < 1e-12 * 50.0
    assert np.abs(s.state.vel).max() < 1e-12
    assert w[-1, 0] > 0          # still spinning at the end: the rate is measured, not the stop


def test_type_c_pair_and_wall_springs_make_the_gear_pair_oscillate():
    """The gear pair at ω0 = 0.5 rad/s stays below both limits (θ_max ≈ ω0/Ω = 5e-5 rad: pair torque
    1.2e-4 < 5.6e-4 N·m, wall 2.5e-4 < 1.1e-3) and, with no force at any contact (the pair's contact
    points move together, the walls are frictionless), each sphere is a pure torsion oscillator:
    θ_i = −θ_j = θ, pair spring −k_rp (θ_i − θ_j) = −2 k_rp θ with k_rp = k_s (R/2)², wall spring
    −k_rw θ with k_rw = k_s R²: I θ̈ = −(2 k_rp + k_rw) θ = −1.5 k_s R² θ, Ω = √(3.75 k_s/m).
    Velocity Verlet's frequency error is (Ω dt)²/24 = 2e-4 here; the period from the zero crossings
    of ω over 4 periods (linear interpolation) is asserted to rtol 2e-3."""
    s, _ = _gear_pair("elastic_plastic", 0.0)
    s.state.omega[:, 2] = (0.5, -0.5)
    s.compute_forces(dt_hist=0.0, acc_weight=0.0)
    om = math.sqrt(3.75 * KS / M)
    n = int(4.2 * 2 * math.pi / om / s.dt)
    t, w = [], []
    for _ in range(n):
        s.step(1)
        t.append(s.time)
        w.append(s.state.omega[0, 2])
    t, w = np.array(t), np.array(w)
    k = np.flatnonzero((w[:-1] > 0) & (w[1:] <= 0))
    tz = t[k] + (t[k + 1] - t[k]) * w[k] / (w[k] - w[k + 1])
    period = np.diff(tz).mean()
    assert len(tz) >= 4 and period == pytest.approx(2 * math.pi / om, rel=2e-3)
    assert np.abs(w).max() == pytest.approx(0.5, rel=1e-3)       # elastic, undamped: no loss
    assert np.abs(s.state.rhist).max() > 0 and np.abs(s.state.whist_roll).max() > 0


def test_rolling_torque_against_a_rotating_body_uses_the_relative_spin():
    """A grain on a plane turning about y (through the contact point, so its surface is at rest there):
    with the grain spinning like the body, ω_rel = 0 and no rolling torque; at rest, the type-A torque
    M_max = μ_r R F_n turns it along with the body, and the body takes −M (its torque accumulator).
    Tangential dashpot off (gt = 0) and no history at the force evaluation (dt = 0): the torque is the
    rolling one alone; F_n = m g (normal equilibrium): rtol 1e-12. The body started one turn before
    t = 0 (at full speed at t = 0, in its initial pose to rounding)."""
    wb = 50.0
    for om_grain, want in ((wb, 0.0), (0.0, MU_R * R * M * G)):
        d0 = M * G / KN
        plate = Wall("plate", (0, 0, 0), (0, 0, 1), 0.5, u=(1, 0, 0), v=(0, 1, 0), body=0, motion="rotation",
                     axis=(0, 1, 0), omega=wb, centre=(0.0, 0.0, 0.0), start=-2 * math.pi / wb)
        s = System(np.array([[0.0, 0.0, R - d0]]), np.array([R]), density=RHO, cpar=_cpar(gt=0.0),
                   walls=[plate], gravity=(0, 0, -G), dt=DT, skin=0.2 * R, omega=np.array([[0.0, om_grain, 0.0]]),
                   rolling_model="constant_torque", rolling_friction=MU_R)
        s.take_wall_impulse()
        s.compute_forces(dt_hist=0.0, acc_weight=1.0)
        tq = s.state.torque[0]
        assert tq[1] == pytest.approx(want, rel=1e-12, abs=1e-18) and abs(tq[0]) < 1e-18 and abs(tq[2]) < 1e-18
        _, _, _, _, timp, _ = s.take_wall_impulse(moments=True)
        assert timp[0, 1] == pytest.approx(-want, rel=1e-12, abs=1e-18)


# ------------------------------------------------------------------ c) energy
def _box(model, mu_r, eta, n=27, seed=1):
    """27 grains (r 4–6 mm) thrown into a 41 mm box under gravity: pair and wall contacts, rolling."""
    rng = np.random.default_rng(seed)
    rad = rng.uniform(0.004, 0.006, n)
    g = np.arange(3) * 0.0135 + 0.007
    pos = np.array([(x, y, z) for z in g for y in g for x in g])[:n] + rng.uniform(-5e-4, 5e-4, (n, 3))
    vel, om = rng.normal(0, 0.3, (n, 3)), rng.normal(0, 30, (n, 3))
    mmin = RHO * 4 / 3 * math.pi * 0.004 ** 3
    dt = contact_duration_clamped(KN, mmin / 2, 0.3) / 40
    return System(pos, rad, density=RHO, cpar=_cpar(gt=0.0), walls=box_walls((0, 0, 0), (0.041, 0.041, 1.0), 0.5, 0.5),
                  gravity=(0, 0, -G), dt=dt, skin=0.002, vel=vel, omega=om, rolling_model=model,
                  rolling_friction=mu_r, rolling_damping=eta, nchunk=1)


def _energy(s):
    """Kinetic (translation + rotation) + gravitational + elastic energy, J: ½ k_n δ² and ½ k_s |ξ|² per
    contact (pairs and walls), ½ |M_k|²/k_r per type-C rolling spring (k_r = k_s R*²)."""
    st = s.state
    kt, kr = s.kinetic_energy()
    e = kt + kr + float(np.sum(st.mass * G * st.pos[:, 2]))
    pi, pj = st.pair_i, st.pair_j
    d = st.pos[pj] - st.pos[pi]
    rs = st.radius[pi] + st.radius[pj]
    e += 0.5 * KN * float(np.sum(np.maximum(rs - np.sqrt((d * d).sum(1)), 0.0) ** 2))
    e += 0.5 * KS * float(np.sum(st.hist ** 2)) + 0.5 * KS * float(np.sum(st.whist ** 2))
    if st.rhist.shape[0]:
        rstar = st.radius[pi] * st.radius[pj] / rs
        e += 0.5 * float(np.sum((st.rhist ** 2).sum(1) / (KS * rstar ** 2)))
        e += 0.5 * float(np.sum((st.whist_roll ** 2).sum(2) / (KS * st.radius[:, None] ** 2)))
    for w in range(len(s.walls)):
        h = (st.pos - s.primitives.point[w]) @ s.primitives.normal[w]
        e += 0.5 * KN * float(np.sum((np.maximum(st.radius - h, 0.0) * (h > 0)) ** 2))
    return e


def test_rolling_resistance_only_dissipates():
    """Total energy never grows, step by step, beyond round-off, with either model, over 4000 steps of
    27 grains colliding with each other and the box (β = 0.3 normal dashpot); and the rolling models
    end below the free-rolling run. Measured largest step-to-step increase: 5e-18 J of E ≈ 1.4e-2 J
    (≈ 3 ulp) for none, A and C; asserted ≤ 1e-15 E0 (≈ 50 ulp).

    The tangential dashpot is off (gt = 0) here: with it, the tangential law's Coulomb rescale ξ = −F_t/k_s
    moves the capped dashpot force into the spring, which then stores energy the dashpot did not take
    from the motion (up to 7e-5 J in one step here, with or without rolling resistance: a property of
    the tangential law, not of the rolling models, documented in dem/README.md)."""
    ends = {}
    for model, mu_r, eta in (("none", 0.0, 0.0), ("constant_torque", MU_R, 0.0), ("elastic_plastic", MU_R, 0.3)):
        s = _box(model, mu_r, eta)
        e = [_energy(s)]
        for _ in range(4000):
            s.step(1)
            e.append(_energy(s))
        de = np.diff(e)
        assert de.max() <= 1e-15 * e[0], (model, de.max())
        assert s.state.pair_i.shape[0] > 0 and e[-1] < 0.85 * e[0]     # collisions did dissipate (~20 %)
        ends[model] = e[-1]
    assert ends["constant_torque"] < ends["none"] and ends["elastic_plastic"] < ends["none"]


# ------------------------------------------------------------------ d) the stored reference, and bitwise twins
REFERENCE = Path(__file__).parent / "data" / "dem_rolling_none_reference.npz"
REFERENCE_STEPS = 5000
# Tolerance of the stored reference, relative to each field's largest magnitude. The flow is chaotic, so
# the horizon is short: after 5 000 steps one ulp in one grain's position has grown to 3.5e-15 m, 9e-13 m/s
# and 3e-10 rad/s, and one ulp in 68 of the 300 masses (r**3 by libm against r*r*r) to 1e-14 m, 5e-12 m/s and
# 2e-10 rad/s — at most 4e-13 of the field maxima (0.09 m, 2.7 m/s, 617 rad/s) — while a 0.1 % change of
# the damping ratio moves them by 6e-4 m, 0.14 m/s and 81 rad/s (7e-3 to 0.13 of the maxima). 1e-9 sits
# 2 500× above the first and 7e6× below the second: any change of the physics fails, a change of the
# summation order or of a library's last bit passes (that one is the in-process twins' business below).
REFERENCE_RTOL = 1e-9


def _reference_system(**kw):
    """300 grains in a box with a two-sided paddle body rotating at 30 rad/s, random velocities and
    spins: the run whose state after :data:`REFERENCE_STEPS` steps is stored in
    ``data/dem_rolling_none_reference.npz`` (pos, vel, omega, hist, and the provenance of the run that
    wrote it; :func:`write_reference` regenerates it: ``python -m tests.verification.test_dem_rolling``)."""
    rng = np.random.default_rng(7)
    n = 300
    rad = rng.uniform(0.003, 0.005, n)
    pos = []
    for iz in range(20):
        for iy in range(8):
            for ix in range(8):
                if len(pos) < n:
                    pos.append([0.006 + ix * 0.0115 + rng.uniform(-7e-4, 7e-4),
                                0.006 + iy * 0.0115 + rng.uniform(-7e-4, 7e-4), 0.006 + iz * 0.0125])
    pos = np.array(pos)
    vel = rng.normal(0, 1.0, (n, 3))
    om = rng.normal(0, 20, (n, 3))
    walls = box_walls((0, 0, 0), (0.0935, 0.0935, 1.0), 0.5, 0.3)
    walls.append(Wall("paddle", (0.05, 0.05, 0.02475), (0, 0, 1), 0.4, two_sided=True, u=(1, 0, 0), v=(0, 1, 0),
                      umin=-0.02, umax=0.02, vmin=-0.01, vmax=0.01, body=0, motion="rotation", axis=(1, 0, 0),
                      omega=30.0, centre=(0.05, 0.05, 0.02475)))
    return System(pos, rad, density=2650.0, kn=4e5, ks=1e5, beta=0.3, mu=0.5, walls=walls, gravity=(0, 0, -9.81),
                  dt=2e-6, skin=0.002, vel=vel, omega=om, **kw)


def write_reference(path=REFERENCE):
    """Store the reference run's state with the environment and commit that made it (a deliberate change
    of the DEM's physics regenerates it; say why in the commit)."""
    from granbench.cases.environment import describe
    from granbench.cases.results import git_commit
    s = _reference_system()
    s.step(REFERENCE_STEPS)
    prov = dict(describe(), steps=REFERENCE_STEPS, git_commit=git_commit())
    np.savez_compressed(path, provenance=np.array(json.dumps(prov)),
                        **{k: getattr(s.state, k) for k in ("pos", "vel", "omega", "hist")})


def test_model_none_reproduces_the_stored_reference_within_its_tolerance():
    """The stored state of the reference run (made on another machine, maybe with other library versions)
    reproduced to :data:`REFERENCE_RTOL` of each field's largest magnitude — not bit for bit: bitwise
    comparisons are only between runs of one test session (the twins below; tests/unit/test_cpu_targets.py
    for two CPU targets). The contact history (tangential springs, 3e-6 m at most) gets the same relative
    tolerance on its own scale."""
    s = _reference_system()
    s.step(REFERENCE_STEPS)
    with np.load(REFERENCE, allow_pickle=False) as ref:
        made_by = json.loads(str(ref["provenance"]))
        for k in ("pos", "vel", "omega", "hist"):
            a, b = getattr(s.state, k), ref[k]
            assert a.shape == b.shape, (k, a.shape, b.shape)
            tol = REFERENCE_RTOL * np.abs(b).max()
            err = float(np.abs(a - b).max())
            assert err <= tol, (f"{k}: max |now − stored| = {err:.3g} > {tol:.3g} (stored by {made_by.get('git_commit')} "
                                f"on {made_by.get('env_cpu_model')}, numba {made_by.get('env_numba')})")


def test_zero_mu_r_is_bitwise_model_none():
    """μ_r = 0 with either model runs the rolling code (torque ±0, type-C springs rescaled to 0) and
    gives the "none" state bit for bit: the rolling couple adds ±0.0 to the torque sums."""
    runs = {}
    for model in ("none", "constant_torque", "elastic_plastic"):
        s = _reference_system(rolling_model=model)
        s.step(3000)
        runs[model] = {k: getattr(s.state, k).copy() for k in ("pos", "vel", "omega", "hist")}
        if model == "elastic_plastic":
            assert s.state.rhist.shape == s.state.hist.shape and not np.abs(s.state.rhist).any()
    for model in ("constant_torque", "elastic_plastic"):
        for k, a in runs["none"].items():
            assert np.array_equal(a, runs[model][k]), (model, k)


# ------------------------------------------------------------------ history: rebuilds, checkpoints, seam
def test_type_c_springs_survive_rebuilds_checkpoints_and_the_periodic_seam(tmp_path):
    """(1) save_state / load_state continue a type-C run bit for bit (the rolling springs are part of
    the state); (2) a grain rolling on a plane across the seam of a periodic box keeps its rolling
    spring (wall history, per grain) and a rolling pair keeps its pair spring across the seam and
    the neighbour rebuilds: the run equals one far from any seam to the rounding of the overlaps."""
    a = _reference_system(rolling_model="elastic_plastic", rolling_friction=0.1, rolling_damping=0.3)
    a.step(3000)
    solver.save_state(a, tmp_path / "c.npz")
    a.step(2000)
    b = _reference_system(rolling_model="elastic_plastic", rolling_friction=0.1, rolling_damping=0.3)
    solver.load_state(b, tmp_path / "c.npz")
    b.step(2000)
    assert a.scalars["rebuilds"] > 5 and np.abs(a.state.rhist).max() > 0
    for k in ("pos", "vel", "omega", "hist", "rhist", "whist_roll"):
        assert np.array_equal(getattr(a.state, k), getattr(b.state, k)), k

    def rolling_pair(x0, period):
        # two spheres one on top of the other on a plane, rolling along +x together (the pair contact
        # is vertical), the lower one held down by the upper one's weight
        pos = np.array([[x0, 0.0, R - 2 * M * G / KN], [x0, 0.0, 3 * R - 2 * M * G / KN - M * G / KN]])
        vel = np.array([[0.3, 0.0, 0.0], [0.3, 0.0, 0.0]])
        om = np.array([[0.0, 0.3 / R, 0.0], [0.0, 0.2 / R, 0.0]])
        return System(pos, np.full(2, R), density=RHO, cpar=_cpar(), walls=[Wall("base", (0, 0, 0), (0, 0, 1), 0.5)],
                      gravity=(0, 0, -G), dt=DT, skin=0.2 * R, vel=vel, omega=om, rolling_model="elastic_plastic",
                      rolling_friction=MU_R, rolling_damping=0.3, periodic_x=(0.0, period), nchunk=1)

    L = 0.1
    p, q = rolling_pair(L - 0.001, L), rolling_pair(5.0 + L - 0.001, 10.0)
    crossed = False
    for _ in range(30):
        p.step(100)
        q.step(100)
        crossed |= p.state.pos[:, 0].max() < 0.05
        dx = np.mod(p.state.pos[:, 0] - q.state.pos[:, 0] + 5.0, L)
        dx = np.where(dx > L / 2, dx - L, dx)
        assert np.abs(dx).max() < 1e-12
        # the overlaps (~1e-7 m) are differences of positions near 0.1 m and 5.1 m: their rounding
        # differs by ~1e-15 m, 1e-8 of δ, and so do the normal forces and the limits μ_r R* F_n
        for k in ("vel", "omega", "rhist", "whist_roll"):
            np.testing.assert_allclose(getattr(p.state, k), getattr(q.state, k), rtol=0, atol=1e-6 * max(1e-30, np.abs(getattr(q.state, k)).max()))
    assert crossed and np.abs(q.state.rhist).max() > 0 and np.abs(q.state.whist_roll).max() > 0


# ------------------------------------------------------------------ case files
def _case(tmp_path, lines):
    text = (LIB / "chute_40.toml").read_text()
    old = "rolling_friction = 0.0       # spheres free to rotate, as in the paper\n"
    assert old in text
    p = tmp_path / "roll.toml"
    p.write_text(text.replace(old, "".join(f"{x}\n" for x in lines)))
    return p


def test_rolling_case_keys(tmp_path):
    c = load_case(str(_case(tmp_path, ['rolling_model = "elastic_plastic"', "rolling_friction = 0.1",
                                       "rolling_damping = 0.3"])))
    assert (c.contact.rolling_model, c.contact.rolling_friction, c.contact.rolling_damping) == (
        "elastic_plastic", 0.1, 0.3)
    conv = solver.contact_convention(c.contact)
    assert "type C" in conv and "no rolling resistance" not in conv
    c = load_case(str(_case(tmp_path, ['rolling_model = "constant_torque"', "rolling_friction = 0.1"])))
    assert "type A" in solver.contact_convention(c.contact)
    # the library cases keep free rotation and their convention text
    lib = load_case("chute_40")
    assert solver.contact_convention(lib.contact) == solver.CONTACT_CONVENTION


@pytest.mark.parametrize("lines,key,value,needle", [
    (["rolling_friction = 0.1"], "contact.rolling_friction", 0.1, "contact.rolling_model"),
    (['rolling_model = "constant_torque"'], "contact.rolling_friction", 0.0, "must be > 0"),
    (['rolling_model = "elastic_plastic"', "rolling_friction = 0.1"], "contact.rolling_damping", None, "required"),
    (['rolling_model = "constant_torque"', "rolling_friction = 0.1", "rolling_damping = 0.3"],
     "contact.rolling_damping", 0.3, "elastic_plastic"),
    (['rolling_model = "elastic_plastic"', "rolling_friction = 0.1", "rolling_damping = 1.0"],
     "contact.rolling_damping", 1.0, "1"),
    (['rolling_model = "spring"', "rolling_friction = 0.1"], "contact.rolling_model", "spring", "elastic_plastic"),
    (['rolling_model = "constant_torque"', "rolling_friction = -0.1"], "contact.rolling_friction", -0.1, "0"),
])
def test_rolling_case_errors_name_key_value_and_file(tmp_path, lines, key, value, needle):
    p = _case(tmp_path, lines)
    with pytest.raises(CaseError) as ei:
        load_case(str(p))
    err = ei.value
    assert err.key == key and str(p) in str(err) and needle in str(err)
    if value is not None:
        assert err.value == value


if __name__ == "__main__":   # regenerate data/dem_rolling_none_reference.npz (a deliberate physics change)
    write_reference()
    print(f"wrote {REFERENCE}")
