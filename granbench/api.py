"""The Python API: :func:`load` a result file as a :class:`Run`, :func:`run` a case, :func:`load_case`.

Loaded by ``granbench/__init__.py`` on first use of one of its names. It may import every
layer below it (the contract, the runner, compare); only the command line imports it.

Time-series column names (:attr:`Run.timeseries`)
-------------------------------------------------
Every stored column that is already a scalar per row keeps its stored name
(``kinetic_energy_J``, ``front_x_m``, ``force_retaining_normal_N``,
``force_base_tangential_N``, ``body_drum_power_W``, ``max_overlap_ratio`` …). A column with
more than one value per row becomes one scalar column per component, named
``<owner>_<symbol><component>_<unit>``:

==========================================  ==========================================
stored column (shape per row)               columns of the frame
==========================================  ==========================================
``force_<wall>_N`` (3)                      ``<wall>_Fx_N``, ``<wall>_Fy_N``, ``<wall>_Fz_N``
``body_<name>_force_N`` (3)                 ``<name>_Fx_N``, ``<name>_Fy_N``, ``<name>_Fz_N``
``body_<name>_torque_Nm`` (3)               ``<name>_Tx_Nm``, ``<name>_Ty_Nm``, ``<name>_Tz_Nm``
``wall_pressure_Pa`` (bins)                 ``wall_pressure_bin0_Pa`` … (bin 0 lowest)
``tracked_position_m`` (k, 3)               ``tracked0_x_m``, ``tracked0_y_m``, ``tracked0_z_m``, ``tracked1_x_m`` …
``tracked_velocity_m_s`` (k, 3)             ``tracked0_vx_m_s`` …
any other array column ``<col>`` (a, b …)   ``<col>_0``, ``<col>_0_1`` … (its indices appended)
==========================================  ==========================================

x, y, z are the case's frame (the chute frame of a chute case, the lab frame of a bodies
case). The index is ``time_s`` (s). ``df.attrs["units"]`` maps every column (and
``time_s``) to its unit, ``df.attrs["source"]`` every column to the stored column and index
it came from (``"force_retaining_N[0]"``), ``df.attrs["wall_pressure_edges_m"]`` holds the
pressure bins' edges over the wall height when the file has them. All columns are float64.
"""

from __future__ import annotations

import contextlib
import math
import numbers
import os
from pathlib import Path
from typing import Iterable, NamedTuple

import numpy as np
import pandas as pd

from granbench.cases.loader import load_case as _load_case
from granbench.cases.results import WALLS, read_result
from granbench.cases.schema import Case

__all__ = ["ArgumentError", "Run", "RunError", "Snapshot", "load", "load_case", "run", "split_columns"]

_XYZ = ("x", "y", "z")


class Snapshot(NamedTuple):
    """One snapshot: its time (s) and its point fields (name → numpy array, one row per point)."""

    time_s: float
    fields: dict


class RunError(RuntimeError):
    """A :func:`run` that did not produce a completed result (failed, locked by another runner)."""

    def __init__(self, message: str, record: dict):
        super().__init__(message)
        self.record = record


class ArgumentError(TypeError, ValueError):
    """An argument of an API call that cannot mean anything (a timeout of -1 or NaN, a snapshot
    time of NaN, settings of the wrong type, an override that is not a string); the message names
    the function, the argument and the value. Both a TypeError and a ValueError, so either catches it."""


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


def _overrides(where: str, overrides) -> tuple:
    """The overrides as a tuple of strings: a single string is ONE override ("run.end_time_s=0.5",
    not its characters); None is none; anything else must be an iterable of strings."""
    if overrides is None:
        return ()
    if isinstance(overrides, str):
        return (overrides,)
    if isinstance(overrides, (bytes, bytearray)) or not isinstance(overrides, Iterable):
        _refuse(where, "overrides", overrides, 'a string "block.key=value" or a list of them')
    out = tuple(overrides)
    for i, o in enumerate(out):
        if not isinstance(o, str):
            _refuse(where, f"overrides[{i}]", o, 'an override is a string "block.key=value"')
    return out


def load_case(spec, overrides: Iterable[str] = ()) -> Case:
    """The validated case ``spec`` (a library name or a TOML path, optionally ``:variant``) with
    ``overrides`` (``"block.key=value"``; a single string is one override) applied —
    :func:`cases.loader.load_case`."""
    where = "granbench.load_case"
    return _load_case(_spec(where, spec), _overrides(where, overrides))


# ------------------------------------------------------------------ column names
def _component_names(col: str, shape: tuple, body_names: Iterable[str]) -> list[tuple[str, tuple]]:
    """[(new name, index into the row)] of one stored column with per-row ``shape`` (the module's table)."""
    if shape == ():
        return [(col, ())]
    if shape == (3,):
        for w in WALLS:
            if col == f"force_{w}_N":
                return [(f"{w}_F{c}_N", (i,)) for i, c in enumerate(_XYZ)]
        for b in body_names:
            if col == f"body_{b}_force_N":
                return [(f"{b}_F{c}_N", (i,)) for i, c in enumerate(_XYZ)]
            if col == f"body_{b}_torque_Nm":
                return [(f"{b}_T{c}_Nm", (i,)) for i, c in enumerate(_XYZ)]
    if col == "wall_pressure_Pa" and len(shape) == 1:
        return [(f"wall_pressure_bin{i}_Pa", (i,)) for i in range(shape[0])]
    if len(shape) == 2 and shape[1] == 3:
        if col == "tracked_position_m":
            return [(f"tracked{j}_{c}_m", (j, i)) for j in range(shape[0]) for i, c in enumerate(_XYZ)]
        if col == "tracked_velocity_m_s":
            return [(f"tracked{j}_v{c}_m_s", (j, i)) for j in range(shape[0]) for i, c in enumerate(_XYZ)]
    return [(f"{col}_{'_'.join(map(str, idx))}", idx) for idx in np.ndindex(*shape)]


def split_columns(timeseries: dict, units: dict, body_names: Iterable[str] = (),
                  wall_pressure_edges_m=None) -> pd.DataFrame:
    """The stored time series (column → array, first axis the rows) as a frame of scalar
    float64 columns indexed by ``time_s``, named by the module's rule."""
    body_names = tuple(body_names)
    time = np.asarray(timeseries.get("time_s", np.zeros(0)), float)
    data, unit_of, source = {}, {"time_s": units.get("time_s", "s")}, {}
    for col, arr in timeseries.items():
        if col == "time_s":
            continue
        arr = np.asarray(arr, float)
        for name, idx in _component_names(col, arr.shape[1:], body_names):
            if name in data or name == "time_s":
                raise ValueError(f"time-series columns {source.get(name, 'time_s')} and {col} would both be "
                                 f"named {name!r}")
            data[name] = arr[(slice(None), *idx)]
            unit_of[name] = units.get(col, "")
            source[name] = f"{col}[{', '.join(map(str, idx))}]" if idx else col
    df = pd.DataFrame(data, index=pd.Index(time, name="time_s"), dtype="float64")
    df.attrs["units"] = unit_of
    df.attrs["source"] = source
    if wall_pressure_edges_m is not None:
        df.attrs["wall_pressure_edges_m"] = [float(x) for x in np.asarray(wall_pressure_edges_m, float)]
    return df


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
    ``timeseries``: a pandas DataFrame (module docstring); ``snapshots``: a list of
    :class:`Snapshot` (time_s, fields); ``result``: the underlying
    :class:`cases.results.Result` (raw arrays, numerics, extra).
    """

    def __init__(self, result):
        self.result = result
        self.path = Path(result.path)
        self.case = result.case
        self.meta = {k: _plain(v) for k, v in result.attrs.items()}
        self._timeseries = None
        self._metrics = None

    def __repr__(self):
        rows = len(self.result.timeseries.get("time_s", ()))
        state = "completed" if self.completed else "incomplete"
        return (f"<granbench.Run {self.case.label} {self.solver}: {rows} rows, {len(self.result.snapshots)} "
                f"snapshots, {state}, {self.path}>")

    @property
    def solver(self) -> str:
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
        """The time series as scalar float64 columns indexed by time_s (built once; module docstring)."""
        if self._timeseries is None:
            r = self.result
            self._timeseries = split_columns(r.timeseries, r.units, [b.name for b in self.case.bodies],
                                             r.wall_pressure_edges_m)
        return self._timeseries

    @property
    def snapshots(self) -> list:
        """[Snapshot(time_s, {field: array})] in time order."""
        return [Snapshot(float(s.time_s), dict(s.fields)) for s in self.result.snapshots]

    def snapshot(self, t: float) -> Snapshot:
        """The snapshot nearest to time ``t`` (s, a finite number: NaN or inf is an
        :class:`ArgumentError`); the earlier one on a tie."""
        t = _real("Run.snapshot", "t", t, "a time in s: a finite number")
        snaps = self.result.snapshots
        if not snaps:
            raise LookupError(f"{self.path}: the file holds no snapshot")
        times = np.array([s.time_s for s in snaps], float)
        # clamped first: for a huge t (1e300) times − t rounds to one value for every snapshot and the
        # tie went to the first one (t = 0) instead of the last
        t = min(max(t, float(times[0])), float(times[-1]))
        s = snaps[int(np.argmin(np.abs(times - t)))]
        return Snapshot(float(s.time_s), dict(s.fields))

    def _computed(self, settings=None):
        if settings is not None:
            _check_settings(self.result, settings)
            return _metrics_frame(*_analyse(self.result, settings))
        if self._metrics is None:
            self._metrics = _metrics_frame(*_analyse(self.result, None))
        return self._metrics

    def metrics(self, settings=None) -> pd.DataFrame:
        """The run's metrics: columns ``metric``, ``value`` (float64; booleans 1/0, missing NaN),
        ``unit`` — compare.metrics for a chute case, compare.report_bodies for a bodies case.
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
    rows, info = [], {}
    for k, v in m.items():
        if _is_number(v):
            rows.append((k, float(v), units.get(k, "")))
        elif v is None:
            rows.append((k, math.nan, units.get(k, "")))
        else:
            info[k] = v
    df = pd.DataFrame({"metric": pd.Series([r[0] for r in rows], dtype="object"),
                       "value": pd.Series([r[1] for r in rows], dtype="float64"),
                       "unit": pd.Series([r[2] for r in rows], dtype="object")})
    return df, info


# ------------------------------------------------------------------ load / run
def load(path, allow_incomplete: bool = False) -> Run:
    """Read a result file (``.h5``) as a :class:`Run`. An incomplete run's file
    (``*.incomplete.h5``) is refused unless ``allow_incomplete``; a damaged or foreign file
    raises :class:`cases.results.ResultFormatError` naming it."""
    if not isinstance(path, (str, os.PathLike)):
        _refuse("granbench.load", "path", path, "a result file's path (str or os.PathLike)")
    return Run(read_result(os.fspath(path), allow_incomplete=allow_incomplete))


def run(spec, solver: str = "dem", overrides: Iterable[str] = (), results=None, *, force: bool = False,
        timeout: float | None = None, quiet: bool = True) -> Path:
    """Run case ``spec`` with ``solver`` (a registered one: dem, mpm) unless its result is up to
    date, and return the result file's path. Goes through the runner (:class:`cases.runner.Target`
    + :func:`cases.runner.run_targets`), so it caches exactly as ``granbench run``: same key, same
    file ``<results>/<case>/<solver>-<key>.h5``, same lock, log and failure record. ``results``:
    the results folder (default ``$GRANBENCH_RESULTS``, else the repository's ``results/``; a
    relative one is taken from the current working folder); ``overrides``: strings
    ``"block.key=value"`` (a single string is one override); ``force``: rerun even if up to date;
    ``timeout``: seconds before the worker is killed (None: no limit; a finite number > 0, else
    :class:`ArgumentError`); ``quiet`` (default): nothing printed
    (a failure raises :class:`RunError`); ``quiet=False``: the runner's progress lines and summary. A solver the case leaves out, or whose model cannot run it (its
    capability check, :mod:`granbench.cases.runner.capability`), raises ValueError with the reason; a failed or locked run raises :class:`RunError` (its ``record`` holds the runner's
    record, with the log tail)."""
    from granbench.cases.runner import Target, default_results, run_targets
    from granbench.cases.runner.targets import results_folder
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
    # absolute: the worker process runs in the project root, where a relative folder means another place;
    # an empty results="" is refused like --results '' and GRANBENCH_RESULTS='' (CaseError, a ValueError)
    folder = Path(os.path.abspath(results_folder(results, "results") if results is not None else default_results()))
    t = Target(spec, solver, overrides, folder)
    why = t.refusal()
    if why:
        raise ValueError(why)
    from granbench.cases.runner.capability import solver_refusal   # what the solver's model can run, before a worker starts
    why = solver_refusal(solver, t.case)
    if why:
        raise ValueError(why)
    import io   # quiet means quiet: not even the runner's summary line (a failure raises RunError)
    [rec] = run_targets([t], force=force, timeout=timeout, quiet=quiet, out=io.StringIO() if quiet else None)
    if rec["status"] in ("done", "skipped"):
        return Path(rec["path"])
    tail = rec.get("log_tail") or ""
    raise RunError(f"{rec['target']}: {rec['status']}: {rec.get('why', '')}" + (f"\n{tail}" if tail else ""), rec)
