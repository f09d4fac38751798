"""Runs are deterministic: two runs of one target in one environment, identical answers.

Each solver runs a short chute_40:small (0.6 s: release, flow and first impact)
twice into separate folders; every dataset (time series and snapshots) and every
*physics* attribute must be bitwise equal. What a run records about itself — clock
times, wall seconds, rates, thread counts, the environment (``env_*``), the runner's
stamps — is recorded, not compared (:func:`cases.results.is_physics_attr`): the fair
core share gives a run 1 thread when another granbench run is alive on the machine and
2 when it is alone, and the result must not care (issue 23). That the thread count was
in fact free to differ is not assumed: the recorded counts are printed.
"""

import h5py
import numpy as np
import pytest

from granbench.cases.results import physics_attrs
from granbench.cases.runner import Target, run_targets

OVERRIDES = ("run.end_time_s=0.6",)


def _datasets(path):
    out = {}
    with h5py.File(path, "r") as f:
        attrs = physics_attrs(f.attrs)
        threads = str(f.attrs.get("env_threads", "?"))

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                out[name] = obj[()]
        f.visititems(visit)
    return attrs, out, threads


@pytest.mark.parametrize("solver", ["dem", "mpm"])
def test_two_runs_identical(tmp_path, solver):
    a = Target("chute_40:small", solver, OVERRIDES, tmp_path / "a")
    b = Target("chute_40:small", solver, OVERRIDES, tmp_path / "b")
    recs = run_targets([a, b], jobs=1, quiet=True, timeout=600)
    assert all(r["status"] == "done" for r in recs), recs
    attrs_a, da, ta = _datasets(a.path)
    attrs_b, db, tb = _datasets(b.path)
    print(f"{solver}: threads {ta} and {tb}")
    assert "env_numpy" not in attrs_a and "dt_s" in attrs_a       # the split is the intended one
    assert attrs_a == attrs_b
    assert da.keys() == db.keys() and len(da) > 10
    for k in da:
        np.testing.assert_array_equal(da[k], db[k], err_msg=k)
    assert np.abs(da["timeseries/force_retaining_N"]).max() > 0, "no impact in the window: comparison too weak"
