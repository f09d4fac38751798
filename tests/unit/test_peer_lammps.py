"""The LAMMPS chute peer workload (benchmarks/peer/lammps_chute.py, issue 26 item 4): the generator,
the data-file writer, the log parser on real LAMMPS output, the translation to our law's constants,
and (when LAMMPS is on PATH) a few hundred steps of a tiny workload run by LAMMPS itself."""

import math
import shutil

import numpy as np
import pytest

from granbench.benchmarks.peer import lammps_chute as L

# Real LAMMPS output (Debian's lammps 29 Sep 2021 - Update 2), captured from
# `python -m granbench.benchmarks.peer.lammps_chute run --folder F --tiny --steps 300,200 --thermo 100`,
# shortened: the input echo is cut, the first run's log is kept whole, the second one's tail is cut.
LOG = """LAMMPS (29 Sep 2021 - Update 2)
  using 1 OpenMP thread(s) per MPI task
read_data       data.chute
Reading data file ...
  orthogonal box = (0.0000000 0.0000000 0.0000000) to (8.0000000 4.0000000 10.211198)
  1 by 1 by 1 MPI processor grid
  reading atoms ...
  192 atoms
  read_data CPU = 0.001 seconds
thermo          100

run             300
Neighbor list info ...
  update every 1 steps, delay 0 steps, check yes
  max neighbors/atom: 2000, page size: 100000
  master list distance cutoff = 1.1
  ghost atom cutoff = 1.1
  binsize = 0.55, bins = 15 8 17
  1 neighbor lists, perpetual/occasional/extra = 1 0 0
  (1) pair gran/hooke/history, perpetual
      attributes: half, newton off, size, history
      pair build: half/size/bin/newtoff
      stencil: full/bin/3d
      bin: standard
Per MPI rank memory allocation (min/avg/max) = 9.993 | 9.993 | 9.993 Mbytes
Step Atoms KinEng c_rot v_ke_sphere 
       0      192            0            0            0 
     100      192        0.008            0        5e-05 
     200      192        0.032            0       0.0002 
     300      192        0.072            0      0.00045 
Loop time of 0.00248224 on 1 procs for 300 steps with 192 atoms

Performance: 1044218.967 tau/day, 120858.677 timesteps/s
99.4% CPU use with 1 MPI tasks x 1 OpenMP threads

MPI task timing breakdown:
Section |  min time  |  avg time  |  max time  |%varavg| %total
---------------------------------------------------------------
Pair    | 0.00039979 | 0.00039979 | 0.00039979 |   0.0 | 16.11
Neigh   | 0          | 0          | 0          |   0.0 |  0.00
Comm    | 0.00070229 | 0.00070229 | 0.00070229 |   0.0 | 28.29
Output  | 4.9944e-05 | 4.9944e-05 | 4.9944e-05 |   0.0 |  2.01
Modify  | 0.0010586  | 0.0010586  | 0.0010586  |   0.0 | 42.65
Other   |            | 0.0002716  |            |       | 10.94

Nlocal:        192.000 ave         192 max         192 min
Histogram: 1 0 0 0 0 0 0 0 0 0
Total # of neighbors = 140
Ave neighs/atom = 0.72916667
Neighbor list builds = 0
Dangerous builds = 0
run             200
Per MPI rank memory allocation (min/avg/max) = 9.993 | 9.993 | 9.993 Mbytes
Step Atoms KinEng c_rot v_ke_sphere 
     300      192        0.072            0      0.00045 
     400      192        0.128            0       0.0008 
     500      192          0.2            0      0.00125 
Loop time of 0.00159469 on 1 procs for 200 steps with 192 atoms

Performance: 1083593.467 tau/day, 125415.911 timesteps/s
Total wall time: 0:00:00
"""


def _pairs_min_distance(pos, lx, ly):
    """Smallest centre distance between two rows of ``pos``, minimum image in x and y (brute force)."""
    d = pos[:, None, :] - pos[None, :, :]
    d[..., 0] -= lx * np.round(d[..., 0] / lx)
    d[..., 1] -= ly * np.round(d[..., 1] / ly)
    r = np.sqrt((d ** 2).sum(-1))
    np.fill_diagonal(r, np.inf)
    return r.min()


def test_default_workload_has_the_published_size_and_a_frozen_base():
    w = L.generate(seed=0)
    assert (w.n, w.n_flow, int(w.frozen.sum())) == (L.PUBLISHED["atoms"], L.PUBLISHED["active"], L.PUBLISHED["bottom"])
    assert np.all(w.diameter == 1.0)
    assert w.mass == pytest.approx(np.ones(w.n))                     # d = 1, m = 1 (density 6/π)
    np.testing.assert_array_equal(w.box_lo, [0, 0, 0])
    assert tuple(w.box_hi[:2]) == (40.0, 20.0)
    assert np.all((w.pos[:, 0] >= 0) & (w.pos[:, 0] < 40) & (w.pos[:, 1] >= 0) & (w.pos[:, 1] < 20))
    assert np.all(w.pos[:, 2] - 0.5 >= w.box_lo[2]) and np.all(w.pos[:, 2] + 0.5 <= w.box_hi[2])
    base, flow = w.pos[w.frozen], w.pos[~w.frozen]
    # the base is the bottom layer: centres between 0.5 d and 0.5 d + roughness, every grain above it
    assert base[:, 2].min() >= 0.5 and base[:, 2].max() <= 0.5 + w.params["base_roughness"]
    assert flow[:, 2].min() > base[:, 2].max() + 1.0
    assert w.frozen[:912].all() and not w.frozen[912:].any()


def test_generator_is_deterministic_and_seeded():
    a, b, c = L.generate(seed=3), L.generate(seed=3), L.generate(seed=4)
    np.testing.assert_array_equal(a.pos, b.pos)
    assert not np.array_equal(a.pos, c.pos)


def test_no_flowing_sphere_overlaps_another_or_the_base():
    # Tolerance: none, and 0.01 d of margin. By construction (in-layer spacing 40/38 = 1.0526 d,
    # staggered layers 0.85 d apart: next-layer neighbour at 1.143 d; jitter ±0.02 d per coordinate)
    # the closest flowing pair is ≥ 1.0526 − 0.04 = 1.0126 d apart, so the start has no contact at
    # all; the check is exact, on a periodic minimum image in x and y. It is done on a slab of 4
    # layers (two of each stagger; every layer repeats the same rule) to stay cheap.
    w = L.generate(seed=0)
    flow = w.pos[~w.frozen]
    per_layer = w.params["nx"] * w.params["ny"]
    slab = flow[: 4 * per_layer]
    assert _pairs_min_distance(slab, 40.0, 20.0) >= 1.0 + 0.01
    # the lowest flowing layer clears the highest bump of the base
    low = flow[:per_layer]
    base = w.pos[w.frozen]
    d = low[:, None, :] - base[None, :, :]
    d[..., 0] -= 40 * np.round(d[..., 0] / 40)
    d[..., 1] -= 20 * np.round(d[..., 1] / 20)
    assert np.sqrt((d ** 2).sum(-1)).min() > 1.0


def test_base_has_no_hole_a_sphere_falls_through():
    # every point of the floor plane lies within 1 d (horizontal) of a base centre, so a flowing
    # sphere (d = 1) resting on the base cannot sink between base spheres down to z = 0.5
    w = L.generate(seed=0)
    base = w.pos[w.frozen]
    gx, gy = np.meshgrid(np.linspace(0, 40, 161), np.linspace(0, 20, 81))
    pts = np.stack([gx.ravel(), gy.ravel()], 1)
    dx = pts[:, None, 0] - base[None, :, 0]
    dy = pts[:, None, 1] - base[None, :, 1]
    dx -= 40 * np.round(dx / 40)
    dy -= 20 * np.round(dy / 20)
    assert np.sqrt(dx ** 2 + dy ** 2).min(axis=1).max() < 0.8


def test_generator_refuses_a_lattice_that_would_overlap():
    with pytest.raises(ValueError, match="spacings"):
        L.generate(nx=40)                         # 40/40 = 1.0 d: jitter would make overlaps
    with pytest.raises(ValueError, match="even"):
        L.generate(base_ny=23)


def test_data_file_reads_back(tmp_path):
    w = L.tiny(seed=1)
    paths = L.write_lammps(w, tmp_path, steps=(100, 50), thermo_every=10)
    back = L.read_data_counts(paths["data"])
    assert back["atoms"] == back["rows"] == w.n == 192
    assert back["types"] == 2
    assert back["per_type"] == {1: w.n_flow, 2: int(w.frozen.sum())}
    assert back["ids"] == list(range(1, w.n + 1))
    np.testing.assert_allclose(back["xyz"], w.pos, rtol=0, atol=1e-12)
    assert back["box"]["x"] == (0.0, 8.0) and back["box"]["y"] == (0.0, 4.0)
    script = paths["input"].read_text()
    for line in ("pair_style      gran/hooke/history 200000.0 NULL 50.0 NULL 0.5 0\n", "boundary        p p fs",
                 "fix             1 all gravity 1.0 chute 26.0", "fix             2 bottom freeze",
                 "fix             3 active nve/sphere", "neighbor        0.1 bin", "timestep        0.0001",
                 "comm_modify     vel yes", "neigh_modify    exclude group bottom bottom", "thermo_modify   norm no flush yes",
                 f"variable        ke_sphere equal ke/{w.n_flow}", "run             100\nrun             50\n"):
        assert line in script
    assert "limit_damping" not in script
    L.write_lammps(w, tmp_path, steps=10, limit_damping=True)
    assert "0.5 0 limit_damping\n" in paths["input"].read_text()


def test_parser_reads_the_thermo_tables_and_loop_lines():
    res = L.parse_log(LOG)
    assert res["version"] == "LAMMPS (29 Sep 2021 - Update 2)"
    r0, r1 = res["runs"]
    assert (r0["procs"], r0["steps"], r0["atoms"], r0["loop_s"]) == (1, 300, 192, 0.00248224)
    assert r0["particle_steps_per_s"] == pytest.approx(192 * 300 / 0.00248224)
    assert (r1["steps"], r1["loop_s"]) == (200, 0.00159469)
    np.testing.assert_array_equal(r1["thermo"]["step"], [300, 400, 500])
    th = res["thermo"]                                        # the seam row 300 kept once
    np.testing.assert_array_equal(th["step"], [0, 100, 200, 300, 400, 500])
    np.testing.assert_array_equal(th["ke"], [0, 0.008, 0.032, 0.072, 0.128, 0.2])
    np.testing.assert_array_equal(th["ke_sphere"] * 160, th["ke"])
    ke = L.steady_ke(th, 300, 500)
    assert ke["n"] == 3 and ke["mean"] == pytest.approx((0.00045 + 0.0008 + 0.00125) / 3)


def test_parser_ignores_a_warning_inside_a_table():
    text = LOG.replace("     200      192        0.032            0       0.0002 \n",
                       "WARNING: Shrink-wrap boundary moved (src/domain.cpp:500)\n"
                       "     200      192        0.032            0       0.0002 \n")
    np.testing.assert_array_equal(L.parse_log(text)["thermo"]["step"], [0, 100, 200, 300, 400, 500])


def test_granbench_arrays_and_law_constants():
    w = L.tiny()
    g = L.to_granbench_arrays(w)
    assert g["pos"].shape == (192, 3) and g["radius"] == pytest.approx(0.5) and g["mass"] == pytest.approx(1.0)
    assert (g["lx"], g["ly"]) == (8.0, 4.0) and g["frozen"].sum() == 32
    th = math.radians(26.0)
    np.testing.assert_allclose(g["gravity"], [math.sin(th), 0, -math.cos(th)])
    assert g["kn"] == 2e5 and g["ks"] == pytest.approx(2e5 * 2 / 7) and g["mu"] == 0.5 and g["gt"] == 0.0
    # c_n = γn m_eff = gn √(m_eff kn): the same dashpot as LAMMPS's for each kind of contact
    for kind, meff in (("pair", 0.5), ("base", 1.0)):
        assert g[f"gn_{kind}"] * math.sqrt(meff * 2e5) == pytest.approx(50.0 * meff)
        assert g[f"beta_{kind}"] == pytest.approx(g[f"gn_{kind}"] / 2)
    assert g["gn_pair"] == pytest.approx(0.0790569, rel=1e-6) and g["gn_base"] == pytest.approx(0.1118034, rel=1e-6)
    assert g["restitution_pair"] == pytest.approx(0.8832, abs=1e-4)
    # scaled: d = 2 m keeps the dimensionless groups (kn d/(m g), γn √(d/g), g dt²/d … τ stays 1 s)
    g2 = L.to_granbench_arrays(w, length_m=2.0)
    assert g2["radius"] == pytest.approx(1.0) and g2["mass"] == pytest.approx(8.0) and g2["lx"] == 16.0
    assert g2["kn"] * 2.0 / (8.0 * 2.0) == pytest.approx(2e5)


@pytest.mark.skipif(L.find_lmp() is None, reason="LAMMPS is not on PATH (Debian: apt-get install lammps)")
def test_lammps_runs_the_tiny_workload(tmp_path):
    # 400 steps = 0.04 τ: the flowing spheres start 0.05 d above the base's highest bump and touch
    # nothing in that time (free fall covers ½ g t² ≈ 0.0008 d), so the KE per flowing sphere must be
    # free fall's ½ (g t)² exactly (LAMMPS prints 6 significant digits) — this checks the gravity
    # magnitude, the unit mass, that ke is translational and that v_ke_sphere divides by the flowing count.
    w = L.tiny(seed=2)
    L.write_lammps(w, tmp_path, steps=(200, 200), thermo_every=100)
    res = L.run_lammps(tmp_path, ranks=1, timeout=60)
    assert [r["steps"] for r in res["runs"]] == [200, 200] and all(r["atoms"] == 192 for r in res["runs"])
    assert all(r["loop_s"] > 0 and r["particle_steps_per_s"] > 0 for r in res["runs"])
    th = res["thermo"]
    np.testing.assert_array_equal(th["step"], [0, 100, 200, 300, 400])
    t = th["step"] * 1e-4
    np.testing.assert_allclose(th["ke_sphere"], 0.5 * t ** 2, rtol=1e-5, atol=1e-12)
    np.testing.assert_allclose(th["ke"], 160 * th["ke_sphere"], rtol=1e-5)
    assert np.all(th["rot"] == 0)


def test_bagnold_start_writes_velocities(tmp_path):
    w = L.generate(seed=0, surface_velocity=10.5)
    flow = ~w.frozen
    assert np.all(w.vel[w.frozen] == 0) and np.all(w.vel[:, 1:] == 0)
    assert 0 <= w.vel[flow, 0].min() and w.vel[flow, 0].max() == pytest.approx(10.5)
    ke = 0.5 * (w.vel[flow, 0] ** 2).mean()
    assert ke == pytest.approx(0.5 * 0.45 * 10.5 ** 2, rel=0.05)       # ∫(1 − (1 − ζ)^1.5)² dζ = 0.45
    paths = L.write_lammps(w, tmp_path, steps=10)
    text = paths["data"].read_text()
    vel = text.split("Velocities\n\n")[1].splitlines()
    assert len(vel) == w.n and vel[-1].split()[0] == str(w.n)
    assert float(vel[-1].split()[1]) == pytest.approx(w.vel[-1, 0])
    assert L.read_data_counts(paths["data"])["rows"] == w.n
