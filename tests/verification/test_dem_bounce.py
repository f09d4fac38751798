"""DEM verification: the `bounce` case through the solver (issue 7, test 8).

The rebound heights follow e² per bounce. Measured from the result file: the
base normal impulse of bounce k is J_k = m (v_in,k + v_out,k) (+ m g t_c, a
~1e-3 correction) and v_in,k+1 = v_out,k = e v_in,k, so J_k+1 / J_k = e and the
rebound-height ratio h_k+1 / h_k = (v_out,k+1 / v_out,k)² = (J_k+1 / J_k)² = e².
Impulses are accumulated exactly step by step, so the per-interval force rows
sum to them without sampling error.
"""

import math

import numpy as np
import pytest

from granbench.cases import load_case
from granbench.cases.derived import G, contact_duration_clamped, restitution_clamped
from granbench.cases.results import read_result
from granbench.dem.solver import run


def _bounce_impulses(res):
    ts = res.timeseries
    t = ts["time_s"]
    fz = ts["force_base_N"][:, 2] if "force_base_N" in ts else -ts["force_base_normal_N"]
    dt_row = np.diff(t, prepend=0.0)
    imp = -fz * dt_row                      # force BY the grain ON the base is −z: J > 0
    imp[0] = 0.0                            # the t = 0 row is an instantaneous force, not an impulse
    on = imp > 0
    groups, cur = [], 0.0
    for k in range(len(imp)):
        if on[k]:
            cur += imp[k]
        elif cur > 0:
            groups.append(cur)
            cur = 0.0
    return np.array(groups)


@pytest.mark.parametrize("variant", [None, "on_sphere"])
def test_bounce_heights_follow_e_squared(tmp_path, variant):
    case = load_case("bounce" if variant is None else f"bounce:{variant}")
    path = run(case, tmp_path / "bounce.h5")
    res = read_result(path)
    assert res.completed
    e = restitution_clamped(case.contact.damping_ratio)
    if variant is None:
        m = case.material.grain_density_kg_m3 * math.pi * case.material.d50_m ** 3 / 6
        c = case.contact
        # the base also carries the weight while in contact: remove m g t_c
        J = _bounce_impulses(res) - m * G * contact_duration_clamped(c.kn_N_m, m, c.damping_ratio)
        assert len(J) >= 4
        v_in = math.sqrt(2 * G * case.preparation.drop_height_m)
        # dt = t_c/141 for the wall contact (dt_safety 0.01 of the pair t_c): the
        # first-order dashpot error of test_dem_contact (2e-4 at t_c/2000) scales to
        # ~3e-3 in e
        assert J[0] == pytest.approx(m * v_in * (1 + e), rel=5e-3)
        # e² holds while gravity is negligible during the contact, g/(ω v_in) ≪ 1:
        # for the impacts at 1.40, 0.63 and 0.28 m/s that is ≤ 3.5e-3 (ω = √(k/m)),
        # shifting e² by ~1e-2 at most (measured −0.8 % at 0.28 m/s, −2.6 % at
        # 0.13 m/s, the next one, which is therefore not used). rtol 1e-2 on the
        # first two ratios; they decrease with the impact speed, as gravity implies.
        ratios = (J[1:4] / J[:3]) ** 2
        np.testing.assert_allclose(ratios[:2], e * e, rtol=1e-2)
        assert ratios[0] > ratios[1] > ratios[2]
    else:
        # on a fixed sphere (infinite mass, m_eff = m: same e) the contact force is a
        # pair force, not a wall force; use the grain's translational KE instead. Its
        # local maxima are the samples just before and just after each impact:
        # speeds v0, e·v0 | e·v0, e²·v0 | … so maxima 1/0 and 3/2 are post/pre ratios.
        ke = res.timeseries["kinetic_energy_J"]
        m = case.material.grain_density_kg_m3 * math.pi * case.material.d50_m ** 3 / 6
        pk = [k for k in range(1, len(ke) - 1) if ke[k] >= ke[k - 1] and ke[k] > ke[k + 1] and ke[k] > 1e-6]
        assert len(pk) >= 4
        v = np.sqrt(2 * ke[pk] / m)
        # rows every 0.5 ms: the sampled speed is off by ≤ g·0.5 ms ≈ 5 mm/s of ~1.4 m/s
        # (0.35 %), the ratio by ≤ 2·that/e … rtol 1.5e-2
        np.testing.assert_allclose([v[1] / v[0], v[3] / v[2]], e, rtol=1.5e-2)
        assert v[0] == pytest.approx(math.sqrt(2 * G * case.preparation.drop_height_m), rel=1e-2)
        # the fixed sphere never moved
        first, last = res.snapshots[0], res.snapshots[-1]
        np.testing.assert_array_equal(first["position_m"][0], last["position_m"][0])
    assert res.attrs["dt_s"] > 0 and "t_c" in res.attrs["dt_reason"]
