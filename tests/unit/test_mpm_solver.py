"""MPM solver plumbing: time-step refusal, result file contents, blow-up handling,
runtime initialisation, checkpoint round trip. Small and short runs only."""
import math

import numpy as np
import pytest

from granbench.cases import load_case
from granbench.cases.results import read_result
from granbench.mpm import runtime


@pytest.fixture(scope="module", autouse=True)
def _ti():
    runtime.init("cpu", "f64")


def test_time_step_refuses_dt_above_cfl_bound():
    from granbench.mpm.solver import time_step
    dt, why, bound = time_step(0.01, 10.0, 0.0, 0.5)
    assert dt == pytest.approx(0.5 * 0.01 / 10.0) and "P-wave" in why
    assert time_step(0.01, 10.0, 0.0, 0.5, 1e-4)[0] == 1e-4
    with pytest.raises(ValueError, match="exceeds the CFL bound"):
        time_step(0.01, 10.0, 0.0, 0.5, 1e-3)
    assert "particle speed" in time_step(0.01, 1.0, 5.0, 0.5)[1]


def test_runtime_refuses_other_precision():
    with pytest.raises(RuntimeError, match="already initialised"):
        runtime.init("cpu", "f32")
    assert runtime.init("cpu", "f64")["precision"] == "f64"


SHORT = ["run.end_time_s=0.05", "numerics.mpm.cell_size_m=0.01", "output.snapshot_interval_s=0.025"]


def test_short_chute_run_writes_valid_file(tmp_path):
    from granbench.mpm.solver import run
    case = load_case("chute_40:small", SHORT)
    p = run(case, tmp_path / "r.h5")
    r = read_result(p)
    assert r.completed and r.solver == "mpm"
    ts = r.timeseries
    n_rows = int(round(0.05 / case.output.timeseries_interval_s)) + 1
    assert len(ts["time_s"]) == n_rows and ts["time_s"][0] == 0.0
    assert np.allclose(np.diff(ts["time_s"]), case.output.timeseries_interval_s)
    assert [s.time_s for s in r.snapshots] == pytest.approx([0.0, 0.025, 0.05])
    s0 = r.snapshots[0]
    mass = s0["mass_kg"].sum()
    rho = case.material.grain_density_kg_m3 * (1 - case.material.porosity)
    g = case.geometry
    assert mass == pytest.approx(rho * g.gate_x_m * g.sample_height_m * case.numerics.mpm.slice_width_m)
    assert np.all(s0["position_m"][:, 1] == 0.0) and s0["stress_Pa"].shape[1:] == (3, 3)
    # geostatic start: s_zz at the bottom ~ -rho g H
    assert s0["stress_Pa"][:, 2, 2].min() == pytest.approx(-rho * 9.81 * g.sample_height_m, rel=0.05)
    for s in r.snapshots:     # mass is conserved: points + what left the domain
        k = [abs(t - s.time_s) < 1e-12 for t in ts["time_s"]].index(True)
        assert s["mass_kg"].sum() + ts["mass_lost_kg"][k] == pytest.approx(mass, rel=1e-12)
    # the front has moved down the chute, the material accelerates
    assert ts["front_x_m"][-1] > ts["front_x_m"][0] + 0.005
    assert ts["kinetic_energy_J"][-1] > 0
    # no impact yet: the retaining wall is untouched; the base carries the load
    assert np.all(ts["force_retaining_N"] == 0.0)
    assert np.all(ts["force_base_normal_N"][1:] > 0)
    assert r.attrs["dt_s"] > 0 and "CFL" in r.attrs["dt_reason"]
    assert np.all(ts["max_cfl"][1:] <= case.numerics.mpm.cfl * (1 + 1e-9))
    assert len(ts["wall_pressure_Pa"][0]) == case.output.wall_pressure_bins


def test_blow_up_stops_run_and_marks_file_incomplete(tmp_path):
    from granbench.mpm.solver import MpmBlowUp, run
    case = load_case("chute_40:small", SHORT + ["numerics.mpm.max_speed_m_s=0.05"])
    with pytest.raises(MpmBlowUp, match="exceeds numerics.mpm.max_speed_m_s"):
        run(case, tmp_path / "b.h5")
    assert not (tmp_path / "b.h5").exists()
    r = read_result(tmp_path / "b.incomplete.h5", allow_incomplete=True)
    assert not r.completed and "MpmBlowUp" in r.attrs["failure"]
    assert len(r.timeseries["time_s"]) >= 1


def test_explicit_dt_above_bound_is_an_error(tmp_path):
    from granbench.mpm.solver import run
    case = load_case("chute_40:small", SHORT + ["numerics.mpm.dt_s=0.001"])   # < the output interval, > the CFL bound
    with pytest.raises(ValueError, match="exceeds the CFL bound"):
        run(case, tmp_path / "d.h5")


def test_state_export_import_round_trip(tmp_path):
    from granbench.mpm.solver import build, load_state, save_state
    case = load_case("chute_40:small", SHORT)
    sim, info = build(case)
    sim.set_dt(1e-4)
    sim.step(5)
    save_state(sim, tmp_path / "s.npz", extra={"k": 1})
    a = sim.export_state()
    sim.step(5)
    b = sim.export_state()
    sim2, _ = build(case)
    assert load_state(sim2, tmp_path / "s.npz") == {"k": 1}
    sim2.step(5)
    c = sim2.export_state()
    for k in ("x", "v", "C", "sig", "syy", "vol"):
        assert np.array_equal(b[k], c[k]), k     # bitwise: deterministic P2G ordering
    assert c["steps"] == b["steps"] == a["steps"] + 5


@pytest.mark.parametrize("lateral", ["smooth", "frictional"])
def test_short_3d_slice_run(tmp_path, lateral):
    """3-D slice: smooth lateral walls carry normal but no tangential force, frictional
    ones drag against the flow (force on the wall along +x) with |F_t| <= mu_l |F_n|."""
    from granbench.mpm.solver import run
    case = load_case("chute_40:small", ["run.end_time_s=0.02", "numerics.mpm.cell_size_m=0.0125",
                                        "numerics.mpm.dim=3", "output.snapshot_interval_s=0.02",
                                        f"numerics.mpm.lateral_boundary={lateral}"])
    r = read_result(run(case, tmp_path / "r3.h5"))
    ts = r.timeseries
    assert r.completed and len(ts["time_s"]) == 5
    s0 = r.snapshots[0]
    assert np.ptp(s0["position_m"][:, 1]) > 0          # points spread across the slice
    assert r.channel_width_m == pytest.approx(case.numerics.mpm.slice_width_m)
    fl, fr = ts["force_lateral_left_N"][1:], ts["force_lateral_right_N"][1:]
    assert np.all(fl[:, 1] < 0) and np.all(fr[:, 1] > 0)   # pushed outwards
    if lateral == "smooth":
        assert np.abs(fl[:, [0, 2]]).max() <= 1e-9 * np.abs(fl[:, 1]).max()
    else:
        mu = case.material.friction_lateral
        assert fl[-1, 0] > 0 and fr[-1, 0] > 0
        assert np.all(np.hypot(fl[:, 0], fl[:, 2]) <= mu * np.abs(fl[:, 1]) * (1 + 1e-9))
    rho = case.material.grain_density_kg_m3 * (1 - case.material.porosity)
    g = case.geometry
    assert s0["mass_kg"].sum() == pytest.approx(rho * g.gate_x_m * g.sample_height_m * case.numerics.mpm.slice_width_m)


def test_velocity_release_starts_with_uniform_v0(tmp_path):
    """release = velocity (the impact-block variant): every point starts at +x v0, so the
    t = 0 kinetic energy is M v0^2 / 2 exactly."""
    from granbench.mpm.solver import run
    v0 = 1.5
    case = load_case("chute_40:small", ["numerics.mpm.cell_size_m=0.01", "run.end_time_s=0.01",
                                        "output.snapshot_interval_s=0.01", "preparation.release=velocity",
                                        f"preparation.initial_velocity_m_s={v0}"])
    r = read_result(run(case, tmp_path / "v.h5"))
    s0 = r.snapshots[0]
    M = s0["mass_kg"].sum()
    assert r.timeseries["kinetic_energy_J"][0] == pytest.approx(0.5 * M * v0 ** 2, rel=1e-12)
    assert np.allclose(s0["velocity_m_s"], [v0, 0.0, 0.0])
    assert r.timeseries["front_x_m"][-1] > r.timeseries["front_x_m"][0] + 0.8 * v0 * 0.01


def test_settle_preparation_reaches_gravity_stress(tmp_path):
    """mpm_stress = settle: damped settling behind the gate from zero stress. At t = 0 the
    points are at rest and the mean vertical stress of the bulk (above two cells) matches
    -rho g (H - z0) within 5 %, and sigma_xx/sigma_zz = nu/(1-nu) (elastic: the sample
    stays inside the phi = 53 deg yield surface) within 5 %."""
    from granbench.cases.derived import k0_elastic
    from granbench.mpm.solver import run
    case = load_case("chute_40:small", ["numerics.mpm.cell_size_m=0.01", "run.end_time_s=0.01",
                                        "output.snapshot_interval_s=0.01", "preparation.mpm_stress=settle"])
    r = read_result(run(case, tmp_path / "s.h5"))
    s0 = r.snapshots[0]
    assert np.abs(s0["velocity_m_s"]).max() == 0.0
    rho = case.material.grain_density_kg_m3 * (1 - case.material.porosity)
    H, dx = case.geometry.sample_height_m, 0.01
    z = s0["position_m"][:, 2]
    bulk = (z > 2 * dx) & (z < H - 2 * dx)
    szz, sxx = s0["stress_Pa"][bulk, 2, 2], s0["stress_Pa"][bulk, 0, 0]
    # weight above each point: use the current height (the settling strain is ~1 %)
    exact = -rho * 9.81 * (z.max() + dx / 4 - z[bulk])
    assert abs(szz.mean() / exact.mean() - 1) <= 0.05
    assert abs(np.mean(sxx / szz) / k0_elastic(case.continuum.poisson_ratio) - 1) <= 0.05
    assert r.attrs["dt_s"] > 0


def _h5_datasets(path):
    """{name: array} of every dataset in a result file (time series, snapshots, provenance)."""
    import h5py
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, o: out.__setitem__(name, o[()]) if isinstance(o, h5py.Dataset) else None)
    return out


def _children(pid):
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            return [int(c) for c in f.read().split()]
    except OSError:
        return []


def test_sigkill_mid_run_then_resume_is_bitwise_equal(tmp_path):
    """Checkpoint/resume through the run driver (cases/driver.py, cases/checkpoint.py): an impact_block run (wall contact, dilute
    points, adaptive dt) is checkpointed every 0.2 s of wall time, its worker is killed
    with SIGKILL mid-way, `granbench run` resumes it, and every dataset of the result
    equals an uninterrupted run's bit for bit (the prerequisite, deterministic P2G and
    wall-impulse sums, is what makes this possible on several threads)."""
    import os
    import signal
    from granbench.cases.runner import Target, run_target, run_targets
    from granbench.cases.checkpoint import Checkpoints
    from tests.fakes.util import popen_cli, wait_for
    spec, sets = "impact_block:small", ["run.end_time_s=0.3"]
    ref = Target(spec, "mpm", overrides=sets, results_dir=tmp_path / "ref")
    assert run_target(ref)["status"] == "done"

    t = Target(spec, "mpm", overrides=sets, results_dir=tmp_path / "res")
    assert t.key == ref.key
    p = popen_cli("run", spec, "--solver", "mpm", "--results", t.results_dir, "--set", sets[0],
                  "--checkpoint-interval", "0.2")
    ck = Checkpoints(t.checkpoint_path, key=t.key)
    wait_for(lambda: (m := Checkpoints(t.checkpoint_path, key=t.key).meta()) and m["generation"] >= 2,
             timeout=60, what="a few mpm checkpoints")
    workers = _children(p.pid)
    assert workers, "no worker process under the runner"
    for w in workers:
        os.kill(w, signal.SIGKILL)
    os.kill(p.pid, signal.SIGKILL)
    p.communicate(timeout=30)
    m = ck.meta()
    assert 0 < m["sim_t"] < 0.3, m          # killed mid-way, not after the end
    assert not t.path.exists()

    rec = run_targets([t], quiet=True)[0]
    assert rec["status"] == "done", rec
    assert "resuming from checkpoint" in t.log_path.read_text()
    a, b = _h5_datasets(t.path), _h5_datasets(ref.path)
    assert sorted(a) == sorted(b) and len(a) > 20
    for name in a:
        assert np.array_equal(a[name], b[name]), f"dataset {name} differs after resume"
    ra, rb = read_result(t.path), read_result(ref.path)
    assert ra.completed and ra.attrs["steps"] == rb.attrs["steps"]
    assert ra.attrs["dt_min_s"] == rb.attrs["dt_min_s"] and ra.attrs["dt_max_s"] == rb.attrs["dt_max_s"]
    assert not list(t.folder.glob("*.ckpt*"))


def test_impact_block_does_not_blow_up(tmp_path):
    """Regression: impact_block:small (2 m/s block hitting the wall) blew up at t = 0.206 s
    (0.13 s at 4 mm cells). Points that separate after the impact go stress-free at the
    c = 0 apex and keep expanding (V/V0 reached 55); when such a point was compressed
    again it built stress from the first increment with a force V sigma J times that of a
    packed point of its mass, i.e. a wave speed c_p sqrt(J), and the CFL step set from
    c_p diverged. Now a dilute point carries no stress until it is back at the bulk
    density. Checks: the run passes the old blow-up time; volumes stay positive; the
    impact peak is the elastic (water-hammer) load rho c_p v h within a factor 2 (a
    plastic block with c_p = 6.6 m/s hit at 2.1 m/s: strain v/c_p ~ 0.3); the block
    comes to rest (KE < 5 % of the launch value)."""
    from granbench.cases import derived
    from granbench.mpm.solver import run
    case = load_case("impact_block:small", ["run.end_time_s=0.25", "output.snapshot_interval_s=0.125"])
    r = read_result(run(case, tmp_path / "i.h5"))
    ts = r.timeseries
    assert r.completed and ts["time_s"][-1] == pytest.approx(0.25)
    assert all(s["volume_m3"].min() > 0 for s in r.snapshots)
    assert ts["mass_lost_kg"][-1] == 0.0
    c, m, g = case.continuum, case.material, case.geometry
    rho = derived.bulk_density(m.grain_density_kg_m3, m.porosity)
    cp = derived.p_wave_speed(derived.constrained_modulus(c.youngs_modulus_Pa, c.poisson_ratio), rho)
    a = derived.sliding_acceleration(g.inclination_rad, m.friction_base)
    v_hit = math.sqrt(case.preparation.initial_velocity_m_s ** 2 + 2 * a * (g.wall_x_m - g.gate_x_m))
    water_hammer = rho * cp * v_hit * g.sample_height_m          # N/m
    peak = ts["force_retaining_normal_N"].max() / r.channel_width_m
    assert 0.5 * water_hammer < peak < 2.0 * water_hammer, (peak, water_hammer)
    assert ts["kinetic_energy_J"][-1] < 0.05 * ts["kinetic_energy_J"][0]


def test_dilute_point_carries_no_stress_until_recompacted():
    """The disconnection rule itself (mpm.kernels._g2p): a cohesionless point with zero
    stress and V > m / rho stays stress-free under compression; a packed one (V = m / rho)
    builds compressive stress from the same motion."""
    from granbench.mpm.sim import MpmSim, SimConfig
    cfg = SimConfig(dim=2, dx=0.01, lo=(0.0, 0.0), hi=(0.2, 0.2), gravity=(0.0, 0.0), density=1000.0,
                    E=1e5, nu=0.25, phi=math.radians(30), psi=0.0, cohesion=0.0, mu_base=None)
    for J, stressed in ((8.0, False), (1.0, True)):
        sim = MpmSim(cfg, 2)
        x = np.array([[0.1, 0.1], [0.11, 0.1]])
        m = 1000.0 * 0.005 ** 2
        sim.set_particles(x, vol=J * 0.005 ** 2, v=np.array([[0.5, 0.0], [-0.5, 0.0]]), mass=np.full(2, m))
        sim.set_dt(1e-4)
        sim.step(3)
        sig = sim.get("sig")
        assert (np.abs(sig).max() > 0) == stressed, (J, sig)
        if stressed:
            assert np.all(np.trace(sig, axis1=1, axis2=2) < 0)


def test_parallel_slab_binning_keeps_the_serial_stable_order():
    """The parallel counting sort of the P2G (per-block histograms + one prefix sum) must
    leave the points of each x-slab in ascending index order, as a serial stable sort
    does: the P2G sums are taken in that order. Points in shuffled order, some inactive,
    more points than blocks and some blocks empty of active points."""
    from granbench.mpm import kernels as K
    from granbench.mpm.sim import MpmSim, SimConfig
    rng = np.random.default_rng(3)
    cfg = SimConfig(dim=2, dx=0.01, lo=(0.0, 0.0), hi=(0.6, 0.2), gravity=(0.0, -9.81),
                    density=1500.0, E=1e5, nu=0.3, phi=math.radians(30), psi=0.0, cohesion=0.0,
                    mu_base=0.3, mu_back=0.0, mu_retaining=0.3, retaining_x=0.45,
                    retaining_h=0.1, retaining_thickness=0.02, pressure_bins=4)
    n = 3001
    x = np.column_stack([rng.uniform(0.0, 0.6, n), rng.uniform(0.0, 0.2, n)])
    x[: n // 3, 0] = rng.uniform(0.0, 0.1, n // 3)          # crowded slabs
    active = rng.random(n) > 0.2
    active[1000:1100] = False                                 # a block with no active point
    sim = MpmSim(cfg, n)
    sim.set_particles(x, 0.01 ** 2 / 4, active=active.astype(float))
    sim.set_dt(1e-5)
    xs = sim.get("x")[:, 0]
    sim.step(1)
    I = sim.Ibuf.to_numpy()
    ns = sim.n_slabs
    bx = np.floor((xs - sim.origin[0]) / cfg.dx - 0.5).astype(int)
    sid = np.where(active, np.clip(bx // K.SLAB, 0, ns - 1), -1)
    want = np.nonzero(active)[0][np.argsort(sid[active], kind="stable")]
    ord0 = 2 * (ns + 1)
    assert I[ns] == active.sum()
    assert np.array_equal(I[ord0:ord0 + active.sum()], want)
    assert np.array_equal(I[:ns + 1], np.concatenate([[0], np.cumsum(np.bincount(sid[active], minlength=ns))]))
    # every same-colour slab lies in exactly one P2G group, in order
    g0 = ord0 + 2 * n + K.BIN_BLOCKS * ns
    for colour in range(2):
        starts = I[g0 + colour * (K.P2G_GROUPS + 1): g0 + (colour + 1) * (K.P2G_GROUPS + 1)]
        assert starts[0] == 0 and starts[-1] == (ns + 1 - colour) // 2 and np.all(np.diff(starts) >= 0)
