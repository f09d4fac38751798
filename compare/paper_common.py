"""What the founding paper's figures (compare.paper_figures: Figs 2–6) share: :class:`PaperFigure`
(the figure, open, with its caption, its one measured sentence and the numbers behind it), the font
sizes :data:`FS` (ticks, legends) and :data:`FS_LABEL` (axis labels, titles) in points, and the small
helpers — the solvers' drawing order and the paper's discrete/continuum pair, their names and colours,
the verdict words ("holds", "partly holds", "does not hold"), number formats (lengths in m), the case
and label of a set of analyses, and the chute's base and retaining wall in a side view (x–z, m).

Like compare.paper_figures, this module never imports :mod:`compare.report` (the report imports it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import matplotlib  # noqa: F401 (PaperFigure.fig's annotation)
import numpy as np

from granbench.cases.solvers import descriptors
from .names import COLORS, NAMES


FS = 9          # legend / tick font size, pt
FS_LABEL = 10   # axis labels and titles, pt


@dataclass
class PaperFigure:
    key: str          # "fig2_initial", "fig3_deformed", "fig4_velocity", "fig5_bands", "fig6_force"
    title: str        # e.g. "Paper Fig. 3 — the deformed sample at t = 0.24 s"
    fig: "matplotlib.figure.Figure"   # NOT closed, NOT saved; the report saves PNG+SVG and closes it
    caption: str      # what is drawn, units, which snapshot times were used
    finding: str      # the ONE measured sentence (numbers with units), incl. "holds"/"does not hold"/"partly"
    measures: dict = field(default_factory=dict)   # the numbers behind the sentence, name → float


# ------------------------------------------------------------------ small helpers
def _order(analyses: dict) -> list:
    """Solvers in drawing order: dem, mpm, then the others as given (None entries dropped)."""
    keys = [k for k, v in analyses.items() if v is not None]
    own = tuple(descriptors())
    return [k for k in own if k in keys] + [k for k in keys if k not in own]


def _paper_pair(keys):
    """(discrete, continuum): the paper's observations set the particle method against the continuum
    one; the first registered solver of each kind (descriptor ``kind``: DEM, MPM) present in ``keys``,
    else None."""
    pick = [next((n for n, d in descriptors().items() if d.kind == kind and n in keys), None)
            for kind in ("discrete", "continuum")]
    return tuple(pick) if all(pick) else None


def _name(solver: str) -> str:
    return NAMES[solver]   # "MPM (small_mu_i)" for mpm:small_mu_i, as the tables say


def _colours(solvers) -> dict:
    """{solver: colour}, the report's own (compare.names.COLORS: a solver is one colour in every figure)."""
    return {s: COLORS[s] for s in solvers}


def _style(ax):
    ax.tick_params(labelsize=FS)
    ax.xaxis.label.set_size(FS_LABEL)
    ax.yaxis.label.set_size(FS_LABEL)


def _verdict(checks) -> str:
    """"holds" when every check passes, "partly holds" when some do, else "does not hold"."""
    checks = [bool(c) for c in checks]
    if checks and all(checks):
        return "holds"
    return "partly holds" if any(checks) else "does not hold"


def _missing_note(solvers) -> str:
    miss = [NAMES[s] for s in descriptors() if s not in solvers]
    return f" (no {' or '.join(miss)} result)" if miss else ""


def _f(v, fmt=".3g") -> str:
    return "n/a" if v is None or not np.isfinite(v) else format(float(v), fmt)


ROUND_OFF_DEG = 1e-9
"""An angle (°) smaller than this is round-off of the geometry (the least-squares fits of points that
did not move), not a measurement: shown, and compared, as 0 (a strip that did not shear read
"shear 1.57e-16°", issue 30)."""


def _deg0(v):
    """``v`` (°) with round-off (|v| < :data:`ROUND_OFF_DEG`) made exactly 0; NaN and None kept."""
    return 0.0 if v is not None and np.isfinite(v) and abs(v) < ROUND_OFF_DEG else v


def _deg(v) -> str:
    """An angle in degrees, 3 significant digits; round-off (below :data:`ROUND_OFF_DEG`) reads 0."""
    return _f(_deg0(v))


def _m(v) -> str:
    """A length in m, 3 significant digits."""
    return _f(v) + " m"


def _with_snaps(analyses, solvers):
    return [s for s in solvers if analyses[s].result.snapshots]


def _no_snap_note(analyses, solvers) -> str:
    none = [_name(s) for s in solvers if not analyses[s].result.snapshots]
    return f"; {', '.join(none)} wrote no snapshots (left out)" if none else ""


def _case(analyses, solvers):
    return analyses[solvers[0]].result.case


def _label(analyses, solvers) -> str:
    """The case's label as the report names it: ``impact_block:small [run.end_time_s=0.25]`` with the
    run's overrides (the paper figures said ``impact_block:small`` beside the report's own figures'
    label with its overrides: two names for one case)."""
    import json
    r = analyses[solvers[0]].result
    label = r.attrs.get("case_label", r.case.label)
    try:
        ov = [str(x) for x in json.loads(r.attrs.get("target_overrides_json", "[]"))]
    except (TypeError, ValueError):
        ov = list(r.case.overrides)
    ov = ov or list(r.case.overrides)
    return label + (f" [{', '.join(ov)}]" if ov and "[" not in label else "")


def _draw_chute(ax, g):
    ax.axhline(0, color="0.3", lw=1)
    if g.retaining_wall:
        ax.plot([g.wall_x_m] * 2, [0, g.wall_height_m], color="k", lw=3)
