"""DEM verification: one sphere on a plane (issue 7, tests 2, 3 and 4)."""

import math

import numpy as np
import pytest

from granbench.cases.derived import (G, contact_duration_clamped, rolling_acceleration, sliding_acceleration,
                           slip_time_on_flat)
from granbench.dem.system import System, Wall

RHO = 2650.0
KN = 4.0e5
KS = 1.0e5
R = 0.00705
M = RHO * 4.0 / 3.0 * math.pi * R ** 3
DT = contact_duration_clamped(KN, M, 0.3) / 40


def _sphere(theta_deg, mu, lock_rotation=False, vel=(0.0, 0.0, 0.0), beta=0.3):
    th = math.radians(theta_deg)
    g = np.array([G * math.sin(th), 0.0, -G * math.cos(th)])
    delta0 = M * G * math.cos(th) / KN            # static overlap: starts in equilibrium normally
    pos = np.array([[0.0, 0.0, R - delta0]])
    base = Wall("base", (0, 0, 0), (0, 0, 1), mu)
    return System(pos, np.array([R]), density=RHO, kn=KN, ks=KS, beta=beta, mu=0.5, walls=[base],
                  gravity=g, dt=DT, skin=0.2 * R, vel=np.array([vel]), lock_rotation=lock_rotation)


def test_sphere_at_rest_base_force_equals_weight():
    s = _sphere(0.0, 0.466)
    s.state.pos[0, 2] += 0.3 * M * G / KN        # start a little off equilibrium: it must settle
    s.step(20000)
    s.take_wall_impulse()
    s.step(2000)
    imp, _, t, _ = s.take_wall_impulse()
    f = imp[0] / t                                 # force BY the sphere ON the base, N
    # a damped (β = 0.3) oscillation of period ~40 dt decays by e^-(βω t) ≈ 0 after
    # 20000 steps: what remains is rounding, so rtol 1e-9 on m g
    assert f[2] == pytest.approx(-M * G, rel=1e-9)
    assert abs(f[0]) < 1e-12 and abs(f[1]) < 1e-12


def _fit_acc(s, nsteps, every=50):
    t, v = [], []
    for _ in range(nsteps // every):
        s.step(every)
        t.append(s.time)
        v.append(s.state.vel[0, 0])
    return np.polyfit(t, v, 1)[0]


def test_incline_locked_rotation_slides():
    th, mu = 30.0, 0.3
    s = _sphere(th, mu, lock_rotation=True)
    a = _fit_acc(s, 8000)
    # sliding from rest: the tangential spring reaches the Coulomb cap within a
    # few steps and then F_t = μ F_n exactly, F_n = m g cos θ (start in normal
    # equilibrium): the only error is the initial loading transient of the fit,
    # measured ~1e-5, so rtol 1e-4.
    assert a == pytest.approx(sliding_acceleration(math.radians(th), mu), rel=1e-4)
    assert s.state.omega.max() == 0.0


def test_incline_free_rotation_rolls():
    th, mu = 30.0, 0.3                             # μ ≥ (2/7) tan θ = 0.165: rolls
    assert mu >= 2.0 / 7.0 * math.tan(math.radians(th))
    s = _sphere(th, mu)
    a = _fit_acc(s, 8000)
    # rolling without slip held by the tangential spring: it oscillates about the
    # static value (period 2π/√(3.5 k_s/m) ≈ 30 dt) and is damped by β; the fit
    # over 8000 steps averages that out — measured deviation ~1e-5, rtol 1e-3.
    assert a == pytest.approx(rolling_acceleration(math.radians(th), mu), rel=1e-3)
    assert a == pytest.approx(5.0 / 7.0 * G * 0.5, rel=1e-3)
    # rolls: contact point at rest, v = ω r
    v, w = s.state.vel[0, 0], s.state.omega[0, 1]
    assert w * R == pytest.approx(v, rel=1e-3)


def test_incline_free_rotation_slides_when_mu_small():
    th, mu = 30.0, 0.1                             # μ < (2/7) tan θ: slides and spins up
    s = _sphere(th, mu)
    a = _fit_acc(s, 8000)
    assert a == pytest.approx(rolling_acceleration(math.radians(th), mu), rel=1e-3)


def test_slip_on_flat_ends_at_2v0_over_7mug():
    v0, mu = 1.0, 0.3
    s = _sphere(0.0, mu, vel=(v0, 0.0, 0.0))
    ts = slip_time_on_flat(v0, mu)
    t_prev, slip_prev, t_end = 0.0, v0, None
    while s.time < 2 * ts:
        s.step(1)
        slip = s.state.vel[0, 0] - R * s.state.omega[0, 1]   # contact-point speed
        if t_end is None and slip <= 0.0:
            t_end = t_prev + (s.time - t_prev) * slip_prev / (slip_prev - slip)
        t_prev, slip_prev = s.time, slip
    # slip decelerates linearly at 3.5 μ g until the spring catches it; located by
    # interpolation between steps (dt/ts ≈ 3e-4): rtol 1e-3
    assert t_end == pytest.approx(ts, rel=1e-3)
    s.step(4000)
    # then rolls at 5/7 v0 (no rolling resistance); the residual spring
    # oscillation is damped away: rtol 1e-3
    assert s.state.vel[0, 0] == pytest.approx(5.0 / 7.0 * v0, rel=1e-3)
    assert R * s.state.omega[0, 1] == pytest.approx(5.0 / 7.0 * v0, rel=1e-3)


def _panel(mu=0.0):
    """Retaining-wall-like panel at x = 0.1: grains on the x < 0.1 side, 0 ≤ z ≤ 0.05, |y| ≤ 0.05."""
    return Wall("retaining", (0.1, 0.0, 0.0), (-1, 0, 0), mu, u=(0, 1, 0), v=(0, 0, 1),
                umin=-0.05, umax=0.05, vmin=0.0, vmax=0.05)


def test_sphere_on_panel_top_edge_is_held_by_the_edge():
    """A sphere resting on the top edge of a bounded panel touches the edge, not the face.

    Centre 0.6 r upstream of the wall plane and 0.6 r above its top edge: the
    closest panel point is the edge point (0.1, 0, 0.05), at distance
    √(0.6² + 0.6²) r, so the overlap is r (1 − 0.849) and the force on the
    sphere (static, no velocity: spring only) is k_n δ along (centre − edge)/|…|.
    Exact up to round-off (1e-12). The earlier face-only rule gave no force
    here and then an overlap of ≈ 0.4 r once the centre dropped below the top.
    """
    c = np.array([0.1 - 0.6 * R, 0.0, 0.05 + 0.6 * R])
    s = System(c[None, :], np.array([R]), density=RHO, kn=KN, ks=KS, beta=0.3, mu=0.5, walls=[_panel()],
               gravity=(0.0, 0.0, 0.0), dt=DT, skin=0.2 * R)
    s.step(1)
    imp, _, t, _ = s.take_wall_impulse()
    f_wall = imp[0] / t
    d = c - np.array([0.1, 0.0, 0.05])
    dist = np.linalg.norm(d)
    expected_on_sphere = KN * (R - dist) * d / dist
    np.testing.assert_allclose(-f_wall, expected_on_sphere, rtol=2e-2)  # one step of motion: ~dt² k/m ≈ 1 %
    assert f_wall[0] > 0 and f_wall[2] < 0  # pushed downstream and down by the grain


def test_sphere_beside_panel_face_and_past_its_end():
    """Face contact inside the panel; nothing beyond the panel's side edge + r, nothing behind its face."""
    for centre, touches in (((0.1 - 0.8 * R, 0.0, 0.02), True),          # on the face
                            ((0.1 - 0.8 * R, 0.05 + 1.2 * R, 0.02), False),  # past the side edge
                            ((0.1 + 0.8 * R, 0.0, 0.02), False)):        # behind the face (one-sided)
        s = System(np.array([centre]), np.array([R]), density=RHO, kn=KN, ks=KS, beta=0.3, mu=0.5,
                   walls=[_panel()], gravity=(0.0, 0.0, 0.0), dt=DT, skin=0.2 * R)
        s.step(1)
        imp, _, t, _ = s.take_wall_impulse()
        assert (np.abs(imp[0]).max() > 0) == touches, centre
