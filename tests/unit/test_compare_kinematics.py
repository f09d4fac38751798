"""granbench.compare.kinematics on synthetic point clouds with a known free surface h(x)."""

import math
import types

import numpy as np
import pytest

from granbench.cases import load_case
from granbench.cases.results import Snapshot
from granbench.compare import kinematics as K

CASE = load_case("chute_40:small")
RHO = CASE.material.bulk_density_kg_m3
W = 0.15


def h_true(x):
    """A known surface: a wedge rising to 0.12 m at x = 0.6 m, zero beyond 0.64 m."""
    return np.where(x <= 0.64, 0.02 + 0.1 * np.clip(x, 0, 0.6) / 0.6, 0.0)


def layer_cloud(dx=0.002, vx=1.5, jitter=True, seed=0):
    """Points filling 0 ≤ z ≤ h(x) at uniform density (the bulk density), spacing dx."""
    rng = np.random.default_rng(seed)
    xs = np.arange(dx / 2, 0.8, dx)
    zs_all, xs_all = [], []
    for x in xs:
        h = float(h_true(x))
        if h <= 0:
            continue
        nz = int(round(h / dx))
        z = (np.arange(nz) + 0.5) * h / nz
        zs_all.append(z)
        xs_all.append(np.full(nz, x))
    x = np.concatenate(xs_all)
    z = np.concatenate(zs_all)
    if jitter:
        x = x + rng.uniform(-dx / 2, dx / 2, x.size)
    # each point carries the mass of its little cell of the layer at bulk density
    cell_z = np.concatenate([np.full(len(zz), float(h_true(xx[0])) / len(zz)) for zz, xx in zip(zs_all, xs_all)])
    m = RHO * W * dx * cell_z
    pos = np.stack([x, np.zeros_like(x), z], axis=1)
    v = np.zeros_like(pos)
    v[:, 0] = vx
    return Snapshot(0.3, {"position_m": pos, "velocity_m_s": v, "mass_kg": m, "volume_m3": m / RHO})


def test_weighted_quantile():
    assert K.weighted_quantile([0, 1, 2, 3], [1, 1, 1, 1], 0.5) == pytest.approx(1.5)
    assert K.weighted_quantile([0, 10], [3, 1], 0.375) == pytest.approx(0.0)


def test_free_surface_and_depth_of_a_known_layer():
    snap = layer_cloud()
    grid = K.Grid.regular(0.0, 0.8, 0.02)
    df = K.bin_snapshot(snap, grid, RHO, W)
    inside = (df.x_m > 0.03) & (df.x_m < 0.6)   # away from the ends of the wedge
    h = h_true(df.x_m[inside].to_numpy())
    # tolerance: the surface estimator is exact for a uniform layer up to the point spacing (2 mm)
    # and the slope across a 20 mm bin (±0.0017 m)
    np.testing.assert_allclose(df.surface_m[inside], h, atol=0.004)
    # mass-equivalent depth: exact up to the jitter of points across bin edges (one column in ten)
    np.testing.assert_allclose(df.depth_mass_m[inside], h, rtol=0.12)
    np.testing.assert_allclose(df.vx_m_s[inside], 1.5)
    assert (df.mass_kg[df.x_m > 0.66] == 0).all() and (df.surface_m[df.x_m > 0.66] == 0).all()
    assert df.mass_kg.sum() == pytest.approx(snap["mass_kg"].sum())


def test_saltating_grains_do_not_lift_the_surface():
    snap = layer_cloud(jitter=False)
    pos = snap["position_m"].copy()
    m = snap["mass_kg"].copy()
    # 3 grains thrown 0.3 m high above x = 0.3 m
    extra = np.array([[0.30, 0, 0.35], [0.301, 0, 0.4], [0.302, 0, 0.38]])
    s2 = Snapshot(0.3, {"position_m": np.vstack([pos, extra]), "velocity_m_s": np.zeros((len(m) + 3, 3)),
                        "mass_kg": np.concatenate([m, np.full(3, m.mean())]), "volume_m3": np.ones(len(m) + 3)})
    df = K.bin_snapshot(s2, K.Grid.regular(0.0, 0.8, 0.02), RHO, W)
    i = int(np.argmin(np.abs(df.x_m - 0.31)))
    assert df.surface_m[i] == pytest.approx(float(h_true(df.x_m[i])), abs=0.005)


def test_front_position_and_velocity():
    snaps = []
    for k, t in enumerate([0.0, 0.05, 0.10, 0.15]):
        s = layer_cloud(jitter=False)
        p = s["position_m"].copy()
        p[:, 0] += 2.0 * t   # whole layer moves at 2 m/s
        snaps.append(Snapshot(t, {**s.fields, "position_m": p}))
    r = types.SimpleNamespace(snapshots=tuple(snaps), case=CASE, channel_width_m=W)
    fh = K.front_history(r)
    x99 = K.front_position(snaps[0])
    assert 0.6 < x99 <= 0.64
    np.testing.assert_allclose(fh.front_x_m - fh.front_x_m[0], 2.0 * fh.time_s, atol=1e-9)
    np.testing.assert_allclose(fh.front_v_m_s, 2.0, atol=1e-9)


def test_froude():
    assert K.froude(2.0, 0.1, math.radians(40)) == pytest.approx(2.0 / math.sqrt(9.81 * 0.1 * math.cos(math.radians(40))))
    assert math.isnan(K.froude(1.0, 0.0, 0.3))


def test_impact_state_just_before_contact():
    # the layer arrives at 1.5 m/s; window [x_wall − gate_x, x_wall] = [0.5, 0.65] m
    s0 = layer_cloud(jitter=False)
    s1 = Snapshot(0.45, dict(s0.fields))
    s2 = Snapshot(0.50, {**s0.fields, "velocity_m_s": np.zeros_like(s0["velocity_m_s"])})  # after contact
    r = types.SimpleNamespace(snapshots=(Snapshot(0.0, dict(s0.fields)), s1, s2), case=CASE, channel_width_m=W)
    st = K.impact_state(r, t_contact=0.47)
    assert st.time_s == 0.45
    assert st.speed_m_s == pytest.approx(1.5)
    # mean of h over the occupied bins in [0.5, 0.65]: h = 0.02 + 0.1·x/0.6 up to 0.6, then 0.12 to 0.64
    xs = np.linspace(0.5, 0.64, 2001)
    assert st.depth_m == pytest.approx(float(np.mean(h_true(xs))), abs=0.006)
    assert st.froude == pytest.approx(K.froude(1.5, st.depth_m, math.radians(40)))


def test_deposit_centroid_of_a_known_layer():
    """Centroid of the wedge layer h(x) = 0.02 + 0.1 x / 0.6 (0 ≤ x ≤ 0.6), plus the
    strip 0.6 < x ≤ 0.64 at 0.12 m, against the closed-form area moments
    x_c = ∫ x h dx / ∫ h dx and z_c = ∫ h²/2 dx / ∫ h dx (uniform density). The point
    cloud is a midpoint discretisation of 2 mm: 1e-3 relative."""
    a, b = 0.02, 0.1 / 0.6
    area = a * 0.6 + b * 0.18 + 0.12 * 0.04
    mx = a * 0.18 + b * 0.072 + 0.12 * (0.64 ** 2 - 0.36) / 2
    mz = (a * a * 0.6 + a * b * 0.36 + b * b * 0.072) / 2 + 0.12 ** 2 / 2 * 0.04
    start = layer_cloud(jitter=False)
    moved = Snapshot(1.0, {k: v.copy() for k, v in start.fields.items()})
    moved["position_m"][:, 0] += 0.25          # the whole layer slid 0.25 m
    xc, zc = K.centroid(start)
    assert xc == pytest.approx(mx / area, rel=1e-3) and zc == pytest.approx(mz / area, rel=1e-3)
    d = K.deposit_centroid(types.SimpleNamespace(snapshots=[start, moved]))
    assert d["centroid_travel_m"] == pytest.approx(0.25, rel=1e-12)
    assert d["deposit_centroid_z_m"] == pytest.approx(zc, rel=1e-12)
    assert math.isnan(K.deposit_centroid(types.SimpleNamespace(snapshots=[]))["centroid_travel_m"])
