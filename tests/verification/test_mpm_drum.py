"""Verification: the MPM rotating drum (geometry.kind = "bodies", mpm/bodies.py, step_bodies).

The bed of drum:small (the DEM sample's mass, 0.0283 kg, as a continuum segment 13.8 mm deep at
the bottom of the R = 0.05 m drum, plane strain, thickness 0.03 m, 170 points, dx = 4 mm) rests
on the drum's grid-node contact. Sign convention, from the bed's moment balance about a point c
(forces on the bed: gravity M g (0, 0, −1) at its mass centre and −F_node from the wall at the
nodes; F_node = the force by the bed ON the drum, what the result stores):

    Σ (x − c) × (−F_node) + (x_cm − c) × M g (0, 0, −1) = dL/dt
    ⇒ T_y = Σ [(x − c) × F_node]_y = M g (x_cm − c_x) − dL_y/dt,

since [(x_cm − c) × (0, 0, −M g)]_y = (x_cm − c_x) M g. At rest dL/dt = 0; in a steady rotation
its mean over a window is ΔL/Δt, ≈ 0. The drum turns at +ω about +y: its wall rises at x < 0, so
the bed is carried to x_cm < 0 and the drive torque −T_y = M g |x_cm| > 0. The power the drum
gives the bed, P = −Σ F_node · v_w with v_w = s ω ŷ × (x − c), is −s ω Σ ŷ · ((x − c) × F_node)
= s ω (−T_y) node by node: after the ramp (s = 1) every row has P = ω (−T_y) to rounding.

Runs use one thread when this module initialises Taichi (results are bitwise the same for any
thread count, so a process already initialised otherwise runs as it is).
"""
import math

import numpy as np
import pytest

from granbench.cases.loader import load_case
from granbench.cases.results import body_column, read_result
from granbench.mpm import runtime

G = 9.81
DRUM = ('name="drum", kind="cylinder", point_m=[0.0,0.0,0.0], axis=[0.0,1.0,0.0], radius_m=0.05, '
        'length_m=0.03, friction=0.5')


@pytest.fixture(scope="module", autouse=True)
def _ti():
    if runtime.state() is None:
        runtime.init("cpu", "f64", 1)


def _run(tmp_path, name, overrides=(), spec="drum:small"):
    from granbench.mpm.solver import run
    case = load_case(spec, list(overrides))
    return case, read_result(run(case, tmp_path / f"{name}.h5"))


def _bed(snap):
    """(M, x_cm, z_cm) of a snapshot: kg, m, m."""
    m = snap["mass_kg"]
    M = float(m.sum())
    return M, float(m @ snap["position_m"][:, 0]) / M, float(m @ snap["position_m"][:, 2]) / M


def _cols(r, body="drum"):
    ts = r.timeseries
    return (ts["time_s"], ts[body_column(body, "force_N")], ts[body_column(body, "torque_Nm")],
            ts[body_column(body, "power_W")])


# ------------------------------------------------------------------ (a) at rest
def test_symmetric_bed_at_rest_carries_its_weight_without_torque(tmp_path):
    """Before the drum turns (t < 0.6 s) the settled symmetric bed: F = (0, 0, −M g) and T_y ≈ 0.

    Tolerances: the settled bed's kinetic energy is ~1e-12 J, so its momentum rate is far below
    1e-6 M g (measured: |F_z + M g| ~ 1e-7 M g, the slow decay of the settling's ringing); the
    lattice and the grid are mirror-symmetric about x = 0, so T_y is a sum of mirror pairs that
    cancel to rounding (measured ~2e-16 M g R): 1e-9 M g R leaves room for the order of the sums.
    """
    case, r = _run(tmp_path, "rest", ["run.end_time_s=0.3"])
    t, F, T, P = _cols(r)
    M, xcm, zcm = _bed(r.snapshots[-1])
    R = case.bodies[0].radius_m
    rho = case.material.grain_density_kg_m3 * (1 - case.material.porosity)
    assert M == pytest.approx(833 * case.material.grain_density_kg_m3 * math.pi / 6 * 0.003 ** 3, rel=1e-12)
    assert r.channel_width_m == pytest.approx(case.bodies[0].length_m)
    assert M / (rho * r.channel_width_m) == pytest.approx(r.numerics["bed"]["area_m2"], rel=1e-12)
    assert "force_base_N" not in r.timeseries and "kinetic_energy_J" in r.timeseries
    assert abs(xcm) < 1e-12
    assert np.all(P == 0.0)                                       # the drum is at rest
    assert abs(F[-1, 2] + M * G) < 1e-6 * M * G and abs(F[-1, 0]) < 1e-9 * M * G
    assert np.all(np.abs(T[:, 1]) < 1e-9 * M * G * R), np.abs(T[:, 1]).max()
    # T_x, T_z: the mid-plane arm (y_m − c_y = L/2) of the plane-strain load about the centre at y = 0
    assert T[-1, 0] == pytest.approx(0.5 * case.bodies[0].length_m * F[-1, 2], rel=1e-12)
    assert r.snapshots[-1]["position_m"][:, 1] == pytest.approx(0.5 * case.bodies[0].length_m)


def test_torque_about_an_off_axis_centre_balances_gravity(tmp_path):
    """The drum at rest (ω = 0) with its torque taken about c = (0.02, 0, 0), off the axis and
    the bed's mass centre: T_y = M g (x_cm − c_x) = −M g 0.02 (the sign derived above). Tolerance
    1e-6 M g R: the residual is the settled bed's angular-momentum rate (its momentum rate is
    ~1e-7 M g, measured above; the arm is < 2R)."""
    body = DRUM + ', motion="rotation", angular_velocity_rad_s=0.0, centre_m=[0.02,0.0,0.0]'
    case, r = _run(tmp_path, "offaxis", [f"bodies=[{{{body}}}]", "run.end_time_s=0.3"])
    t, F, T, P = _cols(r)
    M, xcm, zcm = _bed(r.snapshots[-1])
    R, cx = case.bodies[0].radius_m, case.bodies[0].centre[0]
    expect = M * G * (xcm - cx)
    assert expect < 0
    assert abs(T[-1, 1] - expect) < 1e-6 * M * G * R, (T[-1, 1], expect)
    assert np.all(P == 0.0)


# ------------------------------------------------------------------ (b), (c) rotating
@pytest.fixture(scope="module")
def rotating(tmp_path_factory):
    """drum:small as in the library: at rest until 0.6 s, ramp to ω = 1.047 rad/s by 0.8 s, 3 s."""
    return _run(tmp_path_factory.mktemp("drum"), "rotating")


WINDOW = (2.0, 3.0)   # after the bed has been lifted (by ~1.2 s) and its first avalanche (~1.4 s)


def test_rotating_bed_moment_balance(rotating):
    """After the ramp the bed rides up the rising side (x_cm < 0) and the mean drive torque −T_y
    over the window equals the mean M g |x_cm| of the snapshots in it within the torque's
    fluctuation (its std over the window's rows; the residual mean dL/dt is ΔL/Δt ≈ 0). The bed
    is tilted by β = asin(|x_cm| / |x_cm − c|), measured 26.7°, between the continuum's φ = 24°
    (a granular surface flows above φ) and 40° (a generous bound: a thin, 3-cell bed)."""
    case, r = rotating
    t, F, T, P = _cols(r)
    lo, hi = WINDOW
    rows = (t > lo + 1e-9) & (t <= hi + 1e-9)
    snaps = [s for s in r.snapshots if lo - 1e-9 <= s.time_s <= hi + 1e-9]
    bed = np.array([_bed(s) for s in snaps])
    M = bed[0, 0]
    drive = -T[rows, 1]
    arm = M * G * np.abs(bed[:, 1])
    assert np.all(bed[:, 1] < 0), bed[:, 1]                        # the rising side
    assert drive.mean() > 0
    assert abs(drive.mean() - arm.mean()) < drive.std(), (drive.mean(), arm.mean(), drive.std())
    assert drive.std() < 0.1 * drive.mean()                        # a steady mean, not noise
    beta = np.degrees(np.arcsin(np.abs(bed[:, 1]) / np.hypot(bed[:, 1], bed[:, 2])))
    assert 24.0 < beta.mean() < 40.0, beta.mean()
    assert np.all(r.timeseries["mass_lost_kg"] == 0.0)
    # the time step: the CFL velocity term includes the wall speed ωR
    assert "wall speed" in r.attrs["dt_reason"]


def test_power_is_omega_times_drive_torque(rotating):
    """P = s ω (−T_y) node by node, so every row after the ramp has P = ω (−T_y) to rounding
    (the two sums add the same node terms in the same order: relative 1e-12 of the largest
    power is ample for f64); before the start P = 0 exactly, and during the ramp 0 ≤ P ≤ ω (−T_y)·
    (the speed factor s ≤ 1 weights each step)."""
    case, r = rotating
    t, F, T, P = _cols(r)
    b = case.bodies[0]
    w = b.angular_velocity_rad_s
    t_full = b.start_time_s + b.ramp_time_s
    after = t >= t_full + case.output.timeseries_interval_s - 1e-9
    assert after.sum() > 400
    assert np.max(np.abs(P[after] - w * (-T[after, 1]))) < 1e-12 * np.abs(P[after]).max()
    assert np.all(P[t <= b.start_time_s + 1e-9] == 0.0)
    assert P[after].mean() > 0                                     # the drum drives the bed


# ------------------------------------------------------------------ fixed planes
def test_fixed_plane_shares_the_load(tmp_path):
    """A fixed vertical plane x = −0.04 (normal +x, μ = 0.3) inside the turning drum: the lifted
    bed leans on it. Over 0.6–1.0 s the mean forces of drum and plane carry the weight, the
    plane's tangential/normal ratio is its μ (the bed slides up it) and the moments about the
    drum axis balance gravity's: Σ_bodies [T_y about own centre + ((c_b − c) × F_b)_y] =
    M g x_cm. Tolerances: the std of the summed series over the window (as above)."""
    wall = 'name="wall", kind="plane", point_m=[-0.04,0.0,-0.03], normal=[1.0,0.0,0.0], friction=0.3'
    drum = DRUM + ', motion="rotation", angular_velocity_rad_s=1.0471975512, start_time_s=0.1, ramp_time_s=0.2'
    case, r = _run(tmp_path, "plane", [f"bodies=[{{{drum}}}, {{{wall}}}]", "run.end_time_s=1.0"])
    t, Fd, Td, Pd = _cols(r, "drum")
    _, Fw, Tw, Pw = _cols(r, "wall")
    rows = t > 0.6 + 1e-9
    snaps = [s for s in r.snapshots if s.time_s >= 0.6 - 1e-9]
    bed = np.array([_bed(s) for s in snaps])
    M = bed[0, 0]
    assert np.all(Pw == 0.0)                                        # a fixed body does no work
    fz = Fd[rows, 2] + Fw[rows, 2]
    fx = Fd[rows, 0] + Fw[rows, 0]
    assert abs(fz.mean() + M * G) < fz.std() + 1e-6 * M * G
    assert abs(fx.mean()) < fx.std() + 1e-6 * M * G
    assert np.all(Fw[rows, 0] < 0)                                  # pressed towards −x
    assert Fw[rows, 2] == pytest.approx(0.3 * -Fw[rows, 0], rel=1e-6)   # sliding: |F_t| = μ |F_n|
    cw = np.asarray(case.bodies[1].centre)
    tw_axis = Tw[rows, 1] + cw[2] * Fw[rows, 0] - cw[0] * Fw[rows, 2]
    total = Td[rows, 1] + tw_axis
    assert abs(total.mean() - M * G * bed[:, 1].mean()) < total.std() + 1e-6 * M * G * 0.05


# ------------------------------------------------------------------ (d) refusals
@pytest.mark.parametrize("spec, overrides, match", [
    ("mixer:small", [], r"bodies\[1\] 'blades': the MPM model has no moving-panel \(blade\) contact"),
    ("mixer:small", [], r"bodies\[0\] 'vessel': cylinder axis \[0.0, 0.0, 1.0\] is not along ±y"),
    ("drum:small", ['bodies=[{name="drum", kind="cylinder", point_m=[0.0,0.015,-0.05], axis=[0.0,0.0,1.0], '
                    'radius_m=0.06, length_m=0.1, friction=0.5}]'],
     r"bodies\[0\] 'drum': cylinder axis \[0.0, 0.0, 1.0\] is not along ±y"),
    ("drum:small", ["numerics.mpm.dim=3"], r"numerics.mpm.dim = 3: .*bodies\[0\] 'drum'.* 2-D plane strain"),
    ("drum:small", [f'bodies=[{{{DRUM}}}, {{{DRUM.replace(chr(34) + "drum", chr(34) + "drum2")}}}]'],
     r"bodies\[1\] 'drum2': a second cylinder"),
    ("drum:small", [f'bodies=[{{{DRUM}}}, {{name="lid", kind="panel", point_m=[-0.04,0.0,0.04], '
                    'edge_u_m=[0.08,0.0,0.0], edge_v_m=[0.0,0.03,0.0], friction=0.2}]'],
     r"bodies\[1\] 'lid': the MPM model has no bounded-panel contact"),
    ("drum:small", [f'bodies=[{{{DRUM}}}, {{name="floor", kind="plane", point_m=[0.0,0.0,-0.045], '
                    'normal=[0.0,0.0,1.0], friction=0.2}]'], r"bodies\[1\] 'floor': the plane cuts the MPM bed"),
    ("drum:small", [f'bodies=[{{{DRUM}}}, {{name="pusher", kind="plane", point_m=[-0.045,0.0,0.0], '
                    'normal=[1.0,0.0,0.0], friction=0.2, motion="translation", velocity_m_s=[0.01,0.0,0.0]}]'],
     r"bodies\[1\] 'pusher': the MPM model has no contact with a translating body"),
])
def test_refusals_name_the_body(spec, overrides, match):
    from granbench.mpm.solver import make_model
    case = load_case(spec, overrides)
    with pytest.raises(ValueError, match=match):
        make_model(case)
