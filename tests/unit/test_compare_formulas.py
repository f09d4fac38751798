"""Design formulas against hand numbers, and the reference data with provenance."""

import math

import pytest

from granbench.cases import load_case
from granbench.compare import formulas as F
from granbench.compare import references as R

RHO = 2650 * (1 - 0.48)   # 1378 kg/m³


def test_hydrostatic_by_hand():
    # ½ · 1 · 1378 · 9.81 · 0.1² · cos 40° = 0.5 · 1378 · 9.81 · 0.01 · 0.766044 = 51.779 N/m
    assert F.hydrostatic(0.1, RHO, math.radians(40)) == pytest.approx(51.779, rel=1e-4)
    assert F.hydrostatic(0.1, RHO, math.radians(40), k=0.2) == pytest.approx(0.2 * 51.779, rel=1e-4)


def test_hydrodynamic_by_hand():
    # 1 · 1378 · 2² · 0.1 = 551.2 N/m; α = 2.5 → 1378 N/m
    assert F.hydrodynamic(2.0, 0.1, RHO) == pytest.approx(551.2)
    assert F.hydrodynamic(2.0, 0.1, RHO, alpha=2.5) == pytest.approx(1378.0)


def test_combined_and_band():
    e = F.estimate(0.1, 2.0, RHO, math.radians(40.0))
    assert e.theta_rad == math.radians(40.0)
    assert e.hydrostatic_kN_m == pytest.approx(0.051779, rel=1e-4)
    assert e.hydrodynamic_kN_m == pytest.approx(0.5512)
    assert e.combined_kN_m == pytest.approx(0.051779 + 0.5512, rel=1e-5)
    assert e.alpha_band == (1.0, 2.5)
    assert e.band_kN_m[0] == pytest.approx(0.051779 + 0.5512, rel=1e-5)
    assert e.band_kN_m[1] == pytest.approx(0.051779 + 1.378, rel=1e-5)
    d = e.as_dict()
    assert d["combined_band_hi_kN_m"] == e.band_kN_m[1]
    assert set(F.SOURCES) == {"k", "alpha"}


def test_measurements_with_provenance_match_the_cases():
    for name in ("chute_30", "chute_40"):
        m = R.measurement(name)
        case = load_case(name)
        assert m.peak_kN_m == case.reference.measured_peak_force_kN_m
        assert "founding paper" in m.source and "Impact of dry granular flows" in m.source and m.applies
        assert "ref. [5]" in m.original
    assert R.measurement("chute_30").peak_kN_m == 0.3 and R.measurement("chute_40").peak_kN_m == 0.8
    small = R.for_case(load_case("chute_40:small"))
    assert small.peak_kN_m == 0.8 and not small.applies and "orientation only" in small.label()
    assert R.measurement("bounce") is None
