"""The chute report's data model (no drawing, no matplotlib): a :class:`CaseReport` of one case holds
one :class:`SolverEntry` per solver (its analysed run, a :class:`compare.metrics.RunAnalysis`, or
why it is absent; with ``--seeds N`` the analyses of its ensemble members, :func:`attach_members`),
the solvers in :func:`solver_order` (DEM, MPM, then the others); :func:`folder_name` is the report
folder of a case label. The bodies reports subclass CaseReport (compare.report_bodies).

Re-exported by :mod:`compare.report`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from granbench.cases.schema import Case
from granbench.cases.solvers import descriptors

from . import metrics


def solver_order(solvers) -> list:
    """The registered solvers in their order (DEM, MPM), then the others (variants' runs, imported
    results) in the order given."""
    solvers, own = list(solvers), tuple(descriptors())
    return [s for s in own if s in solvers] + [s for s in solvers if s not in own]


@dataclass
class SolverEntry:
    """What the report knows about one solver of one case."""

    solver: str
    analysis: metrics.RunAnalysis | None = None
    status: str = "missing"         # done | missing | failed | stale | unreadable
    note: str = ""                  # why it is not there (plain words)
    path: str = ""
    warning: str = ""               # shown beside a result that is there (e.g. stale)
    members: list = field(default_factory=list)   # ensemble (--seeds N): RunAnalysis of every member
    member_labels: list = field(default_factory=list)   # what varies per member, e.g. "seed 3"


@dataclass
class CaseReport:
    label: str
    entries: dict                    # solver → SolverEntry
    settings: metrics.Settings
    figures: dict = field(default_factory=dict)   # name → (png bytes, caption)
    folder: Path | None = None
    paper: object = None            # the paper's figures (compare.paper_figures), or the error drawing them

    @property
    def solvers(self) -> list:
        """The solvers of this report: DEM, MPM, then imported results."""
        return solver_order(self.entries)

    @property
    def available(self):
        return [self.entries[s] for s in self.solvers if self.entries[s].analysis is not None]

    @property
    def case(self) -> Case | None:
        """The validated Case of the first available result (None if there is none)."""
        a = self.available
        return a[0].analysis.result.case if a else None


def folder_name(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "__", label)


def attach_members(cr: CaseReport, solver: str, members, settings: metrics.Settings | None = None) -> list:
    """Give the entry of ``solver`` its ensemble: ``members`` is ``[(label, path)]`` of the runs
    (the nominal run first); each readable one is analysed with the report's settings. Returns the
    ``[(label, why)]`` of members that could not be used (their count is named in the status)."""
    from granbench.cases.results import ResultFormatError, read_result
    e = cr.entries.get(solver)
    if e is None or e.analysis is None:
        return [(lab, "the nominal run is missing") for lab, _ in members]
    settings = settings or cr.settings
    bad = []
    e.members, e.member_labels = [], []
    for lab, path in members:
        if path is None:
            bad.append((lab, "no result"))
            continue
        if str(path) == str(e.path):
            e.members.append(e.analysis)
            e.member_labels.append(lab)
            continue
        try:
            e.members.append(metrics.analyse_run(read_result(path), settings))
            e.member_labels.append(lab)
        except (ResultFormatError, OSError, KeyError, ValueError) as err:
            bad.append((lab, f"{type(err).__name__}: {err}"))
    if len(e.members) < 2:
        e.members, e.member_labels = [], []
    if bad:
        e.warning = ((e.warning + " ") if e.warning else "") + (
            f"{len(bad)} ensemble member(s) missing: " + "; ".join(f"{lab} ({why})" for lab, why in bad))
    return bad
