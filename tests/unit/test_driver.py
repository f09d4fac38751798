"""The one run driver (cases/driver.py): output schedule, t = 0 row, interval rows,
blow-up handling, checkpoint/resume — exercised in-process with the fake model."""

import math

import numpy as np
import pytest

from granbench.cases.checkpoint import Checkpoints
from granbench.cases.driver import BlowUp, OutputSchedule, run
from granbench.cases.loader import load_case
from granbench.cases.results import incomplete_path, read_result
from tests.fakes import fake_solver
from tests.fakes.util import assert_results_equal, use_fake


def test_output_schedule_writes_t0_and_every_interval():
    s = OutputSchedule(0.005, 0.05, 0.1)
    dt, t, rows, snaps = 0.0011, 0.0, [], []
    row, snap = s.due(0.0)
    assert row and snap
    while t < 0.1 - 1e-12:
        t += dt
        row, snap = s.due(t)
        rows += [t] if row else []
        snaps += [t] if snap else []
    assert len(rows) == 20  # one per 5 ms interval after t = 0
    assert np.all(np.diff(rows) > 0.004)
    assert len(snaps) == 2


def test_next_time_is_the_next_row_or_snapshot_or_the_end():
    s = OutputSchedule(0.01, 0.025, 0.042)
    s.due(0.0)
    seen = []
    t = 0.0
    while t < 0.042:
        t = s.next_time()
        seen.append(round(t, 12))
        s.due(t)
    assert seen == [0.01, 0.02, 0.025, 0.03, 0.04, 0.042]
    # a snapshot time equal to a row time up to rounding is the row time (one advance, not two)
    s = OutputSchedule(0.001, 0.05, 1.0)
    s.k_ts, s.k_snap = 50, 1
    assert s.next_time() == 50 * 0.001


def _case(end=0.1):
    return load_case("chute_40:small", [f"run.end_time_s={end}"])


def test_rows_snapshots_and_t0(tmp_path, monkeypatch):
    use_fake(monkeypatch)
    case = _case(0.1)
    path = run(fake_solver.make_model(case), case, tmp_path / "r.h5")
    r = read_result(path)
    o = case.output
    n_rows = round(0.1 / o.timeseries_interval_s) + 1
    assert r.completed and len(r.time_s) == n_rows
    assert r.time_s[0] == 0.0 and math.isclose(r.time_s[-1], 0.1)
    assert r.snapshots[0].time_s == 0.0
    assert r.attrs["dt_s"] == pytest.approx(2e-3) and r.attrs["dt_reason"] == "fake: fixed"


def test_a_blow_up_keeps_what_was_written_marked_incomplete(tmp_path, monkeypatch):
    use_fake(monkeypatch, mode="nan")
    case = _case(0.2)
    with pytest.raises(BlowUp, match="non-finite"):
        run(fake_solver.make_model(case), case, tmp_path / "r.h5")
    assert not (tmp_path / "r.h5").exists()
    bad = read_result(incomplete_path(tmp_path / "r.h5"), allow_incomplete=True)
    assert not bad.completed and "FakeBlowUp" in bad.attrs["failure"]
    assert 0 < len(bad.time_s) and bad.time_s[-1] < 0.2


class _Kill(Exception):
    pass


def test_resume_from_a_checkpoint_equals_the_uninterrupted_run(tmp_path, monkeypatch):
    use_fake(monkeypatch)
    case = _case(0.4)
    ref = read_result(run(fake_solver.make_model(case), case, tmp_path / "ref.h5"))
    use_fake(monkeypatch, step_s=0.004)
    ck = Checkpoints(tmp_path / "r.ckpt", interval_s=0.05, key="k")

    def kill(sim_t, end_t, steps, sps, phase):
        if phase == "run" and ck.exists() and ck.meta()["generation"] >= 1:
            raise _Kill()

    with pytest.raises(_Kill):
        run(fake_solver.make_model(case), case, tmp_path / "r.h5", progress=kill, checkpoints=ck)
    t_ck = ck.meta()["sim_t"]
    assert 0 < t_ck < 0.4
    use_fake(monkeypatch)
    msgs = []
    path = run(fake_solver.make_model(case), case, tmp_path / "r.h5", checkpoints=Checkpoints(ck.path, key="k"),
               resume=True, log=msgs.append)
    assert any(m.startswith("resumed at t = ") for m in msgs)
    assert_results_equal(read_result(path), ref)
