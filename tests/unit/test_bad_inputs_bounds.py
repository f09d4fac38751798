"""Every input has a bound (issue 24, items 7, 8, 9 and the rule "every count, size, length, time
step and wall-time estimate that a user can set has an upper bound checked before any allocation").

One table of bad inputs for the bounds (cases/limits.py and the commands' options): each entry runs
through the CLI in process (``granbench.cli.main.main``, the fake solver behind ``run``) and must exit 2
with a message naming the file or option, the key, the value and the bound, without a traceback,
CHEAPLY (within :data:`PEAK_BYTES` of Python allocations, measured with tracemalloc: the "before"
behaviour of these inputs grew to 11.5–24 GB; memory, not seconds, because a test asserts no timings
and a loaded machine stretches any), and write nothing at all
(the results folder included). The worst of them also run in a subprocess under a 1 GB
address-space cap (``resource.setrlimit``). The functions below the table test each bound's
arithmetic (the lattice count, the step and wall-time estimates, the library within the defaults,
the limits outside every hash).
"""

from __future__ import annotations

import re
import resource
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from granbench.cases import bodies, derived, library_names, limits, load_case
from granbench.cli.main import main
from granbench.cases.loader import list_variants
from tests.fakes.util import LIB, ROOT, use_fake
from tests.unit.test_bad_inputs import Bad, _edit, args, case

PEAK_BYTES = 256 * 2 ** 20    # and allocates less than this (tracemalloc peak; the inputs below asked for GBs)

RUN = ("run", "chute_40:small", "--solver", "dem", "-q")
RUN_MPM = ("run", "chute_40:small", "--solver", "mpm", "-q")
HERTZ = ('contact={model="hertz_mindlin", youngs_modulus_Pa=1e30, poisson_ratio=0.25, restitution_normal=0.5, '
         'friction_angle_deg=53.0}')
# the lattice: a 10 × 7.5 × 10 m box at 3 mm spacing (d50 3 mm, no gap) in a drum that holds it
BIG_LATTICE = ["--set", "geometry.domain_lo_m=[-9.0,-1.0,-9.0]", "--set", "geometry.domain_hi_m=[9.0,9.0,9.0]",
               "--set", "preparation.lattice_lo_m=[-5.0,0.0,-5.0]", "--set", "preparation.lattice_hi_m=[5.0,7.5,5.0]",
               "--set", "preparation.lattice_gap_m=0.0", "--set",
               'bodies=[{name="drum", kind="cylinder", point_m=[0.0,-0.5,0.0], axis=[0.0,1.0,0.0], radius_m=8.0, '
               'length_m=8.5, caps="both", friction=0.5, motion="rotation", angular_velocity_rad_s=1.0}]']
SMALL_DRUM = ('bodies=[{{ name = "drum", kind = "cylinder", point_m = [0.0, 0.0, 0.0], axis = [0.0, 1.0, 0.0], '
              'radius_m = 0.05, length_m = 0.03, caps = "both", friction = 0.5, motion = "{motion}", {how} }}]')
TENTH = ["--set", "material.d_min_m=9.4e-4", "--set", "material.d50_m=1.41e-3", "--set", "material.d_max_m=1.88e-3"]
CAL = ("calibrate", "chute_40", "--results", "{tmp}/results", "--out", "{tmp}/results/cal", "-q")
REP = ("report", "chute_40:small", "--no-run", "--solver", "dem", "--results", "{tmp}/results",
       "--out", "{tmp}/results/rep")
DRUM_TEXT = (LIB / "drum.toml").read_text()
MIXER_TEXT = (LIB / "mixer.toml").read_text()


def drum(*sets, cmd="show", spec="drum:small"):
    """``show`` (or ``run``) of the drum with ``--set`` overrides."""
    extra = ["--solver", "dem", "--results", "{tmp}/results", "-q"] if cmd == "run" else []
    return args(cmd, spec, *[x for s in sets for x in ("--set", s)], *extra)


def file_of(text: str, edit, name: str, variant: str = "", cmd: str = "show"):
    """A library file's text, edited, as ``name`` in the test's folder; shown (or run)."""
    def build(tmp):
        p = tmp / name
        p.write_text(edit(text))
        extra = ["--solver", "dem", "--results", str(tmp / "results"), "-q"] if cmd == "run" else []
        return [cmd, f"{p}{variant}", *extra]
    return build


def motion(how: str, kind="rotation") -> str:
    return SMALL_DRUM.format(motion=kind, how=how)


TABLE = [
    # ------------------------------------------------------------ item 7: --seeds
    Bad("report-seeds-1e9", args(*REP, "--seeds", "1000000000"), ("--seeds", "'1000000000'", "[1, 100]", "MAX_SEEDS")),
    Bad("report-seeds-1e6", args(*REP, "--seeds", "1000000"), ("--seeds", "'1000000'", "[1, 100]")),
    Bad("report-seeds-101", args(*REP, "--seeds", "101"), ("--seeds", "'101'", "[1, 100]")),
    Bad("report-seeds-results-too-large", args(*REP, "--seeds", "40", "--set", "output.snapshot_interval_s=0.01",
                                               "--set", "numerics.dem.max_memory_GB=0.5"),
        ("chute_40.toml", "granbench report --seeds 40", "the 40 results to analyse", "above the limit 0.5 GB",
         "numerics.dem.max_memory_GB = 0.5")),
    Bad("report-jobs-1e5", args(*REP, "-j", "100000"), ("-j/--jobs", "'100000'", "[1, 256]")),
    # ------------------------------------------------------------ item 7: lattices, counted before they are built
    Bad("lattice-10x7.5x10m-3mm-show", args("show", "drum", *BIG_LATTICE),
        ("drum.toml", "preparation.lattice_hi_m", "[5.0, 7.5, 5.0]", "39,256,077,627 grains", "at most 2,000,000")),
    Bad("lattice-10x7.5x10m-3mm-run", args("run", "drum", *BIG_LATTICE, "--solver", "dem", "--results",
                                           "{tmp}/results", "-q"),
        ("preparation.lattice_hi_m", "39,256,077,627 grains", "at most 2,000,000")),
    Bad("lattice-in-a-file", file_of(DRUM_TEXT, lambda t: _edit("lattice_hi_m = [0.055, 0.0448, 0.055]",
                                                                 "lattice_hi_m = [0.45, 0.9, 0.45]")(
        _edit("lattice_lo_m = [-0.055, 0.0002, -0.055]", "lattice_lo_m = [-0.45, 0.0, -0.45]")(
            _edit("domain_lo_m = [-0.1, -0.01, -0.1]", "domain_lo_m = [-0.5, -0.1, -0.5]")(
                _edit("domain_hi_m = [0.1, 0.055, 0.1]", "domain_hi_m = [0.5, 1.0, 0.5]")(t)))).replace(
        "radius_m = 0.08 ", "radius_m = 0.49 ").replace("length_m = 0.045 ", "length_m = 0.95 "), "bigdrum.toml"),
        ("bigdrum.toml", "preparation.lattice_hi_m", "[0.45, 0.9, 0.45]", "at a centre spacing of 0.006 m",
         "at most 2,000,000")),
    Bad("lattice-zero-gap-tiny-grains", drum("material.d50_m=2e-4", "material.d_min_m=2e-4", "material.d_max_m=2e-4",
                                             "preparation.lattice_gap_m=0.0"),
        ("preparation.lattice_hi_m", "material.d50_m = 0.0002", "at most 2,000,000")),
    # ------------------------------------------------------------ item 7: calibration domains
    Bad("calibrate-depth-1e9", args(*CAL, "--depth-d50", "1e9"), ("--depth-d50", "'1e9'", "at most 1000 d50")),
    Bad("calibrate-width-1e9", args(*CAL, "--width-d50", "1e9"), ("--width-d50", "'1e9'", "at most 1000 d50")),
    Bad("calibrate-length-1e9", args(*CAL, "--length-d50", "1e9"), ("--length-d50", "'1e9'", "at most 1000 d50")),
    Bad("calibrate-cell-too-many-grains", args(*CAL, "--depth-d50", "1000", "--width-d50", "1000"),
        ("chute_40.toml", "--depth-d50 1000", "--width-d50 1000", "grains; at most 2,000,000")),
    Bad("calibrate-length-1", args(*CAL, "--length-d50", "1"),
        ("chute_40.toml", "--length-d50 1 is too short", "3 neighbour cells", "at least 4.8 d50")),
    Bad("calibrate-width-half", args(*CAL, "--width-d50", "0.5"), ("--width-d50 0.5 is too narrow", "d_max")),
    Bad("calibrate-end-time-1e-9", args(*CAL, "--end-time", "1e-9"),
        ("--end-time 1e-09 s is too short", "DEM step 1.25e-05 s")),
    Bad("calibrate-end-time-1e6", args(*CAL, "--end-time", "1e6"), ("--end-time", "'1e6'", "at most 400 s")),
    Bad("calibrate-jobs-1e5", args(*CAL, "-j", "100000"), ("-j/--jobs", "'100000'", "[1, 256]")),
    # ------------------------------------------------------------ item 8: time steps and wall time
    Bad("hertz-E-1e30", args(*RUN, "--set", HERTZ),
        ("chute_40.toml", "contact.youngs_modulus_Pa", "1e+30", "dt = 1.31e-16 s", "3.435e+16 time steps",
         "limit of 1e+08 steps", "numerics.dem.max_steps")),
    Bad("dem-dt-1e-15", args(*RUN, "--set", "numerics.dem.dt_s=1e-15"),
        ("--set numerics.dem.dt_s=1e-15", "key 'numerics.dem.dt_s' = 1e-15", "4.5e+15 time steps",
         "--set numerics.dem.max_steps=")),
    Bad("dem-dt-safety-1e-9", args(*RUN, "--set", "numerics.dem.dt_safety=1e-9"),
        ("key 'numerics.dem.dt_safety' = 1e-09", "dt = 1.25e-13 s", "3.6e+13 time steps")),
    Bad("mpm-dt-1e-12", args(*RUN_MPM, "--set", "numerics.mpm.dt_s=1e-12"),
        ("key 'numerics.mpm.dt_s' = 1e-12", "mpm: 1.5e+12 time steps", "numerics.mpm.max_steps")),
    Bad("mpm-youngs-1e30", args(*RUN_MPM, "--set", "continuum.youngs_modulus_Pa=1e30"),
        ("key 'continuum.youngs_modulus_Pa' = 1e+30", "time steps", "numerics.mpm.max_steps")),
    Bad("dem-stiffness-1e20", args(*RUN, "--set", "contact.kn_N_m=1e20", "--set", "contact.ks_N_m=1e20"),
        ("contact.k", "time steps", "numerics.dem.max_steps")),
    Bad("end-time-5000s", args(*RUN, "--set", "run.end_time_s=5000", "--set", "output.timeseries_interval_s=1",
                               "--set", "output.snapshot_interval_s=10"),
        ("key 'run.end_time_s' = 5000.0", "4.003e+08 time steps")),
    Bad("max-steps-low", args(*RUN, "--set", "numerics.dem.max_steps=1000"),
        ("limit of 1000 steps (numerics.dem.max_steps = 1000)",)),
    Bad("max-hours-low", args(*RUN, "--set", "numerics.dem.max_hours=0.001"),
        ("dem: estimated wall time", "exceeds the limit of 0.001 h (numerics.dem.max_hours = 0.001)",
         "grains: 10 µs + 0.22 µs per grain", "--set numerics.dem.max_hours=")),
    Bad("wall-time-of-fine-grains", args("run", "chute_40", "--solver", "dem", "-q", *TENTH, "--max-memory", "1e6",
                                         "--results", "{tmp}/results"),
        ("estimated wall time", "exceeds the limit of 24 h (the default)", "numerics.dem.max_hours")),
    Bad("mpm-max-hours-low", args(*RUN_MPM, "--set", "numerics.mpm.max_hours=1e-6"),
        ("mpm: estimated wall time", "numerics.mpm.max_hours = 1e-06")),
    Bad("max-steps-zero", args(*RUN, "--set", "numerics.dem.max_steps=0"), ("numerics.dem.max_steps", "must be ≥ 1")),
    Bad("max-hours-negative", args(*RUN, "--set", "numerics.mpm.max_hours=-1"), ("numerics.mpm.max_hours", "> 0")),
    Bad("threads-beyond-numba", args(*RUN, "--set", "numerics.dem.threads=1000"),
        ("key 'numerics.dem.threads' = 1000", "more threads than numba can start here")),
    Bad("threads-beyond-schema", args(*RUN, "--set", "numerics.dem.threads=100000"),
        ("numerics.dem.threads", "must be ≤ 1024")),
    # ------------------------------------------------------------ item 9: motions that cannot run
    Bad("drum-omega-1e6", drum(motion("angular_velocity_rad_s = 1e6")),
        ("drum.toml", "key 'bodies[0].angular_velocity_rad_s' = 1000000.0", "5e+04 m/s", "at most 12 m/s",
         "max_overlap_fraction")),
    Bad("drum-omega-minus-1e300", drum(motion("angular_velocity_rad_s = -1e300")),
        ("bodies[0].angular_velocity_rad_s' = -1e+300", "at most 12 m/s")),
    Bad("drum-omega-just-above", drum(motion("angular_velocity_rad_s = 300.0")),
        ("bodies[0].angular_velocity_rad_s' = 300.0", "15 m/s")),
    Bad("drum-omega-run", drum(motion("angular_velocity_rad_s = 1e6"), cmd="run"),
        ("bodies[0].angular_velocity_rad_s", "at most 12 m/s")),
    Bad("drum-velocity-1e6", drum(motion("velocity_m_s = [1e6, 0.0, 0.0]", kind="translation")),
        ("key 'bodies[0].velocity_m_s' = [1000000.0, 0.0, 0.0]", "1e+06 m/s (|V|)", "at most 12 m/s")),
    Bad("drum-velocity-mpm-limit", drum(motion("velocity_m_s = [0.0, 0.0, 11.0]", kind="translation"),
                                        "numerics.mpm.max_speed_m_s=5.0"),
        ("bodies[0].velocity_m_s", "at most 5 m/s", "numerics.mpm.max_speed_m_s = 5 m/s")),
    Bad("drum-speed-limit", drum(motion("angular_velocity_rad_s = 100.0"), "numerics.dem.max_speed_m_s=2.0"),
        ("bodies[0].angular_velocity_rad_s", "5 m/s", "numerics.dem.max_speed_m_s = 2 m/s")),
    Bad("mixer-blades-1e4", file_of(MIXER_TEXT, _edit("angular_velocity_rad_s = 1.0471975512    # given: 10 rpm",
                                                      "angular_velocity_rad_s = 1.0e4"), "mixer.toml"),
        ("mixer.toml", "bodies[1].angular_velocity_rad_s", "10000.0", "the blade tips")),
    Bad("release-velocity-1e6", args("show", "impact_block:small", "--set", "preparation.initial_velocity_m_s=1e6"),
        ("impact_block.toml", "key 'preparation.initial_velocity_m_s' = 1000000.0", "must not exceed 50 m/s")),
    # ------------------------------------------------------------ other counts and sizes
    Bad("sweep-grid-1e8-points", args("sweep", "chute_40:small", "--grid", "contact.kn_N_m=1:10000:1",
                                      "--grid", "contact.ks_N_m=1:10000:1", "--dry-run"),
        ("100,000,000 points", "at most 10,000", "MAX_SWEEP_POINTS")),
    Bad("sweep-jobs-1e5", args("sweep", "chute_40:small", "--grid", "contact.kn_N_m=3e5,4e5", "-j", "100000"),
        ("-j/--jobs", "'100000'", "[1, 256]")),
    Bad("pressure-bins-1e6", args("show", "chute_40:small", "--set", "output.wall_pressure_bins=1000000"),
        ("output.wall_pressure_bins", "1000000", "must be ≤ 1000")),
    Bad("length-1e300", args("show", "chute_40", "--set", "geometry.chute_length_m=1e300"),
        ("geometry.chute_length_m", "1e+300", "at most 10000 m")),
    Bad("vector-length-1e300", drum("geometry.domain_hi_m=[1e300,0.0,0.0]"),
        ("geometry.domain_hi_m", "at most 10000 m")),
    Bad("grain-1e-120", args("show", "chute_40", "--set", "material.d_min_m=1e-120", "--set", "material.d50_m=1e-120",
                             "--set", "material.d_max_m=1e-120"), ("material.d50_m", "must be ≥ 1e-07")),
    Bad("mpm-cell-1e-320", args("show", "chute_40", "--set", "numerics.mpm.cell_size_m=1e-320"),
        ("numerics.mpm.cell_size_m", "must be ≥ 1e-07")),
    Bad("contact-time-1e300", drum("contact.contact_time_s=1e300"),
        ("drum.toml", "the DEM time step cannot be computed", "far outside any physical range")),
    Bad("mpm-fine-grid-memory", args(*RUN_MPM, "--set", "numerics.mpm.cell_size_m=1e-5"),
        ("mpm: estimated memory", "exceeds the limit")),
    Bad("bench-dem-bed-n-1e9", args("bench", "dem-bed", "--n", "1000000000"), ("--n", "at most 2,000,000")),
    Bad("bench-dem-bed-steps-1e11", args("bench", "dem-bed", "--steps", "100000000000"), ("--steps", "at most 10,000,000")),
    Bad("bench-dem-bed-seconds-1e9", args("bench", "dem-bed", "--seconds", "1e9"), ("--seconds", "at most 3,600")),
    Bad("bench-dem-bed-repeat-1e5", args("bench", "dem-bed", "--repeat", "100000"), ("--repeat", "at most 100")),
    Bad("bench-dem-bed-busy-1e5", args("bench", "dem-bed", "--busy", "100000"), ("--busy", "at most 256")),
    Bad("bench-dem-bed-threads-1e5", args("bench", "dem-bed", "--threads", "100000"), ("--threads", "at most 1,024")),
    Bad("bench-dem-chute-profile-1e11", args("bench", "dem-chute", "--profile", "100000000000"),
        ("--profile", "at most 10,000,000")),
    Bad("bench-mpm-particles-1e9", args("bench", "mpm-collapse", "--particles", "1000000000"),
        ("--particles", "at most 5,000,000")),
    Bad("bench-mpm-warmup-1e9", args("bench", "mpm-collapse", "--warmup", "1000000000"), ("--warmup", "at most")),
]


def test_the_table_is_large_and_ids_are_unique():
    assert len(TABLE) >= 35
    assert len({b.id for b in TABLE}) == len(TABLE)


@pytest.fixture(scope="module", autouse=True)
def _imported():
    """Import what the commands import lazily, so that the time and allocation measured below are the
    command's own (compare's pandas and matplotlib, the runner, the benchmarks' argument parsers)."""
    import granbench.benchmarks.dem_bed  # noqa: F401
    import granbench.compare.baseline  # noqa: F401
    import granbench.compare.calibration  # noqa: F401
    import granbench.compare.metrics  # noqa: F401
    import granbench.compare.report  # noqa: F401
    import granbench.compare.report_bodies  # noqa: F401
    import granbench.cases.runner  # noqa: F401
    import granbench.cli.calibrate  # noqa: F401
    import granbench.cli.report  # noqa: F401
    import granbench.cli.sweep  # noqa: F401


def _files(folder: Path) -> set:
    return {p for p in folder.rglob("*") if p.is_file()}


@pytest.mark.parametrize("bad", TABLE, ids=[b.id for b in TABLE])
def test_bounded_input_is_refused_fast(bad, tmp_path, monkeypatch, capsys):
    use_fake(monkeypatch)
    monkeypatch.chdir(tmp_path)
    argv = bad.build(tmp_path)
    before = _files(tmp_path)
    tracemalloc.start()
    try:
        rc = main(argv)
    except SystemExit as e:       # argparse refusing an option
        rc = e.code
    except Exception as e:        # noqa: BLE001 — a traceback is what this table forbids
        pytest.fail(f"{bad.id}: {argv} raised {type(e).__name__}: {e}")
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    out, err = capsys.readouterr()
    assert rc == 2, f"{bad.id}: exit {rc}\nstdout: {out[-2000:]}\nstderr: {err}"
    assert "Traceback" not in out + err
    assert "error" in err, err
    for needle in bad.needles:
        assert needle in err, f"{bad.id}: {needle!r} not in: {err}"
    assert peak < PEAK_BYTES, f"{bad.id}: {peak / 2 ** 20:.0f} MiB allocated before the refusal"
    assert _files(tmp_path) == before, f"{bad.id}: wrote {sorted(_files(tmp_path) - before)}"


@pytest.mark.parametrize("argv", [
    ["report", "chute_40:small", "--no-run", "--seeds", "1000000000", "--results", "{tmp}/r", "--out", "{tmp}/r/o"],
    ["show", "drum", *BIG_LATTICE],
    ["calibrate", "chute_40", "--depth-d50", "1000", "--width-d50", "1000", "--results", "{tmp}/r", "--out",
     "{tmp}/r/o"],
    ["sweep", "chute_40:small", "--grid", "contact.kn_N_m=1:10000:1", "--grid", "contact.ks_N_m=1:10000:1",
     "--dry-run"],
], ids=["seeds-1e9", "lattice-39e9", "calibrate-16e6-grains", "sweep-1e8-points"])
def test_refused_under_a_1_GB_address_space_cap(tmp_path, argv):
    """The issue's blow-ups (24 GB for --seeds 1e9, 11.5 GB for the lattice) in a subprocess that
    may not map more than 1 GB: the refusal (exit 2, the message) comes first."""
    def cap():
        resource.setrlimit(resource.RLIMIT_AS, (2 ** 30, 2 ** 30))
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    r = subprocess.run([sys.executable, "-m", "granbench.cli", *argv], capture_output=True, text=True, cwd=tmp_path,
                       preexec_fn=cap, timeout=120, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert r.returncode == 2, r.stderr[-3000:]
    assert "Traceback" not in r.stderr and "error" in r.stderr and "MemoryError" not in r.stderr
    assert not _files(tmp_path)


# ------------------------------------------------------------------ item 7: the lattice, counted
def test_lattice_count_is_the_number_of_sites():
    rng = np.random.default_rng(24)
    for i in range(600):
        lo = rng.uniform(-0.1, 0.1, 3)
        d = float(rng.choice([0.001, 0.003, 0.0094])) * rng.uniform(0.5, 1.5)
        size = rng.uniform(0.0, 12 * d, 3) if i % 3 else d * rng.integers(1, 5, 3) + rng.choice([0.0, 1e-13, -1e-13])
        gap = float(rng.choice([0.0, 1e-4, 0.003])) * rng.uniform(0.0, 1.0)
        assert bodies.lattice_count(lo, lo + size, d, gap) == len(bodies.lattice_sites(lo, lo + size, d, gap))
    assert bodies.lattice_count([-5, 0, -5], [5, 7.5, 5], 0.003, 0.0) == 39_256_077_627


def test_bodies_sample_is_counted_never_built(monkeypatch):
    """The grain count, the memory and time estimates of a lattice case never build the lattice."""
    for n in library_names():
        for v in [None, *list_variants(n)]:
            c = load_case(n + (f":{v}" if v else ""))
            if not c.geometry.is_chute:
                assert bodies.sample_count(c) == len(bodies.sample(c).pos), c.label
    c = load_case("drum")

    def refuse(*a, **k):
        raise AssertionError("the lattice was built")
    monkeypatch.setattr(bodies, "lattice_sites", refuse)
    assert derived.dem_grain_count(c) == 3322
    assert derived.memory_estimate(c, "dem")["grains"] == 3322
    assert limits.wall_time_estimate(c, "dem")["seconds"] > 0
    assert limits.sample_error(c) is None


# ------------------------------------------------------------------ item 8: steps and wall time
def test_library_cases_are_within_the_default_limits():
    """Every library case and variant, for each solver it runs: motions allowed, steps and the
    wall-time estimate within the defaults (the largest: chute_40 DEM ≈ 9 min with the settling)."""
    most = 0.0
    for n in library_names():
        for v in [None, *list_variants(n)]:
            c = load_case(n + (f":{v}" if v else ""))
            assert limits.motion_error(c) is None and limits.sample_error(c) is None, c.label
            for s in c.run.solvers:
                assert limits.run_time_error(c, s) is None, (c.label, s, limits.run_time_error(c, s))
                st = limits.steps_estimate(c, s)
                assert 0 < st["total"] < limits.DEFAULT_MAX_STEPS / 50, (c.label, s)
                most = max(most, limits.wall_time_estimate(c, s, st)["seconds"])
    assert most < 3600.0


def test_step_estimates_against_measured_runs():
    """The estimates against runs measured on this machine (benchmarks/README.md): chute_40 DEM
    240 007 steps of the run and 252.6 s with a cached packing (274.5 s with a fresh one, settling
    37 s); chute_40:paper3d MPM 6 527 steps in 112 s; chute_40 MPM 39 s."""
    c = load_case("chute_40")
    st = limits.steps_estimate(c, "dem")
    assert st["run"] == pytest.approx(240_000, rel=1e-3) and st["preparation"] == pytest.approx(240_000, rel=1e-3)
    run_only = limits.wall_time_estimate(c, "dem")["per_step"] * st["run"]
    assert 252.6 / 1.6 < run_only < 252.6 * 1.6
    p3 = load_case("chute_40:paper3d")
    st = limits.steps_estimate(p3, "mpm")
    assert 6527 / 1.6 < st["total"] < 6527 * 1.6
    assert 112 / 1.6 < limits.wall_time_estimate(p3, "mpm", st)["seconds"] < 112 * 1.6
    assert 39 / 1.6 < limits.wall_time_estimate(c, "mpm")["seconds"] < 39 * 1.6


def test_calibration_flows_are_within_the_default_limits():
    from dataclasses import replace

    import tomllib

    from granbench.cli.calibration_cases import FlowGeometry, flow_case_text
    from granbench.cases.loader import build_case
    for geo in (FlowGeometry(), replace(FlowGeometry(), end_time_s=16.0), replace(FlowGeometry(), end_time_s=400.0,
                                                                                 snapshot_interval_s=0.05)):
        raw = tomllib.loads(flow_case_text(load_case("chute_40"), geo))
        raw["geometry"]["inclination_deg"] = 25.0
        flow = build_case(raw, "flow.toml")
        assert limits.run_time_error(flow, "dem") is None, geo


def test_limits_are_outside_every_hash():
    """numerics.<solver>.max_steps / max_hours are execution resources: unset, they are not in the
    canonical JSON (content hash unchanged); set, they leave the solver hash and the key alone."""
    from granbench.cases.runner import Target
    base = load_case("chute_40:small")
    assert "max_steps" not in base.to_json() and "max_hours" not in base.to_json()
    for s in ("dem", "mpm"):
        c = load_case("chute_40:small", [f"numerics.{s}.max_steps=1e12", f"numerics.{s}.max_hours=1e6"])
        assert c.solver_hash(s) == base.solver_hash(s) and c.content_hash != base.content_hash
        t = Target("chute_40:small", s, (f"numerics.{s}.max_steps=1e12",))
        assert t.key == Target("chute_40:small", s).key


def test_a_limit_can_be_raised_deliberately(tmp_path, monkeypatch, capsys):
    use_fake(monkeypatch)
    res = str(tmp_path / "results")
    sets = ["--set", "numerics.dem.dt_s=1e-8"]        # 4.5e8 steps
    assert main([*RUN, *sets, "--results", res]) == 2
    assert "--set numerics.dem.max_steps=4.5e+08" in capsys.readouterr().err
    raised = [*sets, "--set", "numerics.dem.max_steps=4.5e+08"]
    assert main([*RUN, *raised, "--results", res]) == 2            # then the wall time: 4.5e8 × 0.25 ms
    assert "estimated wall time" in capsys.readouterr().err
    assert main([*RUN, *raised, "--set", "numerics.dem.max_hours=100", "--results", res]) == 0


def test_show_prints_the_run_estimate(capsys):
    assert main(["show", "chute_40:small"]) == 0
    out = capsys.readouterr().out
    part = out[out.index("\nrun time"):]
    assert re.search(r"  dem: dt 1\.25e-05 s; 1\.2e\+05 steps of the run \+ 2\.4e\+05 of preparation", part), part
    assert "within the limit 1e+08 (the default; numerics.dem.max_steps)" in part
    assert "within the limit 24 h (the default; numerics.dem.max_hours)" in part
    assert "  mpm: dt " in part
    assert main(["show", "chute_40:small", "--set", HERTZ]) == 0      # show is a diagnostic: it prints, flagged
    part = capsys.readouterr().out.split("\nrun time")[1]
    assert "3.435e+16 steps, ABOVE the limit 1e+08" in part


def test_speed_bound_follows_the_reach_of_each_body():
    c = load_case("mixer")
    blades = c.body("blades")
    r, what = limits._reach(c, blades)
    assert r == pytest.approx(blades.radius_m) and what == "the blade tips"
    d = load_case("drum")
    assert limits._reach(d, d.body("drum"))[0] == pytest.approx(0.08)
    # the slowest bound of a DEM case: the one-step overlap, max_overlap_fraction × d_min / dt
    lim = min(b for b, _ in limits._speed_bounds(d))
    assert lim == pytest.approx(0.2 * 0.003 / 5e-5)


def test_schema_sizes_follow_the_limits():
    """The schema's least grain diameter and cell size and the pressure-bin bound are the ones
    cases.limits states (the schema declares them as literal numbers)."""
    import dataclasses

    from granbench.cases.schema import Material, Output
    from granbench.mpm.descriptor import MpmNumerics
    ge = {f.name: f.metadata.get("ge") for f in dataclasses.fields(Material)}
    assert ge["d50_m"] == ge["d_min_m"] == ge["d_max_m"] == limits.MIN_SIZE_M
    assert {f.name: f.metadata.get("ge") for f in dataclasses.fields(MpmNumerics)}["cell_size_m"] == limits.MIN_SIZE_M
    assert {f.name: f.metadata.get("le") for f in dataclasses.fields(Output)}["wall_pressure_bins"] == 1000
