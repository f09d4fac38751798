"""The founding paper's Figs 2–6 (shared/seeds/002, section 4) redrawn from our result files, each
with one measured sentence saying whether the paper's observation holds in our runs.

Frame and units: the chute frame of DESIGN.md §2 (x down the chute along its base towards the
retaining wall, z normal to the base, y across); lengths in m, velocities in m/s, times in s since
release, forces per unit channel width in kN/m (each model's force divided by its own width,
:func:`compare.signals.wall_force_kN_m`, through :class:`compare.metrics.RunAnalysis`), angles in
degrees. Every side view projects all points across the width onto the x–z plane.

The figures and their measures (definitions in each function's docstring):

- Fig. 2 (:func:`fig2_initial`, :func:`sample_shape`): the t = 0 sample — length, mean / largest
  height and irregularity of its upper surface, centroid. Paper: the MPM sample is a regular box,
  the DEM one taller with an irregular, slightly curved top.
- Fig. 3 (:func:`fig3_deformed`, :func:`front_motion`): the snapshot nearest t = 0.24 s — mean
  v_x of the front 10 % of the mass over that of the rest. Paper: DEM deforms homogeneously, a
  front wedge of the MPM sample moves further.
- Fig. 4 (:func:`fig4_velocity`, :func:`velocity_field`): the mass-weighted mean v_x on one x–z
  grid, one colour scale, at a common propagation time, at each solver's first contact and at its
  peak force. Paper: similar thickness, the DEM flow longer with a faster front.
- Fig. 5 (:func:`fig5_bands`, :func:`band_deformation`): strips of x (normal to the base) of the
  last snapshot before first contact, followed by point id to the end — per strip the compression
  ratio of its width along x and the shear angle it acquires. Paper: DEM strips are compressed
  normal to the wall, MPM strips sheared.
- Fig. 6 (:func:`fig6_force`): the normal force on the retaining wall, kN/m, with the experiment's
  measured maximum (:mod:`compare.references`; for a reduced variant for orientation only). Paper
  (θ = 40°): a peak above the static force, higher in MPM; (θ = 30°): a rise to a constant, MPM
  lower; both above the experiment's maximum.

:func:`paper_figures` returns them as :class:`PaperFigure` (figure open, not saved). This module
never imports :mod:`compare.report` (the report imports it).

Its parts, re-exported here (``paper_figures.band_deformation``, ``paper_figures.fig6_force``, ...),
never import compare.report either:

    paper_common          PaperFigure, font sizes, solver order, names, colours, verdict words
    paper_measures        snapshot lookup, point matching and the measures of Figs 2–5
    paper_sample_figures  Figs 2 and 3 (the sample at release and deformed)
    paper_impact_figures  Figs 4, 5 and 6 (velocity field, colour bands, wall force)

Point order across snapshots (checked in dem/solver.py and mpm/solver.py ``snapshot``): both
solvers write the arrays of their ACTIVE points in storage order with ``id`` = the point's index
at creation (``np.arange``); the storage order never changes (MPM's slab sort sorts an index list,
not the point arrays; DEM's cell sort likewise), but a point removed from the domain (past the
chute end) drops out of every later snapshot, which shifts the array positions of all points
after it. Points are therefore matched by ``id`` (:func:`match_points`), by index only for a file
without ids holding the same number of points in both snapshots.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
from .paper_common import FS, FS_LABEL, PaperFigure  # noqa: E402,F401
from .paper_measures import (FRONT_FRACTION, MIN_CELL_FILL, MIN_STRIP_POINTS, N_STRIPS, Bands,  # noqa: E402,F401
                             band_deformation, front_motion, last_snapshot_before, match_points, nearest_snapshot,
                             point_half_size, sample_shape, snapshot_times, velocity_field)
from .paper_sample_figures import (HOMOGENEOUS_TOL, PAPER_T_DEFORMED_S, SHAPE_TOL_M, fig2_initial,  # noqa: E402,F401
                                   fig3_deformed)
from .paper_impact_figures import SIMILAR_THICKNESS, fig4_velocity, fig5_bands, fig6_force  # noqa: E402,F401


FIGURES = (fig2_initial, fig3_deformed, fig4_velocity, fig5_bands, fig6_force)


def paper_figures(analyses: dict) -> list[PaperFigure]:
    """analyses: solver name ("dem", "mpm", possibly others such as "external:yade") → compare.metrics.RunAnalysis (its .result is the cases.results.Result).
    Returns the figures that can be drawn from what exists (a solver missing → drawn with what is there and the sentence says so; a result without snapshots → the snapshot figures are skipped for it)."""
    analyses = {k: v for k, v in analyses.items() if v is not None}
    out = []
    for fn in FIGURES:
        pf = fn(analyses)
        if pf is not None:
            pf.measures = {k: float(v) for k, v in pf.measures.items()}
            out.append(pf)
    return out
