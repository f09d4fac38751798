"""The DEM phase profile (``granbench bench dem-chute --profile``) times the kernels of a step
without changing what they compute, and puts its module attributes back."""

import numpy as np

from granbench.benchmarks.dem_chute import PHASES, phase_profile
from granbench.dem import accumulate, integrate, pairs
from granbench.dem.system import System, box_walls


def _bed(seed=3):
    rng = np.random.default_rng(seed)
    g = np.arange(4) * 0.02 + 0.012
    pos = np.array([(x, y, z) for z in g for y in g for x in g]) + rng.uniform(-3e-3, 3e-3, (64, 3))
    rad = rng.uniform(0.0047, 0.0075, 64)
    return System(pos, rad, density=2650.0, kn=4e5, ks=1e5, beta=0.3, mu=0.8,
                  walls=box_walls((0, 0, 0), (0.09, 0.09, 1.0), 0.466, 0.268), gravity=(2.0, 0, -9.0),
                  dt=6e-6, skin=0.004)


def test_profile_times_every_phase_and_leaves_the_physics_alone():
    a, b = _bed(), _bed()
    before = {(m, k): getattr(m, k) for m, k in ((integrate, "kick_drift"), (integrate, "kick"),
                                                 (pairs, "pair_forces"), (accumulate, "gather"))}
    prof = phase_profile(a, 400)
    b.step_python(400)
    for k in ("pos", "vel", "omega", "force"):
        np.testing.assert_array_equal(getattr(a.state, k), getattr(b.state, k))      # the same kernels, the same order
    assert set(prof) == set(PHASES) | {"total"}
    assert all(prof[k] > 0 for k in ("kick + drift", "pair forces", "walls, gravity, gather", "kick"))
    assert sum(prof[k] for k in PHASES) <= prof["total"]
    assert a.scalars["rebuilds"] == b.scalars["rebuilds"]
    for (m, k), f in before.items():
        assert getattr(m, k) is f
    assert "rebuild" not in vars(a)                              # the instance's wrapper is gone
