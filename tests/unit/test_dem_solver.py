"""DEM solver plumbing: blow-up handling, dt refusal, checkpoint state round trip."""

import numpy as np
import pytest

from granbench.cases import load_case
from granbench.cases.results import IncompleteResultError, read_result
from granbench.dem import solver
from granbench.dem.system import System, box_walls


def test_blow_up_raises_and_leaves_an_incomplete_file(tmp_path):
    # a far too soft contact: the dropped sphere sinks past max_overlap_fraction
    case = load_case("bounce", overrides=["contact.kn_N_m=50.0", "contact.ks_N_m=10.0"])
    with pytest.raises(solver.DemBlowUp, match="overlap"):
        solver.run(case, tmp_path / "b.h5")
    assert not (tmp_path / "b.h5").exists()
    inc = tmp_path / "b.incomplete.h5"
    assert inc.exists()
    with pytest.raises(IncompleteResultError):
        read_result(inc)
    r = read_result(inc, allow_incomplete=True)
    assert not r.completed and "overlap" in r.attrs["failure"]
    assert len(r.timeseries["time_s"]) > 1            # what it wrote is kept


def test_configured_dt_above_the_bound_is_refused(tmp_path):
    case = load_case("bounce", overrides=["numerics.dem.dt_s=1e-3"])
    with pytest.raises(ValueError, match="stability bound"):
        solver.run(case, tmp_path / "x.h5")


def test_rolling_friction_without_a_rolling_model_is_refused_not_ignored(tmp_path):
    """μ_r ≠ 0 needs contact.rolling_model (issue 15; the models: tests/verification/test_dem_rolling.py)."""
    from granbench.cases.loader import CaseError
    with pytest.raises(CaseError, match="rolling_model"):
        load_case("bounce", overrides=["contact.rolling_friction=0.1"])
    case = load_case("bounce", overrides=["contact.rolling_friction=0.1", "contact.rolling_model=constant_torque"])
    assert "type A" in solver.make_model(case).convention


def _bed(seed=3):
    rng = np.random.default_rng(seed)
    n = 64
    g = np.arange(4) * 0.02 + 0.012
    pos = np.array([(x, y, z) for z in g for y in g for x in g]) + rng.uniform(-3e-3, 3e-3, (n, 3))
    rad = rng.uniform(0.0047, 0.0075, n)
    return System(pos, rad, density=2650.0, kn=4e5, ks=1e5, beta=0.3, mu=0.8,
                  walls=box_walls((0, 0, 0), (0.09, 0.09, 1.0), 0.466, 0.268), gravity=(2.0, 0, -9.0),
                  dt=6e-6, skin=0.004)


def test_save_and_load_state_continue_bitwise(tmp_path):
    a = _bed()
    a.step(1500)
    solver.save_state(a, tmp_path / "s.npz", extra={"cursor": 7})
    b = _bed(seed=99)                                 # different start: everything must be restored
    extra = solver.load_state(b, tmp_path / "s.npz")
    assert extra == {"cursor": 7}
    a.step(1500)
    b.step(1500)
    assert np.array_equal(a.state.pos, b.state.pos)
    assert np.array_equal(a.state.omega, b.state.omega)
    assert a.scalars == b.scalars


class _Stop(Exception):
    pass


@pytest.mark.parametrize("spec,end,stop_at", [("bounce", 0.25, 0.0), ("mixer:small", 0.9, 0.65)])
def test_checkpoint_resume_gives_the_uninterrupted_result(tmp_path, spec, end, stop_at):
    """Killed and resumed from its checkpoint, a run writes the file an uninterrupted run writes; the
    mixer is stopped while its blades ramp up (the moving bodies' pose follows from the time)."""
    case = load_case(spec, overrides=[f"run.end_time_s={end}"])
    ref = read_result(solver.run(case, tmp_path / "ref.h5"))

    def stop(sim_t, *_progress):                 # "killed" at a progress report (every 0.5 s wall) past stop_at
        if sim_t >= stop_at:
            raise _Stop()

    ck = tmp_path / "run.ckpt"
    with pytest.raises(_Stop):
        solver.run(case, tmp_path / "run.h5", progress=stop, checkpoint_path=str(ck), checkpoint_interval_s=0.05)
    assert ck.exists()
    msgs = []
    path = solver.run(case, tmp_path / "run.h5", checkpoint_path=str(ck), checkpoint_interval_s=0.05, resume=True,
                      log=msgs.append)
    # it really resumed (a restart from t = 0 would give the same file too)
    resumed = [m for m in msgs if m.startswith("resumed at t = ")]
    assert resumed and float(resumed[0].split()[4]) > max(0.0, stop_at - 0.1)
    res = read_result(path)
    assert res.attrs["steps"] == ref.attrs["steps"]
    for k, v in ref.timeseries.items():
        np.testing.assert_array_equal(res.timeseries[k], v, err_msg=k)
    assert len(res.snapshots) == len(ref.snapshots)
    for a, b in zip(res.snapshots, ref.snapshots):
        assert a.time_s == b.time_s
        np.testing.assert_array_equal(a["position_m"], b["position_m"])
