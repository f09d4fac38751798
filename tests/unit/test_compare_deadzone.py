"""granbench.compare.deadzone on synthetic point clouds with a known dead zone.

Cloud: a uniform layer 0 ≤ z ≤ 0.15 m over x ∈ [0.25, 0.65] m (wall at 0.65 m)
at bulk density, moving at 1 m/s except inside the triangle
x ≥ x_wall − L (1 − z/H) (L = 0.2 m along the base, H = 0.1 m at the wall),
where it creeps at 0.02 m/s (below the 0.05 m/s threshold). Known: length L,
height H, area L·H/2 = 0.01 m². Cells of c = 10 mm. A cell counts as dead only
when (nearly) all its mass is, so the measures are biased low by the cells the
boundary cuts (documented in compare/deadzone.py): length within c·(1 + L/H)
below L (the boundary crosses the bottom row over c·L/H), height within c
(+ c·H/L) below H, area within half a cell along the perimeter.
"""

import types

import numpy as np
import pytest

from granbench.cases import load_case
from granbench.cases.results import Snapshot
from granbench.compare import deadzone as DZ

CASE = load_case("chute_40:small")   # the typed Case, as Result.case gives it
RHO = 2650 * (1 - 0.48)
W = 0.15
XW = 0.65


def cloud(t, L=0.2, H=0.1, creep=0.02, flow=1.0, dx=0.0025, seed=0):
    rng = np.random.default_rng(seed)
    x, z = np.meshgrid(np.arange(0.25 + dx / 2, XW, dx), np.arange(dx / 2, 0.15, dx), indexing="ij")
    x = x.ravel() + rng.uniform(-dx / 4, dx / 4, x.size)
    z = z.ravel()
    x = np.clip(x, 0.25, XW - 1e-6)
    dead = (L > 0) & (x >= XW - L * (1 - z / H)) & (z < H) if L > 0 else np.zeros_like(x, bool)
    v = np.zeros((x.size, 3))
    v[:, 0] = np.where(dead, creep, flow)
    m = np.full(x.size, RHO * W * dx * dx)
    pos = np.stack([x, np.zeros_like(x), z], axis=1)
    return Snapshot(t, {"position_m": pos, "velocity_m_s": v, "mass_kg": m, "volume_m3": m / RHO})


def result(snaps):
    return types.SimpleNamespace(snapshots=tuple(snaps), case=CASE, channel_width_m=W)


ST = DZ.DeadZoneSettings(threshold_m_s=0.05, window_s=0.1, cell_m=0.01)


def test_known_dead_zone_is_recovered():
    r = result([cloud(t, seed=i) for i, t in enumerate([0.95, 1.0, 1.05])])
    dz = DZ.dead_zone_at(r.snapshots, 1.0, CASE, W, ST.resolved(CASE))
    c = 0.01
    assert 0.2 - c * (1 + 0.2 / 0.1) <= dz.length_m <= 0.2 + 1e-12
    assert 0.1 - c * (1 + 0.1 / 0.2) <= dz.height_m <= 0.1 + 1e-12
    perim = 0.2 + 0.1 + np.hypot(0.2, 0.1)
    assert dz.area_m2 == pytest.approx(0.2 * 0.1 / 2, abs=0.5 * c * perim)


def test_threshold_and_window_are_recorded_and_used():
    r = result([cloud(1.0)])
    none = DZ.dead_zone_at(r.snapshots, 1.0, CASE, W, DZ.DeadZoneSettings(threshold_m_s=0.01, cell_m=0.01)
                           .resolved(CASE))
    assert none.area_m2 == 0 and none.length_m == 0 and none.height_m == 0
    df, st, _ = DZ.dead_zone_history(r, ST)
    assert st.threshold_m_s == 0.05 and st.window_s == 0.1 and st.cell_m == 0.01
    assert "0.05 m/s" in st.describe() and "0.1 s window" in st.describe()


def test_time_average_decides_not_a_single_snapshot():
    # the dead region is at rest in two snapshots and moving at 0.2 m/s in one:
    # time-averaged speed 0.067 m/s > 0.05 → not dead over a window holding all three,
    # dead over a window holding only the resting two
    a, b, c = cloud(0.95, creep=0.0), cloud(1.0, creep=0.2), cloud(1.05, creep=0.0)
    r = result([a, b, c])
    wide = DZ.dead_zone_at(r.snapshots, 1.0, CASE, W, DZ.DeadZoneSettings(0.05, 0.1, 0.01).resolved(CASE))
    assert wide.area_m2 == 0
    narrow = DZ.dead_zone_at(r.snapshots, 0.95, CASE, W, DZ.DeadZoneSettings(0.05, 0.02, 0.01).resolved(CASE))
    assert 0.17 <= narrow.length_m <= 0.2


def test_only_the_region_touching_the_wall_counts():
    s = cloud(1.0, L=0.0)
    v = s["velocity_m_s"].copy()
    x, z = s["position_m"][:, 0], s["position_m"][:, 2]
    v[(x > 0.3) & (x < 0.4) & (z < 0.05), 0] = 0.0      # a resting patch away from the wall
    r = result([Snapshot(1.0, {**s.fields, "velocity_m_s": v})])
    dz = DZ.dead_zone_at(r.snapshots, 1.0, CASE, W, ST.resolved(CASE))
    assert dz.area_m2 == 0


def test_history_follows_a_growing_dead_zone():
    snaps = [cloud(t, L=0.1 + 0.1 * k, H=0.05 + 0.05 * k) for k, t in enumerate([0.5, 0.6, 0.7])]
    df, _, _ = DZ.dead_zone_history(result(snaps), DZ.DeadZoneSettings(0.05, 0.05, 0.01))
    L, H = np.array([0.1, 0.2, 0.3]), np.array([0.05, 0.1, 0.15])
    assert ((df.length_m <= L + 1e-12) & (df.length_m >= L - 0.01 * (1 + L / H))).all()
    assert ((df.height_m <= H + 1e-12) & (df.height_m >= H - 0.01 * (1 + H / L))).all()
    assert (np.diff(df.area_m2) > 0).all()
