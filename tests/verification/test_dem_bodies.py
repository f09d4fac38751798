"""DEM with moving bodies (issue 17): analytic checks and a slow twin.

* the kernel's body contacts (rotating blades, a rotating cylinder shell, a translating plane)
  against the plain twin :func:`dem.reference.body_contacts`;
* a sphere with locked rotation on the inside of a slowly turning drum is carried until the
  contact angle from the bottom reaches atan μ, then slides back; a sphere free to roll is not
  carried (it rolls in place near the bottom);
* a rotating blade hitting a sphere at rest: the rebound speed relative to the blade is e_n
  times the approach speed;
* the drum:small case: moment balance (steady drive torque = M g x_cm), power = ω × drive torque,
  and the impulse the drum gives the grains = their momentum change − gravity's impulse.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from granbench.cases import bodies as B
from granbench.cases.derived import G, contact_parameters, viscoelastic_normal
from granbench.cases.loader import load_case
from granbench.dem import reference
from granbench.dem.solver import body_walls
from granbench.dem.system import System, Wall

RHO = 2400.0


def _system(pos, radius, walls, *, kn, ks, beta, mu=0.5, gravity=(0.0, 0.0, 0.0), dt=1e-5, lock=False, vel=None):
    return System(np.asarray(pos, float), np.asarray(radius, float), density=RHO, kn=kn, ks=ks, beta=beta, mu=mu,
                  walls=walls, gravity=gravity, dt=dt, skin=0.5 * float(np.max(radius)), lock_rotation=lock, vel=vel)


def test_body_contacts_match_the_plain_twin():
    """Forces, torques, body force/torque/power of the compiled wall loop = the twin, at a time when
    the mixer's blades have turned and are ramping up, for grains touching blades (both faces and
    edges), the vessel shell and its floor. Tolerance 1e-12 relative: the same arithmetic, in a
    different order."""
    case = load_case("mixer:small")
    walls = body_walls(case)
    t = 0.65                                    # during the ramp: ω·s(t) and a turned pose
    rng = np.random.default_rng(3)
    r = 0.0015
    pos = []
    blades = [p for p in B.primitives(case) if p.body == 1]
    b = case.body("blades")
    ang = b.angular_velocity_rad_s * B.travel(t, b.start_time_s, b.ramp_time_s)
    for k, p in enumerate(blades):                # one grain on each face of each blade, one on its tip edge
        u = B.rotate(p.u, np.zeros(3), b.axis, ang)
        nrm = B.rotate(p.normal, np.zeros(3), b.axis, ang)
        base = B.rotate(p.point, np.zeros(3), b.axis, ang)
        for side, along in ((1.0, 0.006), (-1.0, 0.011)):   # the two faces, apart from each other
            pos.append(base + along * u + (0.002 + 0.001 * k) * B.unit(b.axis) + side * (r - 2e-4) * nrm)
        pos.append(base + (p.lim[1] + r - 3e-4) * u + 0.006 * B.unit(b.axis))
    for phi in rng.uniform(0, 2 * math.pi, 4):   # on the vessel shell, high above the blades
        R = case.body("vessel").radius_m
        pos.append([(R - r + 2e-4) * math.cos(phi), (R - r + 2e-4) * math.sin(phi), 0.03 + 0.005 * phi])
    pos.append([0.0, 0.012, r - 1e-4])            # on the floor, clear of the blades
    pos = np.array(pos)
    vel = rng.normal(0.0, 0.05, pos.shape)
    om = rng.normal(0.0, 5.0, pos.shape)
    rad = np.full(len(pos), r)
    kn, ks, beta = 200.0, 100.0, 0.3
    s = _system(pos, rad, walls, kn=kn, ks=ks, beta=beta, vel=vel)
    s.state.omega[:] = om
    s.scalars["time"] = t
    s.take_wall_impulse()
    s.compute_forces(dt_hist=0.0, acc_weight=1.0)
    imp, _, _, _, timp, work = s.take_wall_impulse(moments=True)
    F, T, WF, WT, WP = reference.body_contacts(pos, vel, om, rad, s.state.mass, walls, t, kn, ks, beta)
    # the compiled forces include the (zero) gravity and no pair contacts (the grains are apart)
    assert s.state.pair_i.shape[0] == 0 or np.all(np.linalg.norm(
        pos[s.state.pair_i] - pos[s.state.pair_j], axis=1) > 2 * r)
    touching = np.linalg.norm(F, axis=1) > 0
    assert touching.sum() >= 12, "most planted grains must touch a body"
    scale = np.abs(F).max()
    assert np.allclose(s.state.force, F, rtol=1e-12, atol=1e-12 * scale)
    assert np.allclose(s.state.torque, T, rtol=1e-12, atol=1e-12 * scale * r)
    assert np.allclose(imp, WF, rtol=1e-12, atol=1e-12 * scale)
    assert np.allclose(timp, WT, rtol=1e-12, atol=1e-12 * scale * 0.02)
    assert np.allclose(work, WP, rtol=1e-12, atol=1e-12 * scale * 0.01)
    assert np.abs(WP[2:]).max() > 0, "the moving blades must do work"


def _drum_wall(R, omega, mu, start=0.0, ramp=0.0):
    return Wall("drum", (0.0, -0.05, 0.0), (0.0, 1.0, 0.0), mu, u=(1.0, 0.0, 0.0), v=(0.0, 0.0, 1.0),
                umin=0.0, umax=0.1, shape="cylinder", radius=R, motion="rotation", axis=(0.0, 1.0, 0.0),
                omega=omega, centre=(0.0, 0.0, 0.0), start=start, ramp=ramp)


def _angle_from_bottom(p):
    """Angle (deg) of the centre about the y axis, measured from the bottom (−z), positive toward −x."""
    return math.degrees(math.atan2(-p[0], -p[2]))


@pytest.mark.parametrize("mu", [0.3, 0.6])
def test_locked_sphere_is_carried_up_to_atan_mu(mu):
    """Rotation locked: the sphere sticks to the wall (its centre moves at the wall's speed ωR, so it
    turns about the axis at ωR/(R − r)) until
    m g sin θ = μ m g cos θ, i.e. θ_s = atan μ, then slides. Quasi-static: ω²R/g = 1e-4 (the
    centripetal term shifts θ_s by about that fraction), t_c ≈ 1 ms ≪ the climb time. After the
    onset the sphere still moves up at the wall's speed ωR and decelerates as an oscillator
    about θ_s, (R − r) δ'' = −g (cos θ_s + μ sin θ_s) δ, so it overshoots by
    ωR/((R − r) Ω) with Ω = √(g (cos θ_s + μ sin θ_s)/(R − r)) (0.58° for μ = 0.3), then
    slides back and forth about θ_s (stick-slip).
    Tolerances: onset 0.15° (sampling every 2 ms ≈ 0.011° of wall travel, the tangential
    spring's stretch μ m g/k_s ≈ 2 µm on R = 0.1 m), overshoot within 15 % of ω/Ω."""
    R, r = 0.1, 0.005
    omega = math.sqrt(1e-4 * G / R)
    s = _system([[0.0, 0.0, -(R - r) + 1e-5]], [r], [_drum_wall(R, omega, mu, start=0.2)], kn=1e4, ks=1e4, beta=0.3,
                gravity=(0.0, 0.0, -G), dt=2e-5, lock=True)
    ts = math.atan(mu)
    Omega = math.sqrt(G * (math.cos(ts) + mu * math.sin(ts)) / (R - r))
    t_end = 0.2 + ts * (R - r) / (omega * R) + 2.0 * math.pi / Omega   # the climb, then one slip period
    angles, rates = [], []
    while s.time < t_end:
        s.step(100)
        x, v = s.state.pos[0], s.state.vel[0]
        angles.append(_angle_from_bottom(x))
        rates.append((x[2] * v[0] - x[0] * v[2]) / (x[0] ** 2 + x[2] ** 2))   # dφ/dt, rad/s
    angles, rates = np.array(angles), np.array(rates)
    carried_rate = omega * R / (R - r)
    carried = np.flatnonzero(np.abs(rates - carried_rate) < 0.001 * carried_rate)
    assert len(carried) > 100, "the sphere must be carried with the wall first"
    onset = carried[-1] if np.all(np.diff(carried[len(carried) // 2:]) == 1) else carried[len(carried) // 2:][
        np.argmax(np.diff(carried[len(carried) // 2:]) > 1)]
    assert angles[onset] == pytest.approx(math.degrees(ts), abs=0.15)
    assert angles.max() - math.degrees(ts) == pytest.approx(math.degrees(carried_rate / Omega), rel=0.15)
    k = int(np.argmax(angles))
    assert angles[k:].min() < angles.max() - 0.05, "after the overshoot the sphere slides back"


def test_free_sphere_rolls_in_place_instead_of_climbing():
    """Free rotation: the wall spins the sphere up through friction; with no rolling resistance a
    steadily spinning sphere needs no tangential force, so it is not carried: it rocks near the
    bottom with an amplitude of the order of (2/7) ωR / Ω (Ω = √(5g/(7(R−r))), the rolling
    pendulum frequency) ≈ 0.2° here, far below atan μ = 16.7°. Bound: 1.5°."""
    R, r, mu = 0.1, 0.005, 0.3
    omega = math.sqrt(1e-4 * G / R)
    s = _system([[0.0, 0.0, -(R - r) + 1e-5]], [r], [_drum_wall(R, omega, mu, start=0.2)], kn=1e4, ks=1e4,
                beta=0.3, gravity=(0.0, 0.0, -G), dt=2e-5)
    angles = []
    while s.time < 3.5:
        s.step(500)
        angles.append(_angle_from_bottom(s.state.pos[0]))
    assert np.abs(angles).max() < 1.5
    # and it rolls on the wall without slip: its contact point moves with the wall (the spin itself
    # rocks with the centre, ω_s r = ωR − v_centre)
    x, v, w = s.state.pos[0], s.state.vel[0], s.state.omega[0]
    n = x / np.linalg.norm(x)
    v_contact = v + np.cross(w, r * n)
    v_wall = np.cross([0.0, omega, 0.0], x + r * n)
    assert np.linalg.norm(v_contact - v_wall) < 0.02 * omega * R


def test_blade_hit_restitutes_the_relative_normal_speed():
    """A frictionless blade turning about z at ω hits a sphere at rest (no gravity) at radius ρ:
    relative to the blade the sphere leaves at e_n times the approach speed ωρ (visco-elastic form,
    e_n exact for m_eff = m with the clamped force). Speeds are taken just before the first and
    just after the last step in contact. The blade turns by ω t_c = 2e-3 rad during the contact
    (the centrifugal and Coriolis terms of the blade's frame change the relative normal speed by
    ~ω²ρ t_c/(ωρ) = ω t_c): tolerance 1 %."""
    t_c, e = 1e-4, 0.5
    w2, beta = viscoelastic_normal(t_c, e)
    r, rho = 0.001, 0.02
    m = RHO * 4.0 / 3.0 * math.pi * r ** 3
    omega = 20.0
    blade = Wall("blade", (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 0.0, u=(1.0, 0.0, 0.0), v=(0.0, 0.0, 1.0),
                 umin=0.0, umax=0.05, vmin=-0.01, vmax=0.01, two_sided=True, motion="rotation",
                 axis=(0.0, 0.0, 1.0), omega=omega, centre=(0.0, 0.0, 0.0))
    # sphere just ahead of the blade (at angle φ0 from it, counter-clockwise = the blade's way)
    phi0 = 0.15
    pos = [[rho * math.cos(phi0), rho * math.sin(phi0), 0.0]]
    s = System(np.array(pos), np.array([r]), density=RHO, kn=w2 * m, ks=0.5 * w2 * m, beta=beta, mu=0.0,
               walls=[blade], gravity=(0.0, 0.0, 0.0), dt=t_c / 200, skin=r)
    t_hit = (phi0 - math.asin(r / rho)) / omega
    s.step(int(0.9 * t_hit / s.dt))

    def normal_speed():
        """Speed of the sphere relative to the blade along the blade's normal, at the blade point
        closest to the sphere's centre (m/s); positive: moving away from the blade's front."""
        x, v = s.state.pos[0], s.state.vel[0]
        phi_b = omega * s.time
        ub = np.array([math.cos(phi_b), math.sin(phi_b), 0.0])
        nb = np.array([-math.sin(phi_b), math.cos(phi_b), 0.0])
        v_blade = omega * np.cross([0.0, 0.0, 1.0], (x @ ub) * ub)
        return (v - v_blade) @ nb

    def touching():
        s.take_wall_impulse()
        s.compute_forces(dt_hist=0.0, acc_weight=1.0)
        return np.linalg.norm(s.take_wall_impulse()[0][0]) > 0

    while not touching():
        approach = -normal_speed()
        s.step(1)
    steps = 0
    while touching():
        s.step(1)
        steps += 1
    rebound = normal_speed()
    assert steps * s.dt == pytest.approx(t_c, rel=0.02)   # the visco-elastic form's contact time
    assert rebound / approach == pytest.approx(e, rel=0.01)


@pytest.fixture(scope="module")
def drum_small(tmp_path_factory):
    from granbench.dem.solver import run
    from granbench.cases.results import read_result
    out = tmp_path_factory.mktemp("drum") / "dem.h5"
    return read_result(run(load_case("drum:small"), out))


def _window(r):
    b = r.case.body("drum")
    t = r.time_s
    t0 = b.start_time_s + b.ramp_time_s + 0.25 * (t[-1] - b.start_time_s - b.ramp_time_s)
    return t > t0


def test_drum_steady_torque_is_the_moment_balance(drum_small):
    """Over the steady window the bed's angular momentum does not grow: the torque the grains put on
    the drum (y component) equals gravity's torque on the bed, Σ m g (x − x_axis) = M g x_cm. The
    interval-mean torque fluctuates (avalanches); the balance must hold within that measured
    standard deviation (of the rows), and the lifted bed sits on the rising side (x_cm < 0)."""
    r = drum_small
    m = _window(r)
    tau = r.timeseries["body_drum_torque_Nm"][m, 1]
    snaps = [s for s in r.snapshots if s.time_s >= r.time_s[m][0]]
    bal = np.array([G * float(np.sum(s["mass_kg"] * s["position_m"][:, 0])) for s in snaps])
    assert bal.mean() < 0 and tau.mean() < 0
    assert abs(tau.mean() - bal.mean()) <= tau.std(), (tau.mean(), tau.std(), bal.mean())
    # before the drum turns (settled, symmetric bed) the torque is ≈ 0 relative to M g R
    M = float(r.snapshots[0]["mass_kg"].sum())
    rest = (r.time_s > 0.45) & (r.time_s < 0.6)
    assert np.abs(r.timeseries["body_drum_torque_Nm"][rest, 1]).max() < 0.01 * M * G * 0.05


def test_drum_power_is_omega_times_drive_torque(drum_small):
    """Both come from the same contact forces and points: P = Σ F·(ω â × r) = −ω τ·â, exact to
    rounding where the speed is constant (after the ramp)."""
    r = drum_small
    b = r.case.body("drum")
    m = r.time_s > b.start_time_s + b.ramp_time_s + 0.01
    tau = r.timeseries["body_drum_torque_Nm"][m, 1]
    P = r.timeseries["body_drum_power_W"][m]
    assert np.allclose(P, -b.angular_velocity_rad_s * tau, rtol=1e-9, atol=1e-12)


def test_drum_impulse_balances_the_momentum_change(drum_small):
    """The impulse the drum gives the grains, −Σ F_row Δt, equals their momentum change minus
    gravity's impulse M g T (grain–grain forces cancel). The rows accumulate dt·F at each step's
    end, velocity Verlet averages the two ends: they differ by dt/2 (F_0 − F_N), ≈ dt·M g here,
    so the tolerance is 10 dt M g."""
    r = drum_small
    t = r.time_s
    F = r.timeseries["body_drum_force_N"]
    J = -(F[1:] * np.diff(t)[:, None]).sum(axis=0)
    s0, s1 = r.snapshots[0], r.snapshots[-1]
    assert s1.time_s == pytest.approx(t[-1])
    M = float(s0["mass_kg"].sum())
    dp = (s1["mass_kg"][:, None] * s1["velocity_m_s"]).sum(0) - (s0["mass_kg"][:, None] * s0["velocity_m_s"]).sum(0)
    expected = dp - M * np.array([0.0, 0.0, -G]) * (t[-1] - t[0])
    assert np.abs(J - expected).max() <= 10 * r.attrs["dt_s"] * M * G
    assert r.timeseries["mass_lost_kg"][-1] == 0.0


def test_contact_parameters_of_the_drum_give_t_c_and_e_n():
    """Per-contact conversion as the solver uses it (cases.derived.contact_parameters): for a grain
    pair and a grain against the drum, k_n/m_eff and β are those of (t_c, e_n)."""
    c = load_case("drum:small")
    p = contact_parameters(c.contact)
    w2, beta = viscoelastic_normal(1e-3, 0.3)
    assert p["kn_m"][0, 0] == pytest.approx(w2) and p["gn"][0, 0] == pytest.approx(2 * beta)
