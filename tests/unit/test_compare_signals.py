"""granbench.compare.signals on synthetic force histories with a known peak, plateau and noise.

Signal (kN/m, 200 Hz like the library's 5 ms time-series interval): zero until
t_a = 0.4 s, then S(1 − e^(−s/0.03)) + P (s/0.04) e^(1 − s/0.04), s = t − t_a,
with S = 0.5 and P = 0.8: true maximum 1.18504 kN/m at 0.44821 s (fine grid),
true static value 0.5.
"""

import math

import numpy as np
import pytest

from granbench.compare import signals as S
from granbench.compare.synthetic import pulse

DT = 0.005
T = np.arange(0.0, 1.5 + 1e-9, DT)
T_A, P, ST = 0.4, 0.8, 0.5


def clean(t):
    return pulse(t, T_A, P, ST)


def true_peak():
    tf = np.linspace(0, 1.5, 150001)
    yf = clean(tf)
    i = int(np.argmax(yf))
    return yf[i], tf[i]


def test_true_peak_of_the_test_signal():
    pk, tpk = true_peak()
    assert pk == pytest.approx(1.18504, abs=1e-4) and tpk == pytest.approx(0.44821, abs=1e-4)


@pytest.mark.parametrize("fc", [15.0, 20.0, 30.0, 50.0])
def test_filter_moves_the_peak_less_than_its_bound(fc):
    # Stated bound (compare/signals.py DEFAULT_CUTOFF_HZ): for a pulse rising over
    # τ = 0.04 s the zero-phase filter moves the peak by less than 0.2/fc in time
    # (0.01 s at 20 Hz, i.e. two samples) and by less than 5 % in value, for fc ≥ 15 Hz.
    pk, tpk = true_peak()
    a = S.analyse_force(T, clean(T), S.FilterSpec(fc))
    assert abs(a.t_peak - tpk) <= max(0.2 / fc, DT)
    assert abs(a.peak - pk) / pk < 0.05
    # the unfiltered, sampled peak as a control: within one sample of the truth
    assert abs(a.t_peak_raw - tpk) <= DT


def test_no_filter_above_nyquist_is_recorded():
    a = S.analyse_force(T, clean(T), S.FilterSpec(150.0))
    np.testing.assert_array_equal(a.filtered, a.raw)
    assert a.settings["cutoff_hz"] is None and "no filter" in a.settings["filter"]


def test_filter_is_zero_phase_on_a_symmetric_pulse():
    y = np.exp(-0.5 * ((T - 0.7) / 0.03) ** 2)
    f = S.lowpass(T, y, S.FilterSpec(20.0))
    assert T[np.argmax(f)] == pytest.approx(0.7, abs=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_noisy_signal_recovers_peak_plateau_and_arrival(seed):
    # noise σ = 0.05 kN/m (10 % of the static value, about 4 % of the peak), white at 200 Hz
    rng = np.random.default_rng(seed)
    y = clean(T) + np.where(T > T_A, rng.normal(0, 0.05, T.size), 0.0)
    a = S.analyse_force(T, y, S.FilterSpec(20.0))
    pk, tpk = true_peak()
    assert abs(a.peak - pk) / pk < 0.08          # filtered noise σ ≈ 0.016 → 8 % holds at > 4σ
    assert abs(a.t_peak - tpk) <= 0.015
    assert a.static == pytest.approx(ST, rel=0.03)
    assert a.plateau.found
    # the pulse term is within 10 % of S (|y − S| < 0.05) from s ≈ 0.22 s on
    assert 0.55 <= a.plateau.t_start <= 0.85 and a.plateau.t_end == pytest.approx(1.5)
    # arrival: 5 % of the peak is crossed at s ≈ 0.004 s after the onset on the clean signal
    assert a.arrival == pytest.approx(T_A, abs=0.01)
    assert a.dynamic_static_ratio == pytest.approx(pk / ST, rel=0.1)


def test_arrival_ignores_noise_before_the_impact():
    y = clean(T).copy()
    y[20] = 0.3  # an isolated early spike above 5 % of the peak, well before the impact
    assert S.arrival_time(T, y, 0.05) == pytest.approx(T_A, abs=DT)
    assert S.first_crossing(T, y, 0.05 * y.max()) == pytest.approx(T[19], abs=DT)


def test_arrival_interpolates_between_samples():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    y = np.array([0.0, 0.0, 1.0, 0.5])
    assert S.arrival_time(t, y, 0.25) == pytest.approx(1.25)


def test_impulse_of_a_known_pulse():
    # half-sine pulse A sin(π (t − t0)/τ) on [t0, t0 + τ]: impulse 2Aτ/π
    A, t0, tau = 1.2, 0.3, 0.08
    t = np.arange(0, 1, 0.0005)
    y = np.where((t >= t0) & (t <= t0 + tau), A * np.sin(np.pi * (t - t0) / tau), 0.0)
    assert S.impulse(t, y) == pytest.approx(2 * A * tau / np.pi, rel=1e-4)
    # and the analysed impulse of the test signal against its integral on a fine grid
    tf = np.linspace(0, 1.5, 300001)
    a = S.analyse_force(T, clean(T))
    assert a.impulse_total == pytest.approx(np.trapezoid(clean(tf), tf), rel=2e-3)


def test_plateau_not_reached_is_flagged():
    y = np.where(T < 1.45, np.sin(2 * np.pi * 2 * T), 0.3)  # ends 0.05 s before the record does
    p = S.detect_plateau(T, y, min_duration=0.1)
    assert not p.found and p.t_start >= 1.4


def test_resample_and_align():
    t = np.array([0.0, 0.01, 0.03, 0.04])
    y = np.array([0.0, 1.0, 3.0, 4.0])
    tn, yn = S.resample(t, y, dt=0.005)
    np.testing.assert_allclose(tn, np.arange(0, 0.0400001, 0.005))
    np.testing.assert_allclose(yn, 100 * tn)
    np.testing.assert_allclose(S.align(t, 0.01), t - 0.01)


def test_normalised_error():
    t = np.arange(0, 1, 0.005)
    b = np.sin(2 * np.pi * t) + 2
    assert S.normalised_error(t, b, t, b) == 0.0
    assert S.normalised_error(t, 1.1 * b, t, b) == pytest.approx(0.1)
    # different sampling of the same curve: error small
    t2 = np.arange(0, 1, 0.003)
    assert S.normalised_error(t2, np.sin(2 * np.pi * t2) + 2, t, b) < 1e-3
    assert math.isnan(S.normalised_error(t, b, t + 5, b))


def test_per_unit_width_uses_the_models_own_width(tmp_path):
    from granbench.compare.synthetic import write_synthetic
    from granbench.cases.results import read_result
    p, truth = write_synthetic(tmp_path / "mpm-a.h5", "mpm", noise_kN_m=0.0, end_time_s=1.0)
    r = read_result(p)
    t, f = S.wall_force_kN_m(r)
    assert r.channel_width_m == truth["width"] == 0.025
    np.testing.assert_allclose(f, pulse(t, truth["t_arrival"], truth["peak_part"], truth["static"]), atol=1e-12)


@pytest.mark.parametrize("f, expected, tol", [(5.0, 1.0, 0.01), (20.0, 0.5, 0.02), (60.0, 0.0, 0.003)])
def test_declared_filter_response(f, expected, tol):
    # order-4 Butterworth run forwards and backwards: gain |H(f)|² = 1 / (1 + (f/fc)^8),
    # i.e. 0.5 (−6 dB) at the 20 Hz cut-off, ≈1 at 5 Hz, 1/(1+3^8) = 1.5e-4 at 60 Hz
    t = np.arange(0, 4, DT)
    y = np.sin(2 * np.pi * f * t)
    out = S.lowpass(t, y, S.FilterSpec(20.0, 4))
    mid = slice(len(t) // 4, 3 * len(t) // 4)   # away from the edges
    gain = np.sqrt(2) * np.std(out[mid])
    assert gain == pytest.approx(expected, abs=tol)
    assert gain == pytest.approx(1 / (1 + (f / 20.0) ** 8), abs=tol)


def test_arrival_of_a_sharp_onset_is_not_spread_back_by_the_filter():
    """A force that jumps from exactly 0 to its peak at 24 ms (a block hitting a wall):
    the arrival is that instant within one 2 ms sample, although the 20 Hz zero-phase
    filter spreads the step backwards over ~1/f_c = 50 ms (the filtered signal alone
    would put the arrival near t = 0)."""
    t = np.arange(0.0, 0.4, 0.002)
    f = np.where(t < 0.024, 0.0, np.where(t < 0.03, 1.5, 0.2))
    a = S.analyse_force(t, f)
    assert a.arrival == pytest.approx(0.024, abs=0.002)
    assert S.arrival_time(a.t, a.filtered, 0.05, a.peak) < 0.015  # what the filtered signal says
