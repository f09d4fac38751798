"""Force signals: per-unit-width forces, alignment, resampling, a declared
zero-phase low-pass filter, and the measures taken from a force history.

Units: time in s, forces per unit channel width in kN/m (each model's force in
N divided by its own ``channel_width_m``, DESIGN.md §2), impulses in kN·s/m.

Every measure states its definition here once; the report and the metrics
table take them from :func:`analyse_force`, which records every setting it
used (cut-off, order, plateau tolerance, arrival fraction) next to the values.

Definitions
-----------
- filter: Butterworth low-pass of order ``order`` applied forwards and
  backwards (``scipy.signal.sosfiltfilt``), so it has no phase lag; the
  effective amplitude response is |H|² (−6 dB at the cut-off). The signal is
  first resampled onto a uniform time base (linear interpolation). A cut-off at
  or above the Nyquist frequency means "no filter" and is recorded as such.
- peak: the largest filtered value and its time (the raw maximum is reported
  beside it: on DEM histories it is dominated by single collisions).
- arrival time: the time the raw force rises through ``arrival_fraction``
  of the peak on its way to the peak (last upward crossing before the peak, so
  pre-impact noise does not count), linearly interpolated between samples, at
  the level ``arrival_fraction`` × the filtered peak. Measured on the raw
  signal because a zero-phase filter spreads a sharp onset backwards by about
  1/f_c (a block hitting the wall at 24 ms read as 0.3 ms on the filtered one).
- static (residual) force: mean of the filtered force over the plateau window;
  the window is the longest final stretch of the record over which the
  filtered force, smoothed by a centred running mean over ``smooth_s``, stays
  inside the band m ± max(rel_tol·|m|, abs_tol·peak, 3σ), m being the window's
  own mean (fixed-point iteration from the mean of the last ``smooth_s``) and σ the
  noise of the running mean about its linear trend in the last 20 %. A plateau shorter than ``min_plateau_s`` is reported as
  not reached (``plateau_found = False``), as is one whose smoothed force leaves
  the band about its own mean and the static force is then the
  mean over that short final stretch, flagged.
- impulse: trapezoidal integral of the raw force over the whole record; the
  impact impulse is the integral from the arrival time to the start of the
  plateau.
- dynamic-to-static ratio: peak / static.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy import signal as _sig

DEFAULT_CUTOFF_HZ = 20.0
"""Default low-pass cut-off, Hz. The laboratory impact rises over ≈ 0.05–0.2 s
(content well below 20 Hz); grain-scale collision noise in DEM is at 10²–10³
Hz. 20 Hz keeps the impact peak (see tests/unit/test_compare_signals.py for
the bound on how far the filter moves it) and removes the collision noise."""
DEFAULT_ORDER = 4
DEFAULT_ARRIVAL_FRACTION = 0.05
DEFAULT_PLATEAU_REL_TOL = 0.10
DEFAULT_PLATEAU_ABS_TOL = 0.03
DEFAULT_MIN_PLATEAU_S = 0.10
DEFAULT_PLATEAU_SMOOTH_S = 0.05
NOISE_BAND_CAP = 0.25
"""The noise term 3σ of the plateau band is capped at this fraction of the peak, so a
record that never settles (σ then measures the trend, not noise) is not called a plateau."""
MIN_SAMPLES = 3
"""The fewest samples a force history needs for its measures (the plateau test fits a line
through the last three or more); a shorter one, or one holding a non-finite value, gives NaN
measures with the reason in ``settings["note"]`` instead of an exception (issue 24 item 10)."""
MAX_UNIFORM_SAMPLES = 4_000_000
"""The most samples the uniform time base may have (4 × the schema's bound on stored rows):
a record whose median interval is far below its span (times 0, 1e-12, 2e-12, 1e6 s) would
otherwise allocate without bound; its measures are NaN with the reason instead."""


# ------------------------------------------------------------------ extraction
def wall_force_kN_m(result, wall: str = "retaining", component: str = "normal"):
    """(t [s], F [kN/m]) of one wall's force component per unit channel width.

    ``component``: "normal" (compression positive), "tangential", or "x"/"y"/"z"
    of the vector. Divides by the model's own ``channel_width_m``.
    """
    ts = result.timeseries
    if component in ("normal", "tangential"):
        key = f"force_{wall}_{component}_N"
        if key not in ts:
            raise KeyError(f"{result.path}: no time series {key!r}")
        f = np.asarray(ts[key], float)
    else:
        f = np.asarray(ts[f"force_{wall}_N"], float)[:, "xyz".index(component)]
    return np.asarray(ts["time_s"], float), f / result.channel_width_m / 1e3


# ------------------------------------------------------------------ time base
def uniform_dt(t) -> float:
    """Median sample interval of ``t``, s."""
    t = np.asarray(t, float)
    if len(t) < 2:
        raise ValueError("need at least two samples")
    return float(np.median(np.diff(t)))


def resample(t, y, dt: float | None = None, t_new=None, t_start=None, t_end=None):
    """Linear resampling of y(t) onto ``t_new`` or a uniform base of step ``dt``.

    Returns (t_new, y_new). y may be (T,) or (T, k). Points outside [t0, t1]
    of the input are not extrapolated (the uniform base stays inside them).
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    order = np.argsort(t, kind="stable")
    t, y = t[order], y[order]
    if t_new is None:
        dt = uniform_dt(t) if dt is None else float(dt)
        a = t[0] if t_start is None else max(t[0], t_start)
        b = t[-1] if t_end is None else min(t[-1], t_end)
        n = int(math.floor((b - a) / dt + 1e-9)) + 1
        t_new = a + dt * np.arange(n)
    t_new = np.asarray(t_new, float)
    if y.ndim == 1:
        return t_new, np.interp(t_new, t, y)
    return t_new, np.stack([np.interp(t_new, t, y[:, k]) for k in range(y.shape[1])], axis=1)


def align(t, t_ref: float):
    """Shift a time base so that ``t_ref`` (e.g. the first-contact time) becomes 0."""
    return np.asarray(t, float) - float(t_ref)


# ------------------------------------------------------------------ filter
@dataclass(frozen=True)
class FilterSpec:
    """A declared zero-phase Butterworth low-pass (recorded in tables and figures)."""

    cutoff_hz: float | None = DEFAULT_CUTOFF_HZ
    order: int = DEFAULT_ORDER

    def describe(self, fs: float | None = None) -> str:
        if self.cutoff_hz is None or (fs is not None and self.cutoff_hz >= 0.5 * fs):
            return "no filter (cut-off ≥ Nyquist or none)"
        return (f"zero-phase Butterworth low-pass, order {self.order} (×2 passes, sosfiltfilt), "
                f"cut-off {self.cutoff_hz:g} Hz")


def lowpass(t, y, spec: FilterSpec = FilterSpec()):
    """Zero-phase low-pass of y(t); t must be (close to) uniform — resample first.

    Returns the filtered array (same shape). A cut-off ≥ Nyquist, None, or a
    record too short for the filter's padding returns y unchanged.
    """
    y = np.asarray(y, float)
    if spec.cutoff_hz is None:
        return y.copy()
    dt = uniform_dt(t)
    fs = 1.0 / dt
    if spec.cutoff_hz >= 0.5 * fs:
        return y.copy()
    sos = _sig.butter(spec.order, spec.cutoff_hz, btype="low", fs=fs, output="sos")
    padlen = min(3 * (2 * len(sos) + 1), len(y) - 1)
    if len(y) < 4:
        return y.copy()
    return _sig.sosfiltfilt(sos, y, axis=0, padlen=padlen)


# ------------------------------------------------------------------ measures
def peak(t, y) -> tuple[float, float]:
    """(max value, its time)."""
    y = np.asarray(y, float)
    i = int(np.nanargmax(y))
    return float(y[i]), float(np.asarray(t)[i])


def first_crossing(t, y, level: float) -> float:
    """First time y reaches ``level`` (linear interpolation); NaN if never."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    above = np.nonzero(y >= level)[0]
    if len(above) == 0:
        return math.nan
    i = int(above[0])
    if i == 0:
        return float(t[0])
    y0, y1 = y[i - 1], y[i]
    return float(t[i - 1] + (level - y0) / (y1 - y0) * (t[i] - t[i - 1]))


def arrival_time(t, y, fraction: float = DEFAULT_ARRIVAL_FRACTION, peak_value: float | None = None) -> float:
    """Time the force rises through ``fraction`` × peak on its way to the peak.

    Counted back from the peak: the last upward crossing of the level before the
    peak time, so noise before the impact that touches the level does not count
    (linear interpolation between samples). NaN if the peak is ≤ 0.
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    ip = int(np.nanargmax(y))
    p = float(y[ip]) if peak_value is None else peak_value
    if not p > 0:
        return math.nan
    level = fraction * p
    below = np.nonzero(y[:ip + 1] < level)[0]
    if len(below) == 0:
        return float(t[0])
    i = int(below[-1]) + 1
    y0, y1 = y[i - 1], y[i]
    return float(t[i - 1] + (level - y0) / (y1 - y0) * (t[i] - t[i - 1]))


def running_mean(y, n: int):
    """Centred running mean over n samples (edges: shorter windows)."""
    y = np.asarray(y, float)
    n = max(1, int(n))
    if n == 1:
        return y.copy()
    c = np.concatenate([[0.0], np.cumsum(y)])
    i = np.arange(len(y))
    lo = np.clip(i - n // 2, 0, len(y))
    hi = np.clip(i - n // 2 + n, 0, len(y))
    return (c[hi] - c[lo]) / (hi - lo)


@dataclass(frozen=True)
class Plateau:
    value: float            # mean over the window (kN/m)
    std: float              # standard deviation over the window
    t_start: float
    t_end: float
    band: float             # half-width of the tolerance band used
    found: bool             # window at least min_plateau_s long


def detect_plateau(t, y, rel_tol: float = DEFAULT_PLATEAU_REL_TOL, abs_tol: float = DEFAULT_PLATEAU_ABS_TOL,
                   min_duration: float = DEFAULT_MIN_PLATEAU_S, scale: float | None = None,
                   smooth_s: float = DEFAULT_PLATEAU_SMOOTH_S) -> Plateau:
    """The final stretch where y stays within m ± band (see the module docstring).

    The test runs on a centred running mean of y over ``smooth_s`` (so that
    residual noise does not end a plateau); band = max(rel_tol·|m|,
    abs_tol·scale, 3·σ) with σ the standard deviation of the running mean about
    its linear trend over the final 20 % of the record (its noise level), the 3σ
    term capped at NOISE_BAND_CAP·scale. ``scale`` defaults to max|y|.
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    n = len(y)
    if n < MIN_SAMPLES or not np.isfinite(y).all():
        # too short to tell a plateau (or not a finite signal): no plateau, NaN values
        return Plateau(value=math.nan, std=math.nan, t_start=math.nan, t_end=float(t[-1]) if n else math.nan,
                       band=math.nan, found=False)
    scale = float(np.nanmax(np.abs(y))) if scale is None else float(scale)
    dt = uniform_dt(t)
    ys = running_mean(y, int(round(smooth_s / dt)) if smooth_s else 1)
    tail = min(n, max(3, n // 5))
    tt = t[-tail:] - t[-tail]
    sigma = float(np.std(ys[-tail:] - np.polyval(np.polyfit(tt, ys[-tail:], 1), tt)))
    k_end = min(n, max(3, int(round(smooth_s / dt)) if smooth_s else 3))
    m = float(np.mean(y[-k_end:]))
    start = n - k_end

    def band_of(m):
        return max(rel_tol * abs(m), abs_tol * scale, min(3.0 * sigma, NOISE_BAND_CAP * scale))

    for _ in range(50):
        out = np.nonzero(np.abs(ys - m) > band_of(m))[0]
        new_start = int(out[-1]) + 1 if len(out) else 0
        if new_start >= n - k_end:  # even the last samples disagree: keep the final window
            new_start = n - k_end
        m_new = float(np.mean(y[new_start:]))
        if new_start == start and abs(m_new - m) <= 1e-12 * max(1.0, abs(m)):
            break
        start, m = new_start, m_new
    seg = y[start:]
    value = float(np.mean(seg))
    band = band_of(value)
    consistent = bool(np.max(np.abs(ys[start:] - value)) <= band * (1 + 1e-9))
    return Plateau(value=value, std=float(np.std(seg)), t_start=float(t[start]), t_end=float(t[-1]), band=band,
                   found=bool(consistent and t[-1] - t[start] >= min_duration))


def impulse(t, y, t0: float | None = None, t1: float | None = None) -> float:
    """∫ y dt over [t0, t1] (the whole record by default), trapezoidal."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    mask = np.ones_like(t, bool)
    if t0 is not None:
        mask &= t >= t0
    if t1 is not None:
        mask &= t <= t1
    if mask.sum() < 2:
        return 0.0
    return float(np.trapezoid(y[mask], t[mask]))


# ------------------------------------------------------------------ all at once
RISE_FRACTION = 0.9
"""The static-force fraction of :attr:`ForceAnalysis.t_rise90`."""


@dataclass
class ForceAnalysis:
    """Everything derived from one force history (kN/m, s), with its settings."""

    t: np.ndarray                 # uniform time base, s (since release)
    raw: np.ndarray               # resampled raw force, kN/m
    filtered: np.ndarray          # filtered force, kN/m
    peak: float
    t_peak: float
    peak_raw: float
    t_peak_raw: float
    arrival: float
    plateau: Plateau
    impulse_total: float          # kN·s/m
    impulse_impact: float         # kN·s/m, arrival → plateau start
    settings: dict = field(default_factory=dict)

    @property
    def static(self) -> float:
        return self.plateau.value

    @property
    def dynamic_static_ratio(self) -> float:
        s = self.plateau.value
        return self.peak / s if s > 0 else math.nan

    @property
    def t_rise90(self) -> float:
        """The first time (s) the filtered force reaches 90 % of the static force, at or after the
        arrival: the loading time of the wall. Unlike the time of the maximum, it is well
        conditioned when the history rises to a plateau without an overshoot (a 30° chute: its
        maximum can sit anywhere on the plateau); NaN without a static force or an arrival."""
        s = self.plateau.value
        if not (math.isfinite(s) and s > 0 and math.isfinite(self.arrival)) or not len(self.t):
            return math.nan
        hit = np.nonzero((self.t >= self.arrival) & (self.filtered >= RISE_FRACTION * s))[0]
        return float(self.t[hit[0]]) if len(hit) else math.nan

    def summary(self) -> dict:
        p = self.plateau
        return {"peak_kN_m": self.peak, "t_peak_s": self.t_peak, "t_rise90_s": self.t_rise90,
                "peak_raw_kN_m": self.peak_raw,
                "t_peak_raw_s": self.t_peak_raw, "arrival_s": self.arrival, "static_kN_m": p.value,
                "static_std_kN_m": p.std, "plateau_start_s": p.t_start, "plateau_end_s": p.t_end,
                "plateau_found": p.found, "impulse_kNs_m": self.impulse_total,
                "impulse_impact_kNs_m": self.impulse_impact, "dynamic_static_ratio": self.dynamic_static_ratio}


def analyse_force(t, f, spec: FilterSpec = FilterSpec(), arrival_fraction: float = DEFAULT_ARRIVAL_FRACTION,
                  rel_tol: float = DEFAULT_PLATEAU_REL_TOL, abs_tol: float = DEFAULT_PLATEAU_ABS_TOL,
                  min_plateau_s: float = DEFAULT_MIN_PLATEAU_S, dt: float | None = None,
                  not_measured: str | None = None) -> ForceAnalysis:
    """Resample, filter and measure one force history (kN/m over s). A history that cannot be
    measured (fewer than :data:`MIN_SAMPLES` rows, a non-finite time or force, a time base beyond
    :data:`MAX_UNIFORM_SAMPLES`), or that the caller says is no measure (``not_measured``: why, e.g.
    a case without a retaining wall), gives NaN measures and says why in ``settings["note"]``."""
    why = not_measured or unmeasurable(t, f, dt)
    if why:
        return _unmeasured(t, f, spec, arrival_fraction, rel_tol, abs_tol, min_plateau_s, why)
    tu, raw = resample(t, f, dt=dt)
    fs = 1.0 / uniform_dt(tu)
    filt = lowpass(tu, raw, spec)
    pk, tpk = peak(tu, filt)
    pkr, tpkr = peak(tu, raw)
    # arrival on the RAW signal at the filtered peak's level: a zero-phase filter spreads a
    # sharp onset backwards by ~1/f_c (a block hitting the wall at 24 ms read as 0.3 ms)
    arr = arrival_time(tu, raw, arrival_fraction, pk)
    pl = detect_plateau(tu, filt, rel_tol, abs_tol, min_plateau_s, scale=pk)
    imp = impulse(tu, raw)
    imp_i = impulse(tu, raw, arr, pl.t_start) if math.isfinite(arr) else math.nan
    applied = spec.cutoff_hz is not None and spec.cutoff_hz < 0.5 * fs
    settings = {"filter": spec.describe(fs), "cutoff_hz": spec.cutoff_hz if applied else None,
                "filter_order": spec.order if applied else None, "sample_rate_hz": fs,
                "arrival_fraction": arrival_fraction, "plateau_rel_tol": rel_tol,
                "plateau_abs_tol_of_peak": abs_tol, "min_plateau_s": min_plateau_s}
    return ForceAnalysis(t=tu, raw=raw, filtered=filt, peak=pk, t_peak=tpk, peak_raw=pkr, t_peak_raw=tpkr,
                         arrival=arr, plateau=pl, impulse_total=imp, impulse_impact=imp_i, settings=settings)


def unmeasurable(t, f, dt: float | None = None) -> str | None:
    """Why the force history f(t) (s, kN/m) cannot be measured, or None: fewer than
    :data:`MIN_SAMPLES` rows, a non-finite time or force, times that do not increase, or a
    uniform time base (span / median interval) beyond :data:`MAX_UNIFORM_SAMPLES` samples."""
    t = np.asarray(t, float)
    f = np.asarray(f, float)
    n = len(t)
    if n < MIN_SAMPLES:
        return f"not enough rows: {n} < {MIN_SAMPLES} (a force history needs at least {MIN_SAMPLES} to be measured)"
    bad = int(np.count_nonzero(~np.isfinite(f))) + int(np.count_nonzero(~np.isfinite(t)))
    if bad:
        return f"the force history holds {bad} non-finite value(s) (NaN or inf): no measure is taken"
    steps = np.diff(t)
    if not (steps > 0).all():
        return "its times do not increase strictly"
    step = float(np.median(steps)) if dt is None else float(dt)
    if not step > 0 or (t[-1] - t[0]) / step + 1 > MAX_UNIFORM_SAMPLES:
        return (f"its uniform time base would have {(t[-1] - t[0]) / step + 1:.3g} samples (span "
                f"{t[-1] - t[0]:.6g} s / interval {step:.3g} s), more than {MAX_UNIFORM_SAMPLES:,}")
    return None


def _unmeasured(t, f, spec, arrival_fraction, rel_tol, abs_tol, min_plateau_s, why) -> ForceAnalysis:
    """A ForceAnalysis of NaN measures (the record as given, unfiltered) that says ``why``."""
    t = np.asarray(t, float)
    f = np.asarray(f, float)
    nan = math.nan
    pl = Plateau(value=nan, std=nan, t_start=nan, t_end=float(t[-1]) if len(t) else nan, band=nan, found=False)
    settings = {"filter": f"none: {why}", "cutoff_hz": None, "filter_order": None, "sample_rate_hz": nan,
                "arrival_fraction": arrival_fraction, "plateau_rel_tol": rel_tol, "plateau_abs_tol_of_peak": abs_tol,
                "min_plateau_s": min_plateau_s, "note": why}
    return ForceAnalysis(t=t.copy(), raw=f.copy(), filtered=f.copy(), peak=nan, t_peak=nan, peak_raw=nan,
                         t_peak_raw=nan, arrival=nan, plateau=pl, impulse_total=nan, impulse_impact=nan,
                         settings=settings)


def normalised_error(t_a, y_a, t_b, y_b, t0: float | None = None, t1: float | None = None,
                     dt: float | None = None) -> float:
    """‖a − b‖₂ / ‖b‖₂ on a common uniform time base over the overlap of both records
    (restricted to [t0, t1] if given): the error of history a against reference b."""
    t_a, t_b = np.asarray(t_a, float), np.asarray(t_b, float)
    a0, a1 = max(t_a[0], t_b[0]), min(t_a[-1], t_b[-1])
    if t0 is not None:
        a0 = max(a0, t0)
    if t1 is not None:
        a1 = min(a1, t1)
    if not a1 > a0:
        return math.nan
    dt = dt or min(uniform_dt(t_a), uniform_dt(t_b))
    tc, ya = resample(t_a, y_a, dt=dt, t_start=a0, t_end=a1)
    _, yb = resample(t_b, y_b, t_new=tc)
    nb = float(np.sqrt(np.sum(yb ** 2)))
    return float(np.sqrt(np.sum((ya - yb) ** 2)) / nb) if nb > 0 else math.nan


def as_dict(obj) -> dict:
    return asdict(obj)
