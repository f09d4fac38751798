"""Regression tier of the bodies cases (issue 17): drum:small and mixer:small with DEM.

Both run once per session through the make-style runner into the regression results folder
(``.cache/regression-results`` or ``$GRANBENCH_REGRESSION_RESULTS``, as the chute tier), then
every baseline metric (compare/baseline.py: the drum's steady drive torque, moment balance and
dynamic angle of repose; the mixer's blade drive torque and Lacey index) must stay within the
tolerance stored in ``tests/baselines/<case>__dem.json``: 3 × the spread over runs at four other
time steps (the lattice preparation does not depend on the seed), with floors of 1 % (torques),
0.5° (angles) and 0.02 (mixing index).
"""

from __future__ import annotations

import pytest

from granbench.cases import load_case
from granbench.cases.runner import Target, run_targets
from granbench.compare.baseline import compare_to_baseline, load_baseline, metrics_of, provenance_mismatch
from tests.regression.test_chute_regression import RESULTS

SPECS = ("drum:small", "mixer:small")


@pytest.fixture(scope="session")
def bodies_nominal():
    targets = {s: Target(s, "dem", (), RESULTS) for s in SPECS}
    recs = run_targets(list(targets.values()), jobs=2, quiet=True, timeout=900)
    failed = [f"{r['target']}: {r['why']}\n{r.get('log_tail', '')}" for r in recs if r["status"] == "failed"]
    assert not failed, "regression runs failed:\n" + "\n".join(failed)
    return targets


@pytest.mark.parametrize("spec", SPECS)
def test_body_metrics_match_baseline(bodies_nominal, spec):
    bad = compare_to_baseline(metrics_of(bodies_nominal[spec].path), load_baseline(spec, "dem"))
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("spec", SPECS)
def test_bodies_baseline_measured_on_current_case(spec):
    why = provenance_mismatch(load_baseline(spec, "dem"), load_case(spec), "dem")
    assert not why, why


def test_drum_torque_is_its_moment_balance_in_the_baseline():
    """The stored drum baseline itself obeys the moment balance (steady drive torque = M g |x_cm|)
    within its own tolerance: a baseline measured on a broken torque output could not be stored
    unnoticed."""
    m = load_baseline("drum:small", "dem")["metrics"]
    assert abs(m["drive_torque_Nm"]["value"] - m["moment_balance_Nm"]["value"]) <= m["drive_torque_Nm"]["tolerance"]
