"""The command line's other commands from Python: list and show cases, the schema, sweep, import,
export, report, metrics across results and score against the baselines.

Each is a thin call onto the code the command uses: :func:`list_cases`, :func:`show_case`,
:func:`schema`, :func:`import_result`, :func:`metrics` and :func:`score` call the library functions
the commands call; :func:`sweep`, :func:`report` and :func:`export` call the command's own
``main`` (``granbench/cli/<command>.py``) with the arguments the command line would get, so that
every check, message and file is the command's. Their printed lines are captured: with
``quiet=True`` (the default) nothing is printed, and they are kept in the returned object's
``log``; a refusal (the command's exit status 2) raises a :class:`granbench.errors.CommandError`
subclass whose message is the command's ``error:`` line(s); never ``SystemExit``.
"""

from __future__ import annotations

import contextlib
import io
import math
import numbers
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import pandas as pd

from .api import ResultPath, _overrides, _refuse, _spec, _toml, load, load_case, results_folder
from .errors import (ArgumentError, BaselineError, CommandError, ExportError, ReportError, SweepError,
                     python_words, translate)

__all__ = ["CaseView", "ExportResult", "ImportResult", "ReportResult", "SweepResult", "export", "import_result",
           "list_cases", "metrics", "report", "schema", "score", "show_case", "sweep"]


# ------------------------------------------------------------------ cases
def list_cases() -> pd.DataFrame:
    """The case library (``granbench cases``): one row per case, columns ``name``, ``description``,
    ``family`` (chute, drum, mixer, sphere_pair, …), ``variants`` (a tuple of names)."""
    from granbench.cases.loader import library_names, list_variants
    rows = []
    with translate():
        for n in library_names():
            c = load_case(n)
            rows.append({"name": n, "description": c.description, "family": c.family,
                         "variants": tuple(list_variants(n))})
    return pd.DataFrame(rows, columns=["name", "description", "family", "variants"])


def schema() -> pd.DataFrame:
    """Every case key (``granbench show --schema``): columns ``key``, ``type``, ``unit``,
    ``required`` (bool), ``default``, ``meaning``."""
    from granbench.cases.schema import schema_rows
    return pd.DataFrame([dict(zip(("key", "type", "unit", "required", "default", "meaning"), r))
                         for r in schema_rows()], columns=["key", "type", "unit", "required", "default", "meaning"])


@dataclass
class CaseView:
    """A resolved case (``granbench show``): ``case`` (the validated :class:`cases.schema.Case`),
    ``derived`` (frame ``quantity`` / ``value`` / ``unit`` of the derived quantities: stable time
    steps, masses, wave speeds …), ``memory`` (frame per solver: ``estimate_GB``, ``limit_GB``,
    ``how``), ``warnings`` (what a solver's model cannot run), ``text`` (what the command prints)."""

    case: object
    derived: pd.DataFrame
    memory: pd.DataFrame
    warnings: list
    text: str


def show_case(spec, overrides=None) -> CaseView:
    """The case ``spec`` with ``overrides`` (as :func:`granbench.load_case`) resolved, with its
    derived quantities, memory estimates and warnings (:class:`CaseView`) — what ``granbench show``
    prints, which is also in ``text``. A bad case raises :class:`granbench.errors.CaseError`."""
    import argparse

    from granbench.cases.derived import memory_estimate, summary
    from granbench.cases.runner.capability import solver_refusal
    from granbench.cases.runner.targets import memory_limit
    from granbench.cli.main import cmd_show
    spec, ov = _spec("granbench.show_case", spec), _overrides("granbench.show_case", overrides)
    case = load_case(spec, ov)
    with translate():
        derived = pd.DataFrame([{"quantity": k, "value": v, "unit": u} for k, (v, u) in summary(case).items()],
                               columns=["quantity", "value", "unit"])
        mem = []
        for s in case.run.solvers:
            limit, how = memory_limit(case, s)
            mem.append({"solver": s, "estimate_GB": memory_estimate(case, s)["total"] / 1e9,
                        "limit_GB": limit / 1e9, "how": how})
        warnings = [w for w in (solver_refusal(s, case) for s in case.run.solvers) if w]
        out = io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
            cmd_show(argparse.Namespace(schema=False, case=spec, overrides=list(ov)))
    return CaseView(case, derived, pd.DataFrame(mem, columns=["solver", "estimate_GB", "limit_GB", "how"]),
                    warnings, out.getvalue())


# ------------------------------------------------------------------ the commands' mains
def _error_lines(text: str) -> str:
    lines = [ln.split("error: ", 1)[1] if "error: " in ln else ln.strip()
             for ln in text.splitlines() if "error:" in ln or ln.startswith("  ")]
    return python_words("\n".join(lines)) if lines else python_words(text.strip())


def _command(main, argv: list, quiet: bool, error: type, **kw) -> tuple[int, str]:
    """Run a command's ``main(argv, **kw)`` with its output captured (printed after it unless
    ``quiet``): (exit status, the printed text). Status 2 raises ``error``, an argparse exit
    :class:`ArgumentError`, 130 KeyboardInterrupt."""
    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), translate():
            status = int(main(argv, **kw) or 0)
    except SystemExit as e:        # argparse refused an option: said on stderr
        raise ArgumentError(_error_lines(err.getvalue()) or f"refused: {argv} (exit {e.code})") from None
    finally:
        if not quiet:
            sys.stdout.write(out.getvalue())
            sys.stderr.write(err.getvalue())
    log = out.getvalue() + err.getvalue()
    if status == 2:
        raise error(_error_lines(err.getvalue()))
    if status == 130:
        raise KeyboardInterrupt(_error_lines(err.getvalue()))
    return status, log


def _opt(flag: str, value) -> list[str]:
    return [] if value is None else [flag, os.fspath(value) if isinstance(value, os.PathLike) else str(value)]


def _sets(overrides) -> list[str]:
    return [x for o in overrides for x in ("--set", o)]


def _number(where: str, name: str, v, integer: bool = False):
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, numbers.Integral if integer else numbers.Real) \
            or not math.isfinite(float(v)):
        _refuse(where, name, v, "a whole number" if integer else "a finite number")
    return v


def _solver_word(where: str, solver) -> str:
    from granbench.cli.options import solver_choices
    if solver not in solver_choices():
        _refuse(where, "solver", solver, f"one of {', '.join(solver_choices())}")
    return solver


# ------------------------------------------------------------------ sweep
@dataclass
class SweepResult:
    """What :func:`sweep` made: ``table`` (one row per point and solver: the grid values, ``solver``,
    ``state``, ``peak_force_kN_m``, ``t_peak_s``, ``static_force_kN_m``, ``arrival_time_s``,
    ``front_max_m``, ``dead_zone_length_m``, ``dead_zone_area_m2``, ``result``), ``csv`` and
    ``figure`` (paths, None on a dry run), ``family_report``, ``failed`` (the runner's records of
    the points that did not finish; they do not raise), ``log`` (the command's printed lines)."""

    table: pd.DataFrame
    csv: Path | None
    figure: Path | None
    family_report: Path | None
    failed: list
    log: str

    @property
    def results(self) -> list:
        """The result files of the finished points (:class:`granbench.api.ResultPath`)."""
        return [ResultPath(r) for r, s in zip(self.table.get("result", ()), self.table.get("state", ()))
                if str(s).startswith("done") and r]


def sweep(spec, grid: Mapping, overrides=None, *, solver: str = "both", jobs: int = 1, results=None, out=None,
          force: bool = False, timeout: float | None = None, dry_run: bool = False, external=(),
          family: str | None = None, quiet: bool = True) -> SweepResult:
    """A parameter sweep (``granbench sweep``): ``grid`` maps a key to its values
    (``{"geometry.inclination_deg": [35, 40, 45]}``; the Cartesian product of all keys), each point
    applied on top of ``spec`` and ``overrides``; one cached run per point and ``solver``
    (``dem``, ``mpm``, ``both``), ``jobs`` in parallel; the table (CSV) and the figure go to ``out``
    (default ``<results>/sweeps``). ``dry_run``: the targets with their state, nothing run.
    ``external``: import names whose rows are added; ``family="column"``: the column-collapse family
    report too. Every point is validated before anything runs: a bad one raises
    :class:`granbench.errors.SweepError` listing each (the command's message)."""
    from granbench.cli import sweep as cli
    where = "granbench.sweep"
    spec, ov = _spec(where, spec), _overrides(where, overrides)
    if not isinstance(grid, Mapping) or not grid:
        _refuse(where, "grid", grid, 'a dict {"block.key": [value, …]} of at least one key')
    argv = [spec]
    for k, values in grid.items():
        if isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
            _refuse(where, f"grid[{k!r}]", values, "a list of values")
        # a value as the command line takes it: a word as given, a number as its TOML literal (35, 0.25;
        # not numpy's repr "np.float64(0.25)")
        argv += ["--grid", f"{k}=" + ",".join(v if isinstance(v, str) else _toml(where, k, _number(where, k, v))
                                               for v in values)]
    names = [external] if isinstance(external, str) else list(external)
    argv += _sets(ov) + ["--solver", _solver_word(where, solver), "-j", str(_number(where, "jobs", jobs, True))]
    argv += _opt("--results", results_folder(results) if results is not None else None) + _opt("--out", out)
    argv += _opt("--timeout", _number(where, "timeout", timeout)) + _opt("--family", family)
    argv += [x for n in names for x in ("--external", n)]
    argv += ["--force"] * force + ["--dry-run"] * dry_run + ["-q"] * quiet
    got: dict = {}
    status, log = _command(cli.main, argv, quiet, SweepError, outcome=got)
    rows = got.get("rows", [])
    return SweepResult(pd.DataFrame(rows), got.get("csv"), got.get("figure"), got.get("family_report"),
                       [r for r in got.get("records", []) if r["status"] in ("failed", "locked")], log)


# ------------------------------------------------------------------ report
@dataclass
class ReportResult:
    """What :func:`report` wrote: ``index`` (index.html), ``pages`` (case label → its report.html;
    report.md, metrics.csv and the figures beside it), ``log`` (the command's printed lines)."""

    index: Path
    pages: dict
    log: str


def report(cases, *, solver: str = "both", out="reports", results=None, overrides=None, seeds: int = 1,
           jobs: int = 1, cutoff_hz: float | None = None, run: bool = True, external: bool = True,
           mpm_variants=(), dem_variants=(), force: bool = False, timeout: float | None = None,
           quiet: bool = True) -> ReportResult:
    """The comparison report (``granbench report``) of ``cases`` (one spec or a list) into ``out``:
    runs what is missing or stale first unless ``run=False``; ``seeds`` > 1 an ensemble; ``cutoff_hz``
    the force filter's cut-off (Hz; None: 20 Hz, 0: none); ``external=False`` leaves imports out;
    ``mpm_variants`` / ``dem_variants``: further columns of the case file's variants; ``force``:
    replace a report another command made. A refusal (another command's report in ``out``, a bad
    variant, …) raises :class:`granbench.errors.ReportError` with the command's message."""
    from granbench.cli import report as cli
    where = "granbench.report"
    specs = [_spec(where, c) for c in ([cases] if isinstance(cases, (str, os.PathLike)) else list(cases))]
    if not specs:
        _refuse(where, "cases", cases, "one case spec or a list of them")
    argv = [*specs, "--solver", _solver_word(where, solver), "--out", os.fspath(out),
            "--seeds", str(_number(where, "seeds", seeds, True)), "-j", str(_number(where, "jobs", jobs, True))]
    argv += _opt("--results", results_folder(results) if results is not None else None)
    argv += _sets(_overrides(where, overrides)) + _opt("--cutoff-hz", _number(where, "cutoff_hz", cutoff_hz))
    argv += _opt("--timeout", _number(where, "timeout", timeout))
    argv += [x for v in mpm_variants for x in ("--mpm-variant", v)] + [x for v in dem_variants
                                                                       for x in ("--dem-variant", v)]
    argv += ["--no-run"] * (not run) + ["--no-external"] * (not external) + ["--force"] * force + ["-q"] * quiet
    got: dict = {}
    _, log = _command(cli.main, argv, quiet, ReportError, outcome=got)
    return ReportResult(Path(got["index"]), {k: Path(v) for k, v in got.get("pages", {}).items()}, log)


# ------------------------------------------------------------------ export / import
@dataclass
class ExportResult:
    """What :func:`export` wrote: ``files`` (the XDMF and connectivity files, or the CSV and NPZ),
    ``log`` (the command's printed lines)."""

    files: list
    log: str


def export(result, *, csv=None, snapshots=None, who: str | None = None, quiet: bool = True) -> ExportResult:
    """``granbench export``: ``result`` (a result file, a :class:`granbench.Run`, or a list of files)
    described for ParaView (RESULT.xdmf + RESULT.xdmf-connectivity.hdf5 beside it); with ``csv`` the
    one result in the import format of :func:`import_result` (``snapshots``: also an NPZ of the
    snapshots; ``who``: the ``# who:`` line). Raises :class:`granbench.errors.ExportError` with the
    command's message for a missing or damaged file or a refused output."""
    from granbench.cli import export as cli
    from granbench.compare.xdmf import sidecar_path
    where = "granbench.export"
    items = result if isinstance(result, (list, tuple)) else [result]
    paths = []
    for r in items:
        p = getattr(r, "path", r)
        if not isinstance(p, (str, os.PathLike)):
            _refuse(where, "result", r, "a result file's path, a granbench.Run, or a list of them")
        paths.append(Path(p))
    argv = [os.fspath(p) for p in paths] + _opt("--csv", csv) + _opt("--snapshots", snapshots) + _opt("--who", who)
    _, log = _command(cli.main, argv, quiet, ExportError)
    if csv is not None:
        files = [Path(csv)] + ([Path(snapshots)] if snapshots is not None else [])
    else:
        files = [f for p in paths for f in (p.with_suffix(".xdmf"), sidecar_path(p)) if f.is_file()]
    return ExportResult(files, log)


@dataclass
class ImportResult:
    """What :func:`import_result` wrote: ``path`` (the result file of solver ``external:NAME``, a
    :class:`granbench.api.ResultPath`), ``solver``, ``case_label``, ``rows``, ``snapshots``
    (counts), ``not_given`` (the measures the file does not give: NaN), ``warnings``."""

    path: ResultPath
    solver: str
    case_label: str
    rows: int
    snapshots: int
    not_given: tuple = ()
    warnings: tuple = field(default_factory=tuple)


def import_result(file, name: str, *, case=None, overrides=None, snapshots=None, results=None,
                  force: bool = False) -> ImportResult:
    """``granbench import``: another code's or an experiment's wall-force CSV (and ``snapshots``,
    NPZ or CSV) as the result of solver ``external:<name>`` in ``<results>/external/…``
    (:func:`cases.external.import_external`); ``case`` replaces the file's ``# case:`` line,
    ``overrides`` come after its ``# overrides:``; ``force`` replaces an import of that name. Bad
    input or a refusal raises :class:`granbench.errors.ImportFileError` naming the file, line,
    column, key and value."""
    from granbench.cases.external import import_external
    from granbench.cli.options import folder_error
    where = "granbench.import_result"
    if not isinstance(file, (str, os.PathLike)):
        _refuse(where, "file", file, "the force file's path (str or os.PathLike)")
    folder = results_folder(results)
    bad = folder_error("results", folder)
    if bad:
        raise CommandError(_error_lines(bad))
    with translate():
        rep = import_external(os.fspath(file), name, folder, case_spec=None if case is None else _spec(where, case),
                              overrides=_overrides(where, overrides),
                              snapshots=None if snapshots is None else os.fspath(snapshots), force=force)
    return ImportResult(ResultPath(rep.path), rep.solver, rep.case_label, rep.rows, rep.snapshots,
                        tuple(rep.not_given), tuple(rep.warnings))


# ------------------------------------------------------------------ metrics, score
def metrics(results, settings=None) -> pd.DataFrame:
    """The metrics of one or several results (paths or :class:`granbench.Run`) in one long frame:
    columns ``case``, ``solver``, ``path``, then those of :meth:`granbench.Run.metrics` (``metric``,
    ``value`` float64, ``unit``, ``note``)."""
    items = results if isinstance(results, (list, tuple)) else [results]
    frames = []
    for r in items:
        run = r if hasattr(r, "metrics") and hasattr(r, "info") else load(r)
        m = run.metrics(settings)
        m.insert(0, "path", str(run.path))
        m.insert(0, "solver", run.solver)
        m.insert(0, "case", run.info.get("case", run.case.label))
        frames.append(m)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(
        columns=["case", "solver", "path", "metric", "value", "unit", "note"])


def score(result, spec: str | None = None, against=None) -> pd.DataFrame:
    """Where a result (a path or a :class:`granbench.Run`: an import, a run with other settings …)
    falls against our stored baselines (``granbench baseline check --external``): one row per
    baseline metric and solver, columns ``against`` (the baseline's solver), ``metric``, ``unit``,
    ``value``, ``nominal``, ``tolerance``, ``lo``, ``hi``, ``verdict`` ("inside", "outside", "not
    given"); ``attrs["notes"]``: where the result's case differs from the baseline's (then the
    verdicts compare two cases). ``spec``: the baseline's case (default: the result's case label, without overrides);
    ``against``: a solver or a list (default: every solver with a baseline of the case). No
    baseline raises :class:`granbench.errors.BaselineError`."""
    from granbench.compare import baseline as B
    run = result if hasattr(result, "result") and hasattr(result, "case") else load(result)
    spec = spec or run.case.label
    from granbench.cases.solvers import names
    solvers = [against] if isinstance(against, str) else list(against or names())
    found = [s for s in solvers if B.baseline_path(spec, s).is_file()]
    if not found:
        raise BaselineError(f"no baseline of {spec} for {', '.join(solvers)} in {B.BASELINE_DIR}; make one with "
                            f"granbench baseline update {spec} --solver SOLVER --reason '…'")
    with translate():
        m = B.metrics_of(run.path)
    rows, notes = [], []
    for s in found:
        base = B.load_baseline(spec, s)
        rows += [{"against": s, **r} for r in B.interval_check(m, base)]
        why = B.provenance_mismatch(base, run.case, s)
        if why:
            notes.append(f"{s}: {why}")
    df = pd.DataFrame(rows)
    df.attrs["notes"] = notes     # the result's case differs from the baseline's: the verdicts compare two cases
    return df
