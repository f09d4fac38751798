"""What compare does with each case family (cases/families.py): its analysis, settings, units, report
and baseline measures, chosen by ``case.family`` in one table instead of kind tests scattered through
the command line, the Python API and the baselines.

The report modules are imported when a family is first asked for (compare.report_bodies starts
matplotlib): :func:`family` returns a :class:`ReportFamily` whose entries are those modules' own
functions.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Callable


@dataclass(frozen=True)
class ReportFamily:
    """``settings_type`` (the analysis settings; ``settings_type()`` its defaults), ``analyse(result,
    settings)`` → metrics dict, ``units`` (metric → unit), ``case_report(label, paths, notes, settings,
    case)`` → the report's CaseReport, ``build(case_report, out, progress)`` → report.html path,
    ``baseline_metrics`` (metric → (unit, floor rule); empty: the family has no baselines),
    ``imports`` (whether imported results of other codes join its reports, cases/external.py),
    ``ensembles`` (whether its report shows an ensemble, ``--seeds``, and other variants' runs)."""

    name: str
    settings_type: type
    analyse: Callable
    units: dict
    case_report: Callable
    build: Callable
    baseline_metrics: dict
    imports: bool
    ensembles: bool


@functools.lru_cache(maxsize=None)
def _chute(retaining_wall: bool) -> ReportFamily:
    from . import baseline, metrics

    def case_report(label, paths, notes, settings, case):
        from . import report     # matplotlib: only when a report is built
        return report.case_report_from_paths(label, paths, notes, settings)

    def build(cr, out, progress=None):
        from . import report
        return report.build_case_report(cr, out, progress)

    return ReportFamily(
        name="chute", settings_type=metrics.Settings,
        analyse=lambda r, st=None: metrics.analyse_run(r, st if st is not None else metrics.Settings()).metrics,
        units=metrics.UNITS, case_report=case_report, build=build,
        baseline_metrics={**(baseline.WALL_METRICS if retaining_wall else {}), **baseline.DEPOSIT_METRICS},
        imports=True, ensembles=True)


@functools.lru_cache(maxsize=None)
def _bodies(name: str) -> ReportFamily:
    from . import baseline, report_bodies as RB
    return ReportFamily(
        name=name, settings_type=RB.BodiesSettings,
        analyse=lambda r, st=None: RB.analyse_bodies_run(r, st).metrics, units=RB.UNITS,
        case_report=lambda label, paths, notes, settings, case: RB.bodies_case_report(label, paths, notes, settings,
                                                                                     case=case),
        build=RB.build_bodies_report,
        baseline_metrics={"mixer": baseline.MIXER_METRICS, "drum": baseline.DRUM_METRICS}.get(name, {}),
        imports=False, ensembles=False)


def family(case) -> ReportFamily:
    """The ReportFamily of a validated case (by ``case.family``)."""
    if case.family == "chute":
        return _chute(bool(case.geometry.retaining_wall))
    return _bodies(case.family)
