"""`granbench bench dem-lammps-chute` (issue 26 item 4) on the tiny workload: the System it builds
(periodic x and y, no walls, fixed base of material 1 with LAMMPS's grain–base damping), a few hundred
steps (KE finite, the base does not move), the bench's result, and the comparison script with its
LAMMPS part skipped, with the reason, when no LAMMPS is on PATH."""

import math

import numpy as np

from granbench.benchmarks import dem_lammps_chute as bench
from granbench.benchmarks.peer import compare_lammps_chute as cmp
from granbench.benchmarks.peer import lammps_chute as lc


def test_the_tiny_chute_runs_and_its_base_does_not_move():
    w = lc.tiny(surface_velocity=2.0)
    s, _ = bench.build(w)
    a = lc.to_granbench_arrays(w)
    base = w.frozen
    assert s.period_x == 8.0 and s.period_y == 4.0 and s.primitives.shape.size == 0
    assert (s.state.mat == base).all() and np.allclose(s.state.mass[~base], 1.0)
    # LAMMPS's m_eff: m/2 between flowing grains (gn_pair), m against the base (gn_base)
    assert s.law.gn[0, 0] == a["gn_pair"] and s.law.gn[0, 1] == s.law.gn[1, 0] == a["gn_base"]
    assert s.law.gt.max() == 0.0 and s.law.kn_c[0, 0] == lc.KN and s.law.mu[0, 1] == lc.MU
    pos0 = s.state.pos[base].copy()
    ke0 = bench.ke_per_flowing_sphere(s)
    assert ke0 > 0.1
    s.step(400)
    ke = bench.ke_per_flowing_sphere(s)
    assert math.isfinite(ke) and 0.0 < ke < 10 * ke0
    assert np.array_equal(s.state.pos[base], pos0) and not s.state.vel[base].any()
    assert not (base[s.state.pair_i] & base[s.state.pair_j]).any()          # no base–base pairs
    assert (base[s.state.pair_i] | base[s.state.pair_j]).any()              # the flow meets the base
    assert s.state.active.all() and np.isfinite(s.state.pos).all()
    assert (s.state.pos[:, :2] >= -0.5 * s.skin).all() and (s.state.pos[:, 0] < 8.0 + 0.5 * s.skin).all()


def test_the_bench_reports_a_rate_and_the_ke_per_flowing_sphere():
    res = bench.run_bench(startup=200, steps=100, threads=1, repeat=2, seconds=0.01, thermo=50,
                          workload=lc.tiny(surface_velocity=2.0), log=lambda *a: None)
    assert res["n"] == 192 and res["n_flow"] == 160 and res["startup_steps"] == 200
    assert len(res["windows"]) == 2 and res["particle_steps_per_s"] > 0
    assert math.isfinite(res["ke_sphere_window"]) and res["ke_sphere_window"] > 0
    steps = [k for k, _ in res["ke_series"]]
    assert steps[0] == 0 and steps == sorted(steps) and all(k % 50 == 0 for k in steps)


def test_the_comparison_skips_lammps_with_the_reason_when_it_is_absent(monkeypatch, tmp_path):
    monkeypatch.setattr(lc, "find_lmp", lambda: None)
    out = []
    res = cmp.compare(startup=100, steps=50, repeat=1, threads=1, thermo=50, seconds=0.01, folder=tmp_path,
                      workload=lc.tiny(surface_velocity=2.0), log=out.append)
    assert "no LAMMPS executable on PATH" in res["lammps"]["skipped"]
    assert any("LAMMPS part skipped" in ln for ln in out) and "ratio" not in res
    assert res["granbench"]["particle_steps_per_s"] > 0 and len(res["load_avg_1min"]) == 3
