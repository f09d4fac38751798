"""The Python API's core: :func:`load` a result file as a :class:`Run`, :func:`run` a case,
:func:`load_case`. The commands' twins (list and show cases, sweep, import, export, report,
metrics across results, score) are in :mod:`granbench.api_commands`; the column-naming rule of
every frame is in :mod:`granbench.api_frames`; the exceptions in :mod:`granbench.errors`.

Loaded by ``granbench/__init__.py`` on first use of one of its names. It may import every
layer below it (the contract, the runner, compare); only the command line imports it.
"""

from __future__ import annotations

import contextlib
import math
import numbers
import os
from pathlib import Path, PosixPath
from typing import Iterable, Mapping

import numpy as np
import pandas as pd

from granbench.cases.loader import load_case as _load_case
from granbench.cases.results import read_result
from granbench.cases.results_layout import SNAPSHOT_FIELDS
from granbench.cases.schema import Case

from .api_frames import snapshot_frame, split_columns
from .errors import ArgumentError, RunError, SolverRefused, translate

__all__ = ["ArgumentError", "ResultPath", "Run", "RunError", "load", "load_case", "run", "split_columns"]


class ResultPath(PosixPath):
    """The path of a result file (a :class:`pathlib.Path`) that :func:`run` returns; ``.load()``
    reads it as a :class:`Run`."""

    def load(self, allow_incomplete: bool = False) -> "Run":
        return load(self, allow_incomplete=allow_incomplete)


def _refuse(where: str, name: str, value, rule: str):
    r = repr(value)
    raise ArgumentError(f"{where}: argument {name} = {r if len(r) <= 80 else r[:77] + '...'}: {rule}")


def _real(where: str, name: str, value, rule: str) -> float:
    """``value`` as a finite float (a bool, a string or a non-finite number is refused)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        _refuse(where, name, value, rule)
    v = float(value)
    if not math.isfinite(v):
        _refuse(where, name, value, rule)
    return v


def _spec(where: str, spec) -> str:
    if not isinstance(spec, (str, os.PathLike)):
        _refuse(where, "spec", spec, "a case is a library name or a TOML path (str or os.PathLike), optionally "
                                     "':variant'")
    return os.fspath(spec)


def _toml(where: str, key: str, v) -> str:
    """A Python value as the TOML literal of an override (what ``--set KEY=VALUE`` takes)."""
    import json
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, numbers.Integral):
        return str(int(v))
    if isinstance(v, numbers.Real):
        f = float(v)
        return repr(f) if math.isfinite(f) else ("nan" if f != f else ("inf" if f > 0 else "-inf"))
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)        # a TOML basic string
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml(where, key, x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{k} = {_toml(where, key, x)}" for k, x in v.items()) + " }"
    _refuse(where, f"overrides[{key!r}]", v, "a value is a bool, number, string, list or dict (a TOML value)")


def _overrides(where: str, overrides) -> tuple:
    """The overrides as a tuple of ``"block.key=value"`` strings: a dict ``{"block.key": value}``
    (values as Python: 35, True, "hertz_mindlin", [0.0, 0.1], {"model": "mu_i", …}), a single
    string (ONE override, not its characters), an iterable of strings, or None (none)."""
    if overrides is None:
        return ()
    if isinstance(overrides, str):
        return (overrides,)
    if isinstance(overrides, Mapping):
        out = []
        for k, v in overrides.items():
            if not isinstance(k, str):
                _refuse(where, "overrides", k, 'a key of the overrides is a string "block.key"')
            out.append(f"{k}={_toml(where, k, v)}")
        return tuple(out)
    if isinstance(overrides, (bytes, bytearray)) or not isinstance(overrides, Iterable):
        _refuse(where, "overrides", overrides, 'a dict {"block.key": value}, a string "block.key=value" or a '
                                               "list of them")
    out = tuple(overrides)
    for i, o in enumerate(out):
        if not isinstance(o, str):
            _refuse(where, f"overrides[{i}]", o, 'an override is a string "block.key=value"')
    return out


def load_case(spec, overrides=()) -> Case:
    """The validated case ``spec`` (a library name or a TOML path, optionally ``:variant``) with
    ``overrides`` applied: a dict ``{"geometry.inclination_deg": 35}``, a string
    ``"block.key=value"`` or a list of them (:func:`cases.loader.load_case`). A broken rule raises
    :class:`granbench.errors.CaseError` naming the file, the key, the value and the rule."""
    where = "granbench.load_case"
    spec, overrides = _spec(where, spec), _overrides(where, overrides)
    with translate():
        return _load_case(spec, overrides)


# ------------------------------------------------------------------ metrics
def _is_number(v) -> bool:
    return isinstance(v, (bool, np.bool_)) or (isinstance(v, numbers.Real) and not isinstance(v, str))


@contextlib.contextmanager
def _keep_matplotlib_backend():
    """granbench.compare.report / compare.report_bodies call ``matplotlib.use("Agg")`` when first
    imported (they draw reports headless). Importing them for their analysis alone must not
    switch a user's interactive backend (nor close their open figures): the call is made a
    no-op while they are imported; their figures are not drawn by :meth:`Run.metrics`."""
    try:
        import matplotlib
    except ImportError:  # pragma: no cover — a dependency of the project
        yield
        return
    use = matplotlib.use
    matplotlib.use = lambda *a, **k: None
    try:
        yield
    finally:
        matplotlib.use = use


def _analyse(result, settings):
    """(metrics dict, unit table) of a result, by its case family (compare/families.py: compare.metrics
    for a chute case, compare.report_bodies for a bodies case)."""
    fam = _family(result)
    return fam.analyse(result, settings), fam.units


def _family(result):
    from granbench.compare.families import family
    with _keep_matplotlib_backend():     # a bodies family imports compare.report_bodies (matplotlib)
        return family(result.case)


# ------------------------------------------------------------------ the Run
_FIELD_UNITS = {k: v[0] for k, v in SNAPSHOT_FIELDS.items()}


def _plain(v):
    if isinstance(v, bytes):
        return v.decode(errors="replace")
    if isinstance(v, np.generic):
        return v.item()
    return v


class Run:
    """One result file read into memory (:func:`load`).

    ``case``: the validated :class:`cases.schema.Case`; ``meta``: the file's root attributes
    (solver, solver_version, dt_s, dt_reason, steps, completed, failure, channel_width_m,
    wall_seconds, case_label, …; ``target_*`` when the runner made it) as plain Python values;
    ``timeseries``: a DataFrame indexed by ``time_s``; ``snapshots``: one long DataFrame, a row per
    point per snapshot time (the naming rule of both: :mod:`granbench.api_frames`); ``result``: the
    underlying :class:`cases.results.Result` (the raw arrays, numerics, extra).
    """

    def __init__(self, result):
        self.result = result
        self.path = Path(result.path)
        self.case = result.case
        self.meta = {k: _plain(v) for k, v in result.attrs.items()}
        self._timeseries = None
        self._snapshots = None
        self._metrics = None

    def __repr__(self):
        rows = len(self.result.timeseries.get("time_s", ()))
        state = "completed" if self.completed else "incomplete"
        return (f"<granbench.Run {self.case.label} {self.solver}: {rows} rows, {len(self.result.snapshots)} "
                f"snapshots, {state}, {self.path}>")

    @property
    def solver(self) -> str:
        """``dem``, ``mpm``, … or ``external:NAME`` for an import."""
        return str(self.meta.get("solver", ""))

    @property
    def completed(self) -> bool:
        return bool(self.meta.get("completed", False))

    @property
    def channel_width_m(self) -> float:
        """The model's width (m): divide a force by it for the force per unit width (N/m)."""
        return float(self.meta["channel_width_m"])

    @property
    def timeseries(self) -> pd.DataFrame:
        """The time series: scalar float64 columns (N, J, m, Pa, … in ``attrs["units"]``) indexed by
        ``time_s`` (s), one row per output time (built once; :func:`granbench.api_frames.split_columns`)."""
        if self._timeseries is None:
            r = self.result
            self._timeseries = split_columns(r.timeseries, r.units, [b.name for b in self.case.bodies],
                                             r.wall_pressure_edges_m)
        return self._timeseries

    @property
    def snapshot_times_s(self) -> list[float]:
        """The snapshot times (s), in order."""
        return [float(s.time_s) for s in self.result.snapshots]

    @property
    def snapshots(self) -> pd.DataFrame:
        """Every snapshot as one long frame: a row per point (grain, material point) per snapshot,
        MultiIndex (``time_s`` s, ``point``), columns ``position_x_m`` … ``velocity_x_m_s`` …
        ``mass_kg``, ``volume_m3`` (and ``radius_m``, ``angular_velocity_x_rad_s``, ``stress_xx_Pa``,
        ``id``, ``colour`` where the solver writes them); units in ``attrs["units"]``
        (:func:`granbench.api_frames.snapshot_frame`). ``df.xs(t, level="time_s")`` is one snapshot."""
        if self._snapshots is None:
            self._snapshots = snapshot_frame(self.result.snapshots, _FIELD_UNITS)
        return self._snapshots

    def snapshot(self, t: float) -> pd.DataFrame:
        """The snapshot nearest to time ``t`` (s, a finite number: NaN or inf is an
        :class:`ArgumentError`; the earlier one on a tie) as a frame indexed by ``point``, with the
        columns of :attr:`snapshots`; ``attrs["time_s"]`` is its time (s). No snapshot: LookupError."""
        t = _real("Run.snapshot", "t", t, "a time in s: a finite number")
        snaps = self.result.snapshots
        if not snaps:
            raise LookupError(f"{self.path}: the file holds no snapshot")
        times = np.array([s.time_s for s in snaps], float)
        # clamped first: for a huge t (1e300) times − t rounds to one value for every snapshot and the
        # tie went to the first one (t = 0) instead of the last
        t = min(max(t, float(times[0])), float(times[-1]))
        s = snaps[int(np.argmin(np.abs(times - t)))]
        df = snapshot_frame([s], _FIELD_UNITS).droplevel("time_s")
        df.attrs["time_s"] = float(s.time_s)
        return df

    def _computed(self, settings=None):
        if settings is not None:
            _check_settings(self.result, settings)
            return _metrics_frame(*_analyse(self.result, settings))
        if self._metrics is None:
            self._metrics = _metrics_frame(*_analyse(self.result, None))
        return self._metrics

    def metrics(self, settings=None) -> pd.DataFrame:
        """The run's metrics: columns ``metric``, ``value`` (float64; booleans 1/0; NaN: not given),
        ``unit``, ``note`` (why a value is not given, e.g. "the case has no retaining wall: no wall
        force to measure"; "" otherwise) — compare.metrics for a chute case, compare.report_bodies for a bodies case.
        Text entries (case, solver, path, filter, …) are in :attr:`info` instead. ``settings``: a
        :class:`compare.metrics.Settings` (chute) or :class:`compare.report_bodies.BodiesSettings`
        (bodies); default: the report's."""
        frame, _ = self._computed(settings)
        return frame.copy()

    @property
    def info(self) -> dict:
        """The metrics' text entries (case, solver, overrides, solver_version, path, filter, …),
        with the default settings."""
        return dict(self._computed()[1])


def _check_settings(result, settings):
    """``settings`` must be the analysis settings of the result's case family, else ArgumentError."""
    want = _family(result).settings_type
    if not isinstance(settings, want):
        _refuse("Run.metrics", "settings", settings, f"None (the report's settings) or a {want.__module__}."
                f"{want.__name__} (this is a {result.case.geometry.kind} case of the {result.case.family} family)")


def _metrics_frame(m: dict, units: dict) -> tuple[pd.DataFrame, dict]:
    """(frame metric / value / unit / note, the text entries) of a metrics dict; ``note`` says why a
    measure is not given (NaN) where the analysis says (:func:`compare.metrics.not_given`)."""
    from granbench.compare.metrics import not_given
    why = not_given(m)
    rows, info = [], {}
    for k, v in m.items():
        if _is_number(v) or v is None:
            value = math.nan if v is None else float(v)
            rows.append((k, value, units.get(k, ""), why.get(k, "") if not math.isfinite(value) else ""))
        else:
            info[k] = v
    df = pd.DataFrame({"metric": pd.Series([r[0] for r in rows], dtype="object"),
                       "value": pd.Series([r[1] for r in rows], dtype="float64"),
                       "unit": pd.Series([r[2] for r in rows], dtype="object"),
                       "note": pd.Series([r[3] for r in rows], dtype="object")})
    return df, info


# ------------------------------------------------------------------ load / run
def load(path, allow_incomplete: bool = False) -> Run:
    """Read a result file (``.h5``: a run's, or an import's) as a :class:`Run`. An incomplete run's
    file (``*.incomplete.h5``) raises :class:`granbench.errors.IncompleteResultError` unless
    ``allow_incomplete``; a missing, damaged or foreign file :class:`granbench.errors.ResultError`
    naming it."""
    if not isinstance(path, (str, os.PathLike)):
        _refuse("granbench.load", "path", path, "a result file's path (str or os.PathLike)")
    with translate():
        return Run(read_result(os.fspath(path), allow_incomplete=allow_incomplete))


def results_folder(results) -> Path:
    """The results folder as an absolute path: ``results`` (str or os.PathLike, taken from the
    current working folder), or by default ``$GRANBENCH_RESULTS``, else the repository's
    ``results/``. Absolute, because a worker process runs in the project root."""
    from granbench.cases.runner import default_results
    from granbench.cases.runner.targets import results_folder as _folder
    if results is not None and not isinstance(results, (str, os.PathLike)):
        _refuse("granbench", "results", results, "a results folder (str or os.PathLike) or None (the default)")
    with translate():   # an empty results="" is refused like --results '' and GRANBENCH_RESULTS=''
        return Path(os.path.abspath(_folder(results, "results") if results is not None else default_results()))


def run(spec, solver: str = "dem", overrides=(), results=None, *, force: bool = False,
        timeout: float | None = None, quiet: bool = True) -> ResultPath:
    """Run case ``spec`` with ``solver`` (a registered one: dem, mpm) unless its result is up to
    date, and return the result file's path (a :class:`ResultPath`: ``.load()`` reads it). Goes
    through the runner (:class:`cases.runner.Target` + :func:`cases.runner.run_targets`), so it
    caches exactly as ``granbench run``: same key, same file ``<results>/<case>/<solver>-<key>.h5``,
    same lock, log and failure record. ``results``: the results folder (:func:`results_folder`);
    ``overrides``: a dict ``{"block.key": value}``, a string ``"block.key=value"`` or a list of them;
    ``force``: rerun even if up to date; ``timeout``: seconds before the worker is killed (None: no
    limit; a finite number > 0, else :class:`ArgumentError`); ``quiet`` (default): nothing printed
    (a failure raises :class:`RunError`); ``quiet=False``: the runner's progress lines and summary.

    Raises :class:`granbench.errors.CaseError` for a bad case or override,
    :class:`granbench.errors.SolverRefused` (a ValueError) for a solver the case leaves out or whose
    model cannot run it (its capability check), :class:`granbench.errors.RunError` for a failed or
    locked run (its ``record`` holds the runner's record, with the log tail)."""
    from granbench.cases.runner import Target, run_targets
    where = "granbench.run"
    spec, overrides = _spec(where, spec), _overrides(where, overrides)
    from granbench.cases.runner.solvers import solver_names
    if not isinstance(solver, str) or solver not in solver_names():
        _refuse(where, "solver", solver, f"a registered solver's name: {', '.join(solver_names())}")
    if timeout is not None:
        rule = "None (no limit) or the seconds before the worker is killed: a finite number > 0"
        if not _real(where, "timeout", timeout, rule) > 0:
            _refuse(where, "timeout", timeout, rule)
        timeout = float(timeout)
    folder = results_folder(results)
    with translate():
        t = Target(spec, solver, overrides, folder)
        why = t.refusal()
        if why:
            raise SolverRefused(why)
        from granbench.cases.runner.capability import solver_refusal   # what the solver's model can run
        why = solver_refusal(solver, t.case)
        if why:
            raise SolverRefused(why)
        import io   # quiet means quiet: not even the runner's summary line (a failure raises RunError)
        [rec] = run_targets([t], force=force, timeout=timeout, quiet=quiet, out=io.StringIO() if quiet else None)
    if rec["status"] in ("done", "skipped"):
        return ResultPath(rec["path"])
    tail = rec.get("log_tail") or ""
    raise RunError(f"{rec['target']}: {rec['status']}: {rec.get('why', '')}" + (f"\n{tail}" if tail else ""), rec)
