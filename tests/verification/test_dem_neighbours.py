"""DEM verification: the cell/Verlet neighbour search misses no pair (issue 7, test 6)."""

import numpy as np
import pytest

from granbench.dem.neighbours import brute_force_pairs, build_pairs
from granbench.dem.system import System, box_walls


def _packing(n, seed, dmin=0.0094, dmax=0.0188, box=0.12):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0, box, (n, 3))
    pos[:, 2] *= 0.5                                # denser in z: many pairs
    rad = rng.uniform(dmin, dmax, n) / 2
    return pos, rad


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("skin", [0.0, 0.002, 0.01])
def test_pairs_match_brute_force(seed, skin):
    pos, rad = _packing(400, seed)
    active = np.ones(len(pos), bool)
    active[::17] = False                            # removed particles are never listed
    pstart, pi, pj, gstart, gidx = build_pairs(pos, rad, active, skin)
    got = set(zip(pi.tolist(), pj.tolist()))
    want = brute_force_pairs(pos, rad, active, skin)
    assert len(want) > 100
    assert got == want
    assert len(got) == len(pi)                      # no duplicates
    # CSR by i, j ascending within i (the history key order)
    for i in range(len(pos)):
        js = pj[pstart[i]:pstart[i + 1]]
        assert np.all(pi[pstart[i]:pstart[i + 1]] == i)
        assert np.all(np.diff(js) > 0)
    # every pair appears exactly twice in the per-particle gather lists
    cnt = np.bincount(gidx, minlength=len(pi))
    assert np.all(cnt == 2)
    for i in range(0, len(pos), 7):
        for p in gidx[gstart[i]:gstart[i + 1]]:
            assert i in (pi[p], pj[p])


def test_one_far_particle_does_not_break_the_grid():
    pos, rad = _packing(200, 4)
    pos[0] = (1e3, -5e2, 7e2)                       # a stray grain: the cell count is capped
    active = np.ones(len(pos), bool)
    got = set(zip(*(a.tolist() for a in build_pairs(pos, rad, active, 0.002)[1:3])))
    assert got == brute_force_pairs(pos, rad, active, 0.002)


def test_no_contact_missed_between_rebuilds():
    # a dynamic run: at every step, every touching pair must be in the current
    # Verlet list (the half-skin rebuild rule guarantees it)
    rng = np.random.default_rng(7)
    n = 120
    g = np.linspace(0.015, 0.105, 5)
    pos = np.array([(x, y, z) for x in g for y in g for z in g])[:n] + rng.uniform(-2e-3, 2e-3, (n, 3))
    rad = rng.uniform(0.0047, 0.0094, n)
    vel = rng.normal(0, 1.0, (n, 3))
    s = System(pos, rad, density=2650.0, kn=4e5, ks=1e5, beta=0.3, mu=0.5,
               walls=box_walls((0, 0, 0), (0.12, 0.12, 0.3), 0.4, 0.3), gravity=(0, 0, -9.81),
               dt=5e-6, skin=0.2 * 0.0188, vel=vel)
    for _ in range(300):
        s.step(5)
        st = s.state
        listed = set(zip(st.pair_i.tolist(), st.pair_j.tolist()))
        touching = brute_force_pairs(st.pos, st.radius, st.active, 0.0)
        assert touching <= listed
    assert s.scalars["rebuilds"] > 3
