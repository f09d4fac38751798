"""The seed's bouncing sphere pair (sphere_pair): rebound heights follow e_n² per bounce, and the
two contact-parameter forms give the same bounces.

A free sphere falls from rest onto a fixed one. Between contacts it flies ballistically, so the
apex gap above the contact height is h_k = v_k²/(2g), and with a rebound speed e_n v_k the ratio
of successive apexes is e_n². Gravity also acts during each contact: its impulse m g t_c changes
the rebound speed by at most g t_c (of order; the spring-dashpot absorbs part of it), so
|h_k/h_{k−1} − e_n²| ≤ 2 e_n g t_c / v_k — the tolerance used, per bounce (v_k the impact speed).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from granbench.cases.derived import G, viscoelastic_normal
from granbench.cases.loader import load_case
from granbench.cases.results import read_result
from granbench.dem.solver import run
from tests.fakes.util import LIB


def _apexes(t, z, z_contact):
    """Apex gaps (m) of the ballistic flights: local maxima of z − z_contact above contact, refined by
    the parabola through the three rows around each maximum (rows every 2e-5 s)."""
    gap = z - z_contact
    out = []
    for k in range(1, len(gap) - 1):
        if gap[k] > 0 and gap[k] >= gap[k - 1] and gap[k] > gap[k + 1]:
            a, b, c = gap[k - 1], gap[k], gap[k + 1]
            den = a - 2 * b + c
            out.append(b - 0.125 * (a - c) ** 2 / den if den else b)
    return np.array(out)


def _ratios(result, pair):
    r = result.case.material.d50_m / 2
    z = result.timeseries["tracked_position_m"][:, pair, 2]
    h0 = result.case.preparation.drop_height_m
    apex = np.concatenate([[h0], _apexes(result.time_s, z, 2 * r)])
    return apex, apex[1:] / apex[:-1]


@pytest.fixture(scope="module")
def double(tmp_path_factory):
    out = tmp_path_factory.mktemp("pair") / "dem.h5"
    return read_result(run(load_case("sphere_pair:double", ["run.end_time_s=0.02"]), out))


@pytest.mark.parametrize("pair,e", [(0, 0.7), (1, 0.35)])
def test_rebound_heights_follow_e_squared(double, pair, e):
    apex, ratio = _ratios(double, pair)
    t_c = double.case.contact.contact_time_s
    n = 4 if e > 0.5 else 2          # bounces that stay well above the row spacing (2e-5 s)
    assert len(ratio) >= n
    v = np.sqrt(2 * G * apex[:n])    # impact speed of bounce k
    tol = 2 * e * G * t_c / v
    assert np.all(np.abs(ratio[:n] - e * e) <= tol), (ratio[:n], e * e, tol)


def test_both_contact_forms_give_the_same_bounces(tmp_path, double):
    """The stiffness form with k_n = m ω0², β of (t_c, e_n) (m_eff = m: the partner is fixed)
    gives the same normal contact as the visco-elastic form: apex heights equal to 1e-9 relative
    (the two forms compute the same k_n and c_n up to rounding)."""
    c = load_case("sphere_pair")
    m = c.material.grain_density_kg_m3 * math.pi * c.material.d50_m ** 3 / 6
    w2, beta = viscoelastic_normal(c.contact.contact_time_s, c.contact.restitution_normal)
    text = (LIB / "sphere_pair.toml").read_text()
    text = text.replace("contact_time_s = 1.0e-4\nrestitution_normal = 0.7\nrestitution_tangential = 0.7\n",
                        f"kn_N_m = {w2 * m!r}\nks_N_m = {0.5 * w2 * m!r}\ndamping_ratio = {beta!r}\n")
    assert "kn_N_m" in text
    p = tmp_path / "pair_stiff.toml"
    p.write_text(text)
    # same time step as the visco-elastic run (dt = 1e-6 s)
    dt = float(double.attrs["dt_s"])
    stiff = read_result(run(load_case(str(p), ["run.end_time_s=0.02", f"numerics.dem.dt_s={dt!r}"]),
                            tmp_path / "stiff.h5"))
    assert stiff.attrs["dt_s"] == double.attrs["dt_s"]
    a_ve, _ = _ratios(double, 0)
    a_st, _ = _ratios(stiff, 0)
    k = min(len(a_ve), len(a_st), 6)
    assert np.allclose(a_st[:k], a_ve[:k], rtol=1e-9, atol=0)
