"""Runs are deterministic for a fixed seed and thread count: two runs, identical data.

Each solver runs a short chute_40:small (0.6 s: release, flow and first impact)
twice into separate folders; every time-series column and every snapshot field
must be bitwise equal. Only bookkeeping attributes (clock times, wall seconds)
may differ.
"""

import h5py
import numpy as np
import pytest

from cases.runner import Target, run_targets

# the integrity digest covers the clock attributes too, so it is as volatile as they are
VOLATILE = {"start_time", "end_time", "wall_seconds", "git_commit", "integrity_sha256"}


def _volatile(name: str) -> bool:
    """Clock readings: timestamps and anything measured in wall seconds or per second."""
    return name in VOLATILE or "wall_s" in name or name.endswith("per_s")
OVERRIDES = ("run.end_time_s=0.6",)


def _datasets(path):
    out = {}
    with h5py.File(path, "r") as f:
        attrs = {k: f.attrs[k] for k in f.attrs if not _volatile(k)}

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                out[name] = obj[()]
        f.visititems(visit)
    return attrs, out


@pytest.mark.parametrize("solver", ["dem", "mpm"])
def test_two_runs_identical(tmp_path, solver):
    a = Target("chute_40:small", solver, OVERRIDES, tmp_path / "a")
    b = Target("chute_40:small", solver, OVERRIDES, tmp_path / "b")
    recs = run_targets([a, b], jobs=1, quiet=True, timeout=600)
    assert all(r["status"] == "done" for r in recs), recs
    attrs_a, da = _datasets(a.path)
    attrs_b, db = _datasets(b.path)
    assert attrs_a == attrs_b
    assert da.keys() == db.keys() and len(da) > 10
    for k in da:
        np.testing.assert_array_equal(da[k], db[k], err_msg=k)
    assert np.abs(da["timeseries/force_retaining_N"]).max() > 0, "no impact in the window: comparison too weak"
