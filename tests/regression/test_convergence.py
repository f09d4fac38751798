"""Convergence: MPM against grid spacing, DEM against the time step.

MPM: chute_40:small at dx = 6.25, 5 and 4 mm (the baseline's resolution set).
The peak and static wall forces must converge: the change from 5 → 4 mm is
smaller than from 6.25 → 5 mm (a first-order-or-better method on a refined
grid), and the finest two agree within 10 % (the plateau ripple is ~5 %).

DEM: impact_block:small at dt_safety 0.1 (t_c/10, the library's default: docs/DECISIONS.md
"DEM time step") and 0.05 (t_c/20). A dense granular impact is chaotic: any perturbation, a
smaller dt included, decorrelates the grain-scale history, so the answer cannot converge to
round-off. The claim tested is that the run at dt/2 is one more realization of the baseline's
seed ensemble (tests/baselines/impact_block__small__dem.json, 12 packing seeds at dt): its peak and
static forces fall inside the baseline's band (mean ± 4 s √(1 + 1/n), the same rule as the regression
tier), so the time step is not what sets the answer. (The earlier form — |F(dt/2) − F(dt)| < 2 s —
compared two realizations at 1.4 standard deviations of their difference and failed on one in six
draws by chance alone; issue 23.)
(Measured, `granbench sweep impact_block:small --grid numerics.dem.dt_safety=0.025,0.05,0.1,0.15`:
peak 0.927 / 0.981 / 0.973 / 0.981 kN/m, static 0.148 / 0.145 / 0.139 / 0.144 kN/m, seed σ of
the peak 0.041 kN/m.)
"""

import os
from pathlib import Path

import pytest

from granbench.cases.results import read_result
from granbench.cases.runner import Target, run_targets
from granbench.compare.metrics import run_metrics

ROOT = Path(__file__).resolve().parents[2]
RESULTS = Path(os.environ.get("GRANBENCH_REGRESSION_RESULTS", ROOT / ".cache" / "regression-results"))


def _metrics(spec, solver, override_sets):
    targets = [Target(spec, solver, ov, RESULTS) for ov in override_sets]
    recs = run_targets(targets, jobs=2, quiet=True, timeout=900)
    assert all(r["status"] in ("done", "skipped") for r in recs), recs
    return [run_metrics(read_result(t.path)) for t in targets]


def test_mpm_grid_convergence():
    coarse, mid, fine = _metrics("chute_40:small", "mpm", [("numerics.mpm.cell_size_m=0.00625",), (),
                                                           ("numerics.mpm.cell_size_m=0.004",)])
    for key in ("peak_kN_m", "static_kN_m"):
        d1, d2 = abs(mid[key] - coarse[key]), abs(fine[key] - mid[key])
        assert d2 < d1 or d2 < 0.02 * abs(fine[key]), f"{key}: |Δ| 6.25→5 mm {d1:.4g}, 5→4 mm {d2:.4g} kN/m"
        assert fine[key] == pytest.approx(mid[key], rel=0.10), key


def test_dem_time_step_convergence():
    from granbench.compare.baseline import load_baseline
    band = load_baseline("impact_block:small", "dem")["metrics"]
    (half,) = _metrics("impact_block:small", "dem", [("numerics.dem.dt_safety=0.05",)])
    for key in ("peak_kN_m", "static_kN_m"):
        b = band[key]
        assert abs(half[key] - b["value"]) <= b["tolerance"], (
            f"{key}: at dt/2 {half[key]:.4g} kN/m, the dt ensemble {b['value']:.4g} ± {b['tolerance']:.3g} "
            f"(seed spread {b['spread']:.3g}, n {b.get('n', len(b['runs']))})")
