"""The sphere body kind (issue 26 item 3): a rigid sphere obstacle, fixed or moving.

* the kernel's sphere contacts (rotating about an off-centre axis, translating) = the plain twin
  :func:`dem.reference.body_contacts`;
* a grain hitting a large fixed sphere head-on rebounds with the clamped linear law's restitution
  (as against a plane: m_eff = m) after its contact duration;
* a grain with locked rotation resting near the top of a sphere that turns about the vertical axis
  is carried round with it;
* a case file with a sphere body: the loader, the t = 0 overlap check, the report's description,
  the speed limit's reach, the MPM refusal; grains poured on it come to rest with the sphere and
  the floor carrying their weight.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from granbench.cases import bodies as B
from granbench.cases import limits
from granbench.cases.derived import G, contact_duration_clamped, restitution_clamped
from granbench.cases.loader import CaseError, load_case
from granbench.dem import reference
from granbench.dem.solver import body_walls
from granbench.dem.system import System, Wall

RHO = 2400.0


def _sphere(R, at=(0.0, 0.0, 0.0), mu=0.5, **motion):
    return Wall("ball", at, (0.0, 0.0, 1.0), mu, u=(1.0, 0.0, 0.0), v=(0.0, 1.0, 0.0), shape="sphere",
                radius=R, body=0, **motion)


def _system(pos, r, walls, *, kn=1e4, ks=5e3, beta=0.3, mu=0.5, gravity=(0.0, 0.0, 0.0), dt=1e-5, lock=False,
            vel=None):
    pos = np.atleast_2d(np.asarray(pos, float))
    return System(pos, np.full(len(pos), r), density=RHO, kn=kn, ks=ks, beta=beta, mu=mu, walls=walls,
                  gravity=gravity, dt=dt, skin=0.5 * r, lock_rotation=lock, vel=vel)


@pytest.mark.parametrize("motion", [
    dict(motion="rotation", axis=(0.3, 0.2, 0.93), omega=3.0, centre=(0.004, -0.002, 0.001), start=0.1, ramp=0.4),
    dict(motion="translation", velocity=(0.2, -0.1, 0.05), start=0.0, ramp=0.3),
])
def test_sphere_contacts_match_the_plain_twin(motion):
    """Force and torque on each grain and the body's force, torque about its centre and power, at a
    time during the ramp (moved pose, partial speed), for grains all round the sphere: the kernel =
    the twin to 1e-12 relative (the same arithmetic in another order)."""
    R, r, t = 0.02, 0.003, 0.3
    w = _sphere(R, **motion)
    rng = np.random.default_rng(5)
    # the sphere's centre at t (the twin's formulas)
    if motion["motion"] == "rotation":
        ang = motion["omega"] * B.travel(t, motion["start"], motion["ramp"])
        c_t = B.rotate(np.zeros(3), np.asarray(motion["centre"]), motion["axis"], ang)
    else:
        c_t = np.asarray(motion["velocity"]) * B.travel(t, motion["start"], motion["ramp"])
    k = np.arange(12) + 0.5                           # a Fibonacci lattice: directions ≈ 0.9 rad apart, no pair touches
    polar, azim = np.arccos(1.0 - 2.0 * k / 12), math.pi * (1.0 + math.sqrt(5.0)) * k
    dirs = np.c_[np.sin(polar) * np.cos(azim), np.sin(polar) * np.sin(azim), np.cos(polar)]
    gaps = np.r_[rng.uniform(-0.3, -0.01, 10), 0.05, 0.2] * r     # ten overlap, two just clear
    pos = c_t + dirs * (R + r + gaps)[:, None]
    vel = rng.normal(0.0, 0.05, pos.shape)
    om = rng.normal(0.0, 5.0, pos.shape)
    kn, ks, beta = 200.0, 100.0, 0.3
    s = _system(pos, r, [w], kn=kn, ks=ks, beta=beta, vel=vel)
    s.state.omega[:] = om
    s.state.whist[:] = 0.0      # the twin starts from fresh springs (the t = 0 evaluation may have set some at the cap)
    s.scalars["time"] = t
    s.take_wall_impulse()
    s.compute_forces(dt_hist=0.0, acc_weight=1.0)
    imp, _, _, _, timp, work = s.take_wall_impulse(moments=True)
    F, T, WF, WT, WP = reference.body_contacts(pos, vel, om, np.full(12, r), s.state.mass, [w], t, kn, ks, beta)
    assert s.state.pair_i.shape[0] == 0 or np.all(np.linalg.norm(
        pos[s.state.pair_i] - pos[s.state.pair_j], axis=1) > 2 * r)
    touching = np.linalg.norm(F, axis=1) > 0
    assert touching.sum() >= 8 and not touching[10:].any(), "the overlapping grains touch, the clear ones do not"
    scale = np.abs(F).max()
    assert np.allclose(s.state.force, F, rtol=1e-12, atol=1e-12 * scale)
    assert np.allclose(s.state.torque, T, rtol=1e-12, atol=1e-12 * scale * r)
    assert np.allclose(imp, WF, rtol=1e-12, atol=1e-12 * scale)
    assert np.allclose(timp, WT, rtol=1e-12, atol=1e-12 * scale * R)
    assert np.allclose(work, WP, rtol=1e-12, atol=1e-12 * scale * 0.1)
    assert abs(WP[0]) > 0, "the moving sphere does work"


def test_grain_rebounds_from_a_large_fixed_sphere_with_e_n():
    """Head-on impact at v0 = 0.5 m/s, no gravity, on a sphere ten times the grain's radius: the
    contact is the wall law with m_eff = m, so the rebound speed is e(β) v0 with
    e = restitution_clamped(β) and the contact lasts contact_duration_clamped. 400 steps per
    contact: the half-step dashpot's error ∝ dt is ≈ 1e-3 there (dem/README: 2e-4 at t_c/2000),
    hence rel 3e-3 on e; the duration is resolved to one step (2.5e-3 of t_c)."""
    R, r, v0, kn, beta = 0.05, 0.005, 0.5, 1e4, 0.3
    m = RHO * 4.0 / 3.0 * math.pi * r ** 3
    t_c = contact_duration_clamped(kn, m, beta)
    dt = t_c / 400
    s = _system([[0.0, 0.0, R + r + 2 * v0 * dt]], r, [_sphere(R)], kn=kn, ks=0.25 * kn, beta=beta, dt=dt,
                vel=[[0.0, 0.0, -v0]])
    steps, started = 0, False
    while True:
        s.step(1)
        touching = bool(np.any(s.state.force[0] != 0.0))     # the clamped law: the contact ends with its force
        if touching:
            started = True
            steps += 1
        elif started:
            break
        assert s.steps < 10_000
    assert s.state.vel[0, 2] / v0 == pytest.approx(restitution_clamped(beta), rel=3e-3)
    assert np.abs(s.state.vel[0, :2]).max() < 1e-12 * v0      # head-on: no tangential part
    assert steps * dt == pytest.approx(t_c, abs=2 * dt)


def test_locked_grain_is_carried_round_by_a_turning_sphere():
    """A grain with locked rotation rests on the sphere at 10° from its top (tan 10° = 0.18 < μ = 0.5)
    while the sphere turns about the vertical axis through its centre (ω = 2 rad/s from t = 0.1 s,
    ramp 0.2 s). Sticking, the grain (which cannot spin) moves at the surface's speed at the contact
    point, ω R sin θ, so its centre, at (R + r) sin θ from the axis, turns at ω R/(R + r) (as in a
    drum: tests/verification/test_dem_bodies.py), and it stays at its polar angle (the centripetal
    ω² ρ = 0.04 m/s² needs 0.5 % of the friction available). Tolerances: rate within 1e-3 averaged
    over the last 0.5 s (the tangential spring's stretch settles within a few contact times,
    ≈ 5 ms); polar angle within 0.2°."""
    R, r, omega, theta = 0.05, 0.005, 2.0, math.radians(10.0)
    d = R + r - 2e-5
    w = _sphere(R, mu=0.5, motion="rotation", axis=(0.0, 0.0, 1.0), omega=omega, centre=(0.0, 0.0, 0.0),
                start=0.1, ramp=0.2)
    s = _system([[d * math.sin(theta), 0.0, d * math.cos(theta)]], r, [w], kn=1e4, ks=5e3,
                gravity=(0.0, 0.0, -G), dt=2e-5, lock=True)
    phis, times, polars = [], [], []
    while s.time < 1.3:
        s.step(250)
        x = s.state.pos[0]
        phis.append(math.atan2(x[1], x[0]))
        times.append(s.time)
        polars.append(math.degrees(math.atan2(math.hypot(x[0], x[1]), x[2])))
    phis, times = np.unwrap(phis), np.array(times)
    late = times > 0.8
    rate = np.polyfit(times[late], phis[late], 1)[0]
    assert rate == pytest.approx(omega * R / (R + r), rel=1e-3)
    assert phis[-1] > 1.5, "it went round by more than 1.5 rad"
    assert max(abs(p - 10.0) for p in polars) < 0.2


CASE = """
name = "sphere_obstacle"
description = "A few grains poured on a fixed sphere above a floor"

[geometry]
kind = "bodies"
domain_lo_m = [-0.05, -0.05, -0.02]
domain_hi_m = [0.05, 0.05, 0.06]

[[bodies]]
name = "ball"
kind = "sphere"
point_m = [0.0, 0.0, 0.0]
radius_m = 0.01
friction = 0.5
{ball_extra}

[[bodies]]
name = "floor"
kind = "plane"
point_m = [0.0, 0.0, -0.006]
normal = [0.0, 0.0, 1.0]
friction = 0.5

[material]
grain_density_kg_m3 = 2400.0
porosity = 0.4
d50_m = 0.003
d_min_m = 0.003
d_max_m = 0.003
size_distribution = "uniform_number"

[contact]
contact_time_s = 1.0e-3
restitution_normal = 0.3
restitution_tangential = 0.3
friction_angle_deg = 26.565
rolling_model = "constant_torque"   # the grains stop rolling on the floor instead of leaving the domain
rolling_friction = 0.3

[preparation]
dem = "lattice"
lattice_lo_m = {lattice_lo}
lattice_hi_m = [0.006, 0.006, 0.02]
lattice_gap_m = 0.001
release = "gate"

[output]
timeseries_interval_s = 0.01
snapshot_interval_s = 0.1

[run]
end_time_s = 1.5
seed = 1
solvers = ["dem"]
solver_notes = "a DEM check of the sphere body kind"

[numerics.dem]
dt_safety = 0.05

[reference]
citation = "granbench issue 26: the sphere body kind"
measured = "nothing: the weight carried at rest"
"""


def _case_file(tmp_path, ball_extra="", lattice_lo="[-0.006, -0.006, 0.0115]"):
    p = tmp_path / "sphere_obstacle.toml"
    p.write_text(CASE.format(ball_extra=ball_extra, lattice_lo=lattice_lo))
    return str(p)


def test_sphere_body_case_loads_describes_and_is_refused_where_it_must(tmp_path):
    """The loader reads the sphere's keys (radius_m; axis only as a rotation axis), refuses a shape
    key it does not read and a grain overlapping it at t = 0 (naming the body), and the report's
    line, the speed limit's reach and the MPM refusal name it."""
    case = load_case(_case_file(tmp_path))
    ball = case.body("ball")
    assert B.describe_body(ball) == "sphere R 0.01 m centred at (0.0, 0.0, 0.0) m, friction 0.5; fixed"
    prim, = B.body_primitives(ball, 0)
    assert prim.shape == "sphere" and prim.radius == 0.01
    assert B.clearance(prim, [[0.0, 0.0, 0.02]])[0] == pytest.approx(0.01)
    walls = body_walls(case)
    assert [w.shape for w in walls] == ["sphere", "panel"]
    with pytest.raises(CaseError) as e:
        load_case(_case_file(tmp_path, ball_extra="length_m = 0.1"))
    assert "bodies[0].length_m" in str(e.value) and "not a key of a sphere body" in str(e.value)
    turning = load_case(_case_file(tmp_path, ball_extra='motion = "rotation"\naxis = [0.0, 0.0, 1.0]\n'
                                                          "angular_velocity_rad_s = 2.0"))
    R, what = limits._reach(turning, turning.body("ball"))
    assert (R, what) == (pytest.approx(0.01), "the sphere's farthest point")
    with pytest.raises(CaseError) as e:           # the lattice's lowest layer inside the sphere
        load_case(_case_file(tmp_path, lattice_lo="[-0.006, -0.006, 0.009]"))
    assert "ball" in str(e.value)
    from granbench.mpm.bodies import plan
    with pytest.raises(ValueError) as e:
        plan(case)
    assert "bodies[0] 'ball': the MPM model has no contact with a sphere body" in str(e.value)


def test_grains_poured_on_a_sphere_rest_on_it_and_the_floor(tmp_path):
    """The case run end to end (dem.solver.run): the grains fall on the sphere, some roll off onto the
    floor (rolling resistance stops them there), and at rest the vertical forces on the two bodies
    carry the grains' weight: F_ball,z + F_floor,z = −M g within 1e-3 (interval mean of the last
    row; at 1.5 s the grains' kinetic energy is ~1e-12 J, measured 1e-6 off). The sphere's torque
    about the vertical through its centre stays below 1 % of M g R (the pile is only roughly
    symmetric)."""
    from granbench.cases.results import read_result
    from granbench.dem.solver import run
    case = load_case(_case_file(tmp_path))
    r = read_result(run(case, tmp_path / "dem.h5"))
    M = float(r.snapshots[0]["mass_kg"].sum())
    Fb = r.timeseries["body_ball_force_N"][-1]
    Ff = r.timeseries["body_floor_force_N"][-1]
    assert len(r.snapshots[0]["mass_kg"]) >= 8
    assert Fb[2] < -0.05 * M * G and Ff[2] < -0.05 * M * G, "both bodies carry part of the weight"
    assert Fb[2] + Ff[2] == pytest.approx(-M * G, rel=1e-3)
    assert abs(r.timeseries["body_ball_torque_Nm"][-1][2]) < 0.01 * M * G * 0.01
    assert r.timeseries["mass_lost_kg"][-1] == 0.0
