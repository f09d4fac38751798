"""The column-collapse family (issue 15, item 3): deposit measures of each run, power-law fits
against the aspect ratio a = H0/L0, and the family report (HTML + Markdown, PNG + SVG figures).

A *column-collapse* run is a chute case with θ = 0, no retaining wall and a gate release
(:func:`column_case_error` says why a case is not one). The measures, fits and published laws
are :mod:`compare.column_measures` (its module doc defines them), the tables, figures and page
:mod:`compare.column_report`; this module re-exports both, so ``compare.column_family.<name>``
stays the one way to reach them, and is the command line
``python -m granbench.compare.column_family --out DIR RESULT.h5 …``.
"""

from __future__ import annotations

from .column_measures import (  # noqa: F401 (re-exported)
    A_SPLIT, DEFAULT_THRESHOLD, MIN_FIT_POINTS, PUBLISHED, PUBLISHED_EXPONENTS, QUANTITIES, REST_KE_J_KG,
    REST_N_OUTPUTS, THRESHOLDS, ColumnRun, NotAColumnCollapse, PowerLaw, _cdf, _lube_height, _lube_runout,
    bin_width, column_case_error, family_fits, fit_power_law, measure_run, point_half_lengths, profile_edges,
    rest_state, runout_from_profile, thickness_profile, threshold_sensitivity, top_profile)
from .column_report import (  # noqa: F401 (re-exported)
    _style, build_family_report, fig_laws, fig_profiles, fits_frame, laws_figure, notes, profiles_figure,
    runs_csv_frame, runs_frame)


def main(argv=None) -> int:
    """``python -m granbench.compare.column_family --out DIR RESULT.h5 …``: the family page from result files."""
    import argparse
    import sys
    ap = argparse.ArgumentParser(prog="python -m granbench.compare.column_family", description=main.__doc__)
    ap.add_argument("results", nargs="+", help="result files (.h5) of one column-collapse family")
    ap.add_argument("--out", required=True, help="folder of the page")
    a = ap.parse_args(argv)
    try:
        path = build_family_report(a.results, a.out)
    except NotAColumnCollapse as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"column family report: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
