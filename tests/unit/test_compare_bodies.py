"""compare/bodies.py on analytic synthetic data: bounce sequences, a tilted planar surface,
segregated and random two-colour mixtures, a torque plateau with noise, the moment-balance sign."""

import math

import numpy as np
import pytest

from granbench.cases.derived import G
from granbench.cases.loader import load_case
from granbench.compare import bodies as B
from granbench.compare.signals import FilterSpec


# ------------------------------------------------------------------ bounces
def ballistic_bounces(h0, e, dt, t_end, t_c=0.0, g=G):
    """Exact gap(t), vz(t) of a sphere dropped from rest at gap h0 onto a fixed one: flights are
    parabolas; each contact lasts t_c (gap = −δ sin(π τ/t_c), δ = v_in t_c/π) and returns it with
    speed e·v_in (t_c = 0: an instantaneous bounce). Returns (t, gap, vz, truth)."""
    t = np.arange(0.0, t_end + 0.5 * dt, dt)
    gap, vz = np.full(len(t), -1e-9), np.zeros(len(t))
    # the piecewise schedule: (t0, t1, kind, v0) with kind "flight" (gap = v0 τ − g τ²/2 from gap 0 or
    # from rest at h0) or "contact"
    segs, apexes, starts, ends = [], [h0], [], []
    t_land = math.sqrt(2 * h0 / g)
    segs.append((0.0, t_land, "drop", 0.0))
    v_in = g * t_land
    now = t_land
    while True:
        starts.append(now)
        if t_c > 0:
            segs.append((now, now + t_c, "contact", v_in))
            now += t_c
        ends.append(now)
        v_out = e * v_in
        T = 2 * v_out / g
        if T < 4 * dt or now + T > t_end:
            starts.pop(), ends.pop()
            if t_c > 0:
                segs.pop()
            break
        segs.append((now, now + T, "flight", v_out))
        apexes.append(v_out ** 2 / (2 * g))
        now += T
        v_in = v_out
    t_rest = now
    for t0, t1, kind, v0 in segs:
        m = (t >= t0) & (t < t1)
        tau = t[m] - t0
        if kind == "drop":
            gap[m], vz[m] = h0 - 0.5 * g * tau ** 2, -g * tau
        elif kind == "flight":
            gap[m], vz[m] = v0 * tau - 0.5 * g * tau ** 2, v0 - g * tau
        else:
            d = v0 * t_c / math.pi
            gap[m], vz[m] = -d * np.sin(math.pi * tau / t_c), -v0 * np.cos(math.pi * tau / t_c)
    gap[t >= t_rest] = -1e-9
    vz[t >= t_rest] = 0.0
    return t, gap, vz, {"apexes": np.array(apexes), "starts": np.array(starts), "ends": np.array(ends)}


@pytest.mark.parametrize("t_c", [0.0, 1e-4])
def test_bounce_heights_and_ratios_recovered(t_c):
    e, h0, dt = 0.7, 6e-5, 2e-5
    t, gap, vz, truth = ballistic_bounces(h0, e, dt, 0.04, t_c)
    ba = B.bounce_analysis(t, gap, vz)
    n = len(ba.bounces)
    assert n >= 6                                   # every flight of ≥ 4 samples is found
    assert n == len(truth["apexes"]) - 1
    np.testing.assert_allclose(ba.apexes, truth["apexes"], rtol=1e-6)
    ratios = np.array([b.ratio for b in ba.bounces])
    np.testing.assert_allclose(ratios, e * e, rtol=1e-6)
    np.testing.assert_allclose([b.velocity_ratio for b in ba.bounces], e, rtol=1e-6)
    np.testing.assert_allclose([b.t_contact_start for b in ba.bounces], truth["starts"], atol=1e-9)
    np.testing.assert_allclose([b.duration for b in ba.bounces], t_c, atol=1e-9)
    assert all(f.gravity == pytest.approx(G, rel=1e-6) for f in ba.flights)
    if t_c > 0:   # the sampled overlap: δ = v_in t_c/π at most
        assert all(b.min_gap < 0 for b in ba.bounces)
    # without velocities: from the parabolas' slopes, the same ratios
    ba2 = B.bounce_analysis(t, gap)
    np.testing.assert_allclose([b.velocity_ratio for b in ba2.bounces], e, rtol=1e-6)


def test_pair_restitution_and_gap():
    c = load_case("sphere_pair:double")
    assert B.pair_restitution(c, 0) == 0.7
    assert B.pair_restitution(c, 1) == pytest.approx(0.35, rel=1e-9)   # mean rule, (1, 1): 0.35
    tp = np.zeros((1, 2, 3))
    tp[0, :, 2] = 4e-5 + 6e-5
    np.testing.assert_allclose(B.pair_gap(c, tp, 1), [6e-5])


# ------------------------------------------------------------------ free surface
def tilted_bed(angle_deg, R=0.05, d=0.003, depth=0.02, n=20000, seed=0, surface=True):
    """Random grain centres in the drum's lower part below a plane v = −tan θ h + b (axis along y),
    tops (v + r) at or below it; with ``surface`` a layer of grains whose tops lie on the plane."""
    rng = np.random.default_rng(seed)
    r = d / 2
    tan = math.tan(math.radians(angle_deg))
    b = -R + depth
    h = rng.uniform(-R, R, n)
    v = rng.uniform(-R, R, n)
    keep = (np.hypot(h, v) <= R - r) & (v + r <= -tan * h + b - 0.5 * d)
    h, v = h[keep], v[keep]
    if surface:
        hs = np.arange(-R, R, 0.25 * d)
        vs = -tan * hs + b - r
        ok = np.hypot(hs, vs) <= R - r
        h, v = np.concatenate([h, hs[ok]]), np.concatenate([v, vs[ok]])
    y = rng.uniform(0.0, 0.03, len(h))
    return np.column_stack([h, y, v]), np.full(len(h), r)


def test_section_coordinates_of_the_drum():
    hh, vv = B.section_axes((0, 1, 0))
    np.testing.assert_allclose(hh, [1, 0, 0])
    np.testing.assert_allclose(vv, [0, 0, 1])
    h, v = B.section_coordinates([[0.1, 0.5, -0.2]], (0.02, 0, 0.01), (0, 3, 0))
    np.testing.assert_allclose([h[0], v[0]], [0.08, -0.21])


@pytest.mark.parametrize("angle", [5.0, 25.0, 38.0])
def test_tilted_plane_angle_recovered(angle):
    pos, r = tilted_bed(angle)
    fit = B.repose_angle(pos, (0, 0, 0), (0, 1, 0), 2 * 0.003, radius=r)
    # the surface grains' tops lie on the plane and are the highest of their columns: exact
    assert fit.angle_deg == pytest.approx(angle, abs=1e-6)
    assert fit.slope < 0                      # rises towards x < 0
    assert fit.columns >= 5


def test_random_bed_angle_within_tolerance():
    # no surface layer: the highest random top per column lies below the plane by a random amount
    # (≈ column area / points per column); over ~10 central columns the slope error stays < 1°
    pos, r = tilted_bed(25.0, surface=False, n=40000, seed=3)
    fit = B.repose_angle(pos, (0, 0, 0), (0, 1, 0), 0.006, radius=r)
    assert fit.angle_deg == pytest.approx(25.0, abs=1.0)
    # MPM-like: no radius, the highest point per column, the same angle
    fit2 = B.repose_angle(pos, (0, 0, 0), (0, 1, 0), 0.006)
    assert fit2.angle_deg == pytest.approx(fit.angle_deg, abs=1e-9)


def test_too_few_columns_is_nan():
    fit = B.repose_angle(np.zeros((2, 3)), (0, 0, 0), (0, 1, 0), 0.006)
    assert math.isnan(fit.angle_deg)


# ------------------------------------------------------------------ Lacey
def _cloud(n, L, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(-L, L, (n, 3)), rng


def test_lacey_segregated_is_zero():
    cell = 0.012
    pos, _ = _cloud(20000, 3 * cell, 0)
    colour = (pos[:, 0] > 0).astype(int)
    lc = B.lacey_index(pos, colour, cell, origin=(-3 * cell,) * 3)
    assert lc.index == pytest.approx(0.0, abs=1e-12)
    assert lc.p == pytest.approx(0.5, abs=0.02) and lc.cells == 216


def test_lacey_random_is_one():
    cell = 0.012
    pos, rng = _cloud(20000, 3 * cell, 1)
    colour = (rng.random(len(pos)) < 0.3).astype(int)
    lc = B.lacey_index(pos, colour, cell, origin=(-3 * cell,) * 3)
    # σ² of a random mixture: E[σ²] = σr² exactly (grain-weighted), its scatter ≈ σr² √(2/216) over 216
    # cells of n̄ ≈ 93, so M = 1 ± 0.1/(n̄ − 1) ≈ 1 ± 0.001; 0.01 is ten of those
    assert lc.index == pytest.approx(1.0, abs=0.01)
    assert lc.sigmar_2 == pytest.approx(lc.sigma0_2 / lc.n_mean)


def test_lacey_min_count_and_uncoloured():
    pos = np.array([[0.001, 0, 0]] * 12 + [[0.05, 0, 0]] * 3, float)
    colour = np.array([0, 1] * 6 + [1, 1, -1])
    lc = B.lacey_index(pos, colour, 0.01, min_count=10, origin=(0, 0, 0))
    assert lc.cells == 1 and lc.grains == 12 and lc.p == 0.5
    assert lc.index == pytest.approx((0.25 - 0.0) / (0.25 - 0.25 / 12))   # φ = p in the one cell: σ² = 0
    assert math.isnan(B.lacey_index(pos, np.full(15, -1), 0.01).index)


# ------------------------------------------------------------------ torque
def test_steady_torque_recovered_from_noise():
    dt, t_end, start, ramp, D0 = 0.005, 6.0, 1.0, 0.5, 0.35
    t = np.arange(0.0, t_end + dt / 2, dt)
    rng = np.random.default_rng(5)
    s = np.array([min(max((x - start) / ramp, 0.0), 1.0) for x in t])
    D = s * D0 + s * rng.normal(0.0, 0.3 * D0, len(t))
    axis = (0.0, 2.0, 0.0)                    # not unit: normalised by the measure
    T = np.zeros((len(t), 3))
    T[:, 1] = -D                              # T·â = −D
    T[:, 0] = rng.normal(0, 1.0, len(t))     # components normal to the axis do not count
    np.testing.assert_allclose(B.drive_torque(T, axis), D)
    w = B.steady_window(start, ramp, t_end)
    assert w.full_speed and w.t_start == pytest.approx(1.5 + 0.25 * 4.5) and w.t_end == t_end
    ta = B.analyse_torque(t, B.drive_torque(T, axis), w, FilterSpec(20.0))
    # ≈ 675 samples of σ = 0.3 D0 white noise: the mean's standard error is 0.012 D0; 4 of them
    assert ta.mean == pytest.approx(D0, abs=0.05 * D0)
    assert ta.std < ta.std_raw and ta.std_raw == pytest.approx(0.3 * D0, rel=0.1)
    assert ta.cutoff_hz == 20.0 and "cut-off 20 Hz" in ta.filter and ta.samples > 600


def test_window_when_record_ends_before_full_speed():
    w = B.steady_window(1.0, 0.5, 1.2)
    assert not w.full_speed and w.t_start == pytest.approx(0.9) and "not steady" in w.rule


def test_case_steady_window_uses_the_rotating_body():
    c = load_case("mixer:small")          # vessel fixed, blades from 0.6 s, ramp 0.1 s
    w = B.case_steady_window(c, 2.6)
    assert w.t_full_speed == pytest.approx(0.7) and w.t_start == pytest.approx(0.7 + 0.25 * 1.9)


# ------------------------------------------------------------------ moment balance
def test_moment_balance_sign_on_a_lopsided_cloud():
    rng = np.random.default_rng(2)
    # a bed lifted to x < 0 (a drum turning at ω > 0 about +y lifts its wall there)
    pos = np.column_stack([rng.uniform(-0.04, 0.01, 500), rng.uniform(0, 0.03, 500), rng.uniform(-0.05, -0.03, 500)])
    m = rng.uniform(1e-4, 2e-4, 500)
    c = np.array([0.0, 0.0, 0.0])
    xcm = float((m * pos[:, 0]).sum() / m.sum())
    assert xcm < 0
    tg = B.gravity_torque(pos, m, c, (0, 1, 0))
    assert tg == pytest.approx(float((m * G * (pos[:, 0] - c[0])).sum()), rel=1e-12)   # Σ m g (x − x_c)
    D = B.moment_balance_torque(pos, m, c, (0, 1, 0))
    assert D > 0 and D == pytest.approx(-m.sum() * G * xcm, rel=1e-12)
    # the direct cross product: â · Σ (x − c) × m g_vec
    direct = sum(np.cross(p - c, mi * np.array([0, 0, -G]))[1] for p, mi in zip(pos, m))
    assert tg == pytest.approx(direct, rel=1e-12)
    # reversing the axis reverses the drive torque; a centre at the mass centre balances nothing
    assert B.moment_balance_torque(pos, m, c, (0, -1, 0)) == pytest.approx(-D)
    assert B.moment_balance_torque(pos, m, (xcm, 0, 0.3), (0, 1, 0)) == pytest.approx(0.0, abs=1e-15)
    assert B.mass_centre_offset(pos, m, c, (0, 1, 0)) == pytest.approx(xcm)
    # a vertical axis (mixer): gravity has no torque about it
    assert B.gravity_torque(pos, m, c, (0, 0, 1)) == pytest.approx(0.0, abs=1e-15)


def test_froude():
    assert B.froude(1.0471975512, 0.05) == pytest.approx(1.0471975512 ** 2 * 0.05 / 9.81)
