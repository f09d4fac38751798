"""DEM verification: a settled bed in a box carries its weight on the base (issue 7, test 7)."""

import math

import numpy as np
import pytest

from granbench.cases.derived import G, contact_duration
from granbench.dem import packing
from granbench.dem.system import System, box_walls

RHO, KN, KS, BETA = 2650.0, 4.0e5, 1.0e5, 0.3
D_MIN, D_MAX = 0.0094, 0.0188


@pytest.mark.slow
def test_settled_bed_base_force_equals_weight():
    rng = np.random.default_rng(21)
    n = 250
    side = 0.1
    rad = rng.uniform(D_MIN, D_MAX, n) / 2
    pos = packing.jittered_lattice(rng, rad, (0, 0, 0), (side, side, 0), 1.02 * D_MAX, 0.002)
    m_min = RHO * math.pi * D_MIN ** 3 / 6
    dt = 0.1 * contact_duration(KN, m_min / 2, BETA)
    # side walls frictionless (else they carry part of the weight, Janssen);
    # frictional base and grains (μ = tan 53°)
    walls = box_walls((0, 0, 0), (side, side, 1.0), 0.466, 0.0)
    s = System(pos, rad, density=RHO, kn=KN, ks=KS, beta=BETA, mu=math.tan(math.radians(53)), walls=walls,
               gravity=(0, 0, -G), dt=dt, skin=0.2 * D_MAX)
    packing.settle(s, 1e-6, min_time=math.sqrt(2 * pos[:, 2].max() / G), max_time=3.0)
    s.take_wall_impulse()
    s.step(int(0.05 / dt))
    imp, _, t, _ = s.take_wall_impulse()
    weight = float(s.state.mass.sum()) * G
    f_base = -imp[0, 2] / t
    # the interval-mean base force differs from the weight by the change of the
    # bed's vertical momentum over the interval / interval: with KE/m < 1e-6 J/kg
    # (v_rms < 1.4 mm/s) that is < M·v/T ≈ 3e-3·… ≪ 1e-3 of the weight; rtol 1e-3.
    assert f_base == pytest.approx(weight, rel=1e-3)
    # nothing presses down on the side walls' z component (frictionless)
    assert np.abs(imp[1:, 2]).max() / t < 1e-9 * weight
    # it is a bed, not a monolayer: several contacts per grain
    assert s.contacts_per_particle() > 2.5
