"""Validation tier (opt-in: ``pytest -m validation`` or ``make validation``).

The full-size reconstructed chute cases with both solvers, through the runner
(results in ``$GRANBENCH_RESULTS`` or ./results, so a later ``granbench report
chute_30 chute_40`` reuses them). Expected wall time on 2 idle cores: DEM about
5 min per case (5 000 grains, 3 s at dt = 1.25e-5 s, settling included; it was 9–19 min
at the former dt = 6.25e-6 s), MPM about 1 min per case (10 000 points). Figures of
each session: benchmarks/README.md.

The peak and static normal forces on the retaining wall per unit width are
printed beside the measured maximum (0.3 kN/m at 30°, 0.8 kN/m at 40°). The
paper itself finds both methods overestimating the measured peak, DEM by more
at 30° and MPM at 40°, so the assertion is deliberately loose and physical:
each model's peak lies within a factor 3 of the measured maximum, and the 40°
peak exceeds the 30° one for each solver.
"""

import pytest

from granbench.cases import load_case
from granbench.cases.results import read_result
from granbench.cases.runner import Target, run_targets
from granbench.compare.metrics import run_metrics

pytestmark = pytest.mark.validation

SPECS = ("chute_30", "chute_40")


@pytest.fixture(scope="module")
def full_runs():
    targets = {(s, v): Target(s, v) for s in SPECS for v in ("dem", "mpm")}
    recs = run_targets(list(targets.values()), jobs=1, timeout=3600)
    assert all(r["status"] in ("done", "skipped") for r in recs), recs
    return {k: run_metrics(read_result(t.path)) for k, t in targets.items()}


def test_full_size_against_measured_maxima(full_runs):
    lines = []
    for solver in ("dem", "mpm"):
        peaks = {}
        for spec in SPECS:
            m = full_runs[(spec, solver)]
            measured = load_case(spec).reference.measured_peak_force_kN_m
            peaks[spec] = m["peak_kN_m"]
            lines.append(f"{spec:<9} {solver}: peak {m['peak_kN_m']:.3f} kN/m at {m['t_peak_s']:.3f} s, "
                         f"static {m['static_kN_m']:.3f} kN/m, measured max {measured} kN/m")
            assert measured / 3 <= m["peak_kN_m"] <= 3 * measured, lines[-1]
        assert peaks["chute_40"] > peaks["chute_30"], f"{solver}: {peaks}"
    print("\n" + "\n".join(lines))
