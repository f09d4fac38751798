"""DEM kernels against their slow twins; determinism; history across rebuilds."""

import io
import math
import subprocess
import sys

import numpy as np
import pytest

from granbench.dem import reference
from granbench.dem.system import System, Wall

KN, KS, BETA, MU = 4.0e5, 1.0e5, 0.3, 0.6


def _random_packing(seed, n=60):
    rng = np.random.default_rng(seed)
    rad = rng.uniform(0.0047, 0.0094, n)
    # grains on a jittered lattice, squeezed so that many overlap (up to ~10 %)
    k = int(math.ceil(n ** (1 / 3)))
    g = np.arange(k) * 0.0165 + 0.01
    pos = np.array([(x, y, z) for z in g for y in g for x in g])[:n]
    pos += rng.uniform(-2e-3, 2e-3, pos.shape)
    pos[:, 2] -= 0.005                                # some grains overlap the base
    vel = rng.normal(0, 0.5, (n, 3))
    om = rng.normal(0, 50.0, (n, 3))
    return pos, rad, vel, om, rng


@pytest.mark.parametrize("seed", [0, 1])
def test_forces_match_pure_python_loop(seed):
    pos, rad, vel, om, rng = _random_packing(seed)
    walls = [Wall("base", (0, 0, 0), (0, 0, 1), 0.466), Wall("x-", (0, 0, 0), (1, 0, 0), 0.268)]
    g = (3.0, 0.0, -8.0)
    dt = 1e-5
    s = System(pos, rad, density=2650.0, kn=KN, ks=KS, beta=BETA, mu=MU, walls=walls, gravity=g,
               dt=dt, skin=0.003, vel=vel, omega=om)
    st = s.state
    # give every listed pair and wall contact a random (non-tangent) spring: tests the rotation
    st.hist[:] = rng.normal(0, 2e-5, st.hist.shape)
    st.whist[:] = rng.normal(0, 2e-5, st.whist.shape)
    hp = {(int(i), int(j)): st.hist[p].copy() for p, (i, j) in enumerate(zip(st.pair_i, st.pair_j))}
    wh = st.whist.copy()
    s.take_wall_impulse()
    s.compute_forces(dt_hist=dt, acc_weight=1.0)
    F, T, nh, nwh, WF = reference.forces(st.pos, st.vel, st.omega, st.radius, st.mass, hp,
                                         [(np.array(w.point), w.normal, w.friction) for w in walls],
                                         wh, KN, KS, BETA, MU, g, dt)
    ncontact = len(nh)
    assert ncontact > 15                               # many overlapping pairs
    # some contacts slide (Coulomb cap reached), others stick: both branches tested
    caps = [np.linalg.norm(h) * KS for h in nh.values()]
    assert min(caps) < max(caps)
    scale = np.abs(F).max()
    np.testing.assert_allclose(st.force, F, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(st.torque, T, rtol=0, atol=1e-12 * np.abs(T).max())
    for p, (i, j) in enumerate(zip(st.pair_i, st.pair_j)):
        want = nh.get((int(i), int(j)), np.zeros(3))
        np.testing.assert_allclose(st.hist[p], want, rtol=0, atol=1e-15)
    np.testing.assert_allclose(st.whist, nwh, rtol=0, atol=1e-15)
    imp, _, _, _ = s.take_wall_impulse()
    np.testing.assert_allclose(imp, WF, rtol=0, atol=1e-12 * scale)


def _run_bed(threads):
    code = f"""
import numba, numpy as np
numba.set_num_threads({threads})
from granbench.dem.system import System, box_walls
rng = np.random.default_rng(11)
n = 300
g = np.arange(7) * 0.02 + 0.012
pos = np.array([(x, y, z) for z in g for y in g for x in g])[:n] + rng.uniform(-3e-3, 3e-3, (n, 3))
rad = rng.uniform(0.0047, 0.0094, n)
s = System(pos, rad, density=2650.0, kn=4e5, ks=1e5, beta=0.3, mu=1.3, walls=box_walls((0,0,0),(0.15,0.15,1),0.466,0.268),
           gravity=(0,0,-9.81), dt=6e-6, skin=0.0038, nchunk=16)
s.step(3000)
import sys
np.save(sys.stdout.buffer, np.concatenate([s.state.pos.ravel(), s.state.omega.ravel(), s.take_wall_impulse()[0].ravel()]))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, check=True).stdout
    return out


def test_deterministic_across_runs_and_thread_counts():
    a = _run_bed(1)
    b = _run_bed(2)
    c = _run_bed(2)
    # the state really came back (it once went to a file /dev/stdout.npy, and b"" == b"" passed):
    # 300 positions and spins (3 each) and the wall impulses, finite, the grains moved
    arr = np.load(io.BytesIO(a))
    assert arr.size >= 2 * 300 * 3 and np.isfinite(arr).all() and np.abs(arr[:900]).max() > 0.01
    assert a == b == c                                   # bitwise


def test_history_survives_rebuilds():
    # a sphere held by static friction on an incline: if the tangential spring
    # were lost at a rebuild it would slip; force rebuilds every few steps.
    r = 0.007
    m = 2650 * 4 / 3 * math.pi * r ** 3
    th = math.radians(20.0)
    gvec = (9.81 * math.sin(th), 0.0, -9.81 * math.cos(th))
    # two spheres glued by friction: lower one locked on the base (μ large, no rotation)
    d1 = m * 9.81 * math.cos(th) / KN                    # static overlaps: start near equilibrium
    pos = np.array([[0.0, 0.0, r - 2 * d1], [0.0, 0.0, 3 * r - 3 * d1]])
    s = System(pos, np.array([r, r]), density=2650.0, kn=KN, ks=KS, beta=0.3, mu=2.0,
               walls=[Wall("base", (0, 0, 0), (0, 0, 1), 5.0)], gravity=gvec, dt=5e-6, skin=1e-4,
               lock_rotation=True)
    for _ in range(400):
        s.step(10)
        s.rebuild()                                      # pair list rebuilt, history carried by key
    assert s.scalars["rebuilds"] > 400
    assert abs(s.state.vel[1, 0]) < 1e-6             # stuck on its neighbour
    assert np.abs(s.state.hist).max() > 0
    assert abs(s.state.pos[1, 0] - s.state.pos[0, 0]) < 1e-4


def test_forced_rebuilds_change_nothing():
    # carrying the history by pair key is exact: rebuilding the list every step
    # gives bitwise the same trajectory as rebuilding at the half-skin rule
    def run(force_rebuild):
        rng = np.random.default_rng(2)
        n = 64
        g = np.arange(4) * 0.02 + 0.012
        pos = np.array([(x, y, z) for z in g for y in g for x in g]) + rng.uniform(-3e-3, 3e-3, (n, 3))
        rad = rng.uniform(0.0047, 0.0075, n)
        s = System(pos, rad, density=2650.0, kn=KN, ks=KS, beta=0.3, mu=0.8,
                   walls=[Wall("base", (0, 0, 0), (0, 0, 1), 0.466)], gravity=(2.0, 0, -9.0), dt=6e-6,
                   skin=0.004)
        for _ in range(3000):
            s.step(1)
            if force_rebuild:
                s.rebuild()
        return s.state.pos.copy(), s.state.omega.copy(), s.scalars["rebuilds"]
    a, wa, ra = run(False)
    b, wb, rb = run(True)
    assert rb > 10 * ra
    assert np.array_equal(a, b) and np.array_equal(wa, wb)
