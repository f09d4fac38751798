"""Limits of a case (issue 12, items 5, 6, 7, 8, 15, 17): safe names, a memory estimate that
the runner refuses above a limit, bounded output schedules, unreadable case files, bounded
text, and execution resources kept out of the result key.

Every refusal is exit status 2 from the CLI with a message naming the file, the key, the
value and the rule, no traceback, and nothing under the results folder afterwards. Runs that
are meant to start use the fake solver (tests/fakes), so nothing here runs a real solver
except the MPM thread-count check at the end.
"""

from __future__ import annotations

import re
import subprocess
import sys
import tracemalloc
from pathlib import Path

import h5py
import numpy as np
import pytest

from granbench.cases import CaseError, derived, library_names, load_case
from granbench.cli.main import _wrap, main
from granbench.cases.loader import list_variants
from granbench.cases.runner import Target
from granbench.cases.runner.targets import memory_error, memory_limit
from granbench.cases.schema import MAX_DESCRIPTION_CHARS, MAX_SNAPSHOTS, MAX_TIMESERIES_ROWS
from tests.fakes.util import LIB, cli, use_fake

BASE = (LIB / "chute_40.toml").read_text()
# chute_40 with grains 1/68 of their size: 1.57e9 grains (the 1.55e9-grain case)
HUGE = ["material.d_min_m=1.38e-4", "material.d50_m=2.07e-4", "material.d_max_m=2.76e-4"]
TIME_OK = ["numerics.dem.max_steps=1e9", "numerics.dem.max_hours=1e12"]   # its run limits raised (cases.limits)


def _sets(overrides):
    return [a for o in overrides for a in ("--set", o)]


def _refused(capsys, argv, *needles):
    """main(argv) exits 2 with every needle in stderr; returns stderr."""
    rc = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert rc == 2, (rc, err)
    assert err.startswith("error: "), err
    assert "Traceback" not in err
    for n in needles:
        assert n in err, f"{n!r} not in {err!r}"
    return err


def _nothing_written(folder: Path):
    files = [p for p in folder.rglob("*") if p.is_file()] if folder.exists() else []
    assert not files, files


def _case_file(tmp_path, text, name="case.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


# ------------------------------------------------------------------ item 5: names
@pytest.mark.parametrize("name", ["..", ".", "", "a/b", "../up", "a\\b", "x" * 65, "-x", "a b", "é"])
def test_case_name_must_be_safe(capsys, tmp_path, monkeypatch, name):
    use_fake(monkeypatch)
    res = tmp_path / "deep" / "results"
    _refused(capsys, ["run", "chute_40:small", "--set", f"name='{name}'", "--results", res, "-q"],  # TOML literal
             str(LIB / "chute_40.toml"), f"(override --set name='{name}')", f"key 'name' = {name!r}",
             "letters, digits")
    _nothing_written(tmp_path)


def test_case_name_in_the_file_and_in_show(capsys, tmp_path):
    p = _case_file(tmp_path, re.sub(r'^name = ".*"$', 'name = ".."', BASE, count=1, flags=re.M))
    _refused(capsys, ["show", p], str(p), "key 'name' = '..'", "letters, digits")
    _refused(capsys, ["show", f"{p}:small"], str(p), "key 'name' = '..'")


def test_variant_name_must_be_safe(capsys, tmp_path):
    p = _case_file(tmp_path, BASE + '\n[variants."../up"]\nrun = { end_time_s = 1.0 }\n')
    _refused(capsys, ["show", p], str(p), "key 'variants.../up' = '../up'", "letters, digits")
    with pytest.raises(CaseError, match="variants"):
        list_variants(str(p))


def test_stored_case_with_an_unsafe_name_or_variant_is_refused():
    from granbench.cases.loader import case_from_json
    import json
    d = json.loads(load_case("chute_40:small").to_json())
    for k, v in (("name", ".."), ("variant", "../x")):
        bad = dict(d, **{k: v})
        with pytest.raises(CaseError, match=f"key '{k}'"):
            case_from_json(json.dumps(bad), "r.h5")


def test_library_names_are_valid():
    for n in library_names():
        for v in [None, *list_variants(n)]:
            assert load_case(n + (f":{v}" if v else "")).label


# ------------------------------------------------------------------ item 6: memory
def test_huge_case_refused_fast_at_run_time(capsys, tmp_path, monkeypatch):
    use_fake(monkeypatch)
    res = tmp_path / "results"
    tracemalloc.start()   # refused before allocating: 1.6e9 grains would need ~100 GB (no timing asserted)
    err = _refused(capsys, ["run", "chute_40", *_sets(HUGE), "--results", res, "-q"],
                   str(LIB / "chute_40.toml"), "--set material.d_min_m=1.38e-4", "dem: estimated memory",
                   "1,574,549,145 grains", "exceeds the limit", "physical memory",
                   "numerics.dem.max_memory_GB", "granbench run --max-memory")
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 500e6, f"{peak / 1e6:.0f} MB allocated before the refusal"   # 67 MB measured
    assert re.search(r"estimated memory [0-9.e+]+ GB", err)
    _nothing_written(tmp_path)


def test_huge_case_refused_in_a_subprocess(tmp_path, monkeypatch):
    """The same refusal in a subprocess: exit 2, no traceback."""
    use_fake(monkeypatch)
    r = cli("run", "chute_40", "--solver", "dem", *_sets(HUGE), "--results", tmp_path / "res", "-q", timeout=60)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and "exceeds the limit" in r.stderr
    _nothing_written(tmp_path)


def test_limit_is_per_solver_and_can_be_raised(capsys, tmp_path, monkeypatch):
    use_fake(monkeypatch)
    res = tmp_path / "results"
    # the grain count does not enter the MPM model: the MPM target of the same case runs
    assert main(["run", "chute_40", *_sets(HUGE), "--solver", "mpm", "--results", str(res), "-q"]) == 0
    capsys.readouterr()
    # --max-memory raises the limit (the fake solver then runs it; its 2.7e8 steps need the step and
    # wall-time limits raised too, cases.limits)
    assert main(["run", "chute_40", *_sets(HUGE + TIME_OK), "--solver", "dem", "--max-memory", "1e6",
                 "--results", str(res), "-q"]) == 0
    # so does the numerics key, which is not part of the key: the target is already done
    sets = [*HUGE, *TIME_OK, "numerics.dem.max_memory_GB=1e6"]
    t = Target("chute_40", "dem", tuple(sets), results_dir=res)
    assert t.state()[0] == "done"
    assert t.key == Target("chute_40", "dem", tuple(HUGE), results_dir=res).key
    assert main(["run", "chute_40", *_sets(sets), "--solver", "dem", "--results", str(res), "-q"]) == 0


def test_a_low_limit_refuses_a_small_case(capsys, tmp_path, monkeypatch):
    use_fake(monkeypatch)
    _refused(capsys, ["run", "chute_40:small", "--max-memory", "0.1", "--results", tmp_path / "r", "-q"],
             "dem: estimated memory", "exceeds the limit 0.1 GB (--max-memory 0.1)")
    _refused(capsys, ["run", "chute_40:small", "--solver", "mpm", "--set", "numerics.mpm.max_memory_GB=0.1",
                      "--results", tmp_path / "r", "-q"],
             "--set numerics.mpm.max_memory_GB=0.1", "mpm: estimated memory",
             "exceeds the limit 0.1 GB (numerics.mpm.max_memory_GB = 0.1)")
    _nothing_written(tmp_path)


def test_max_memory_option_must_be_positive(capsys):
    with pytest.raises(SystemExit) as e:
        main(["run", "chute_40:small", "--max-memory", "0"])
    assert e.value.code == 2


def test_every_library_case_fits_the_default_limit():
    for n in library_names():
        for v in [None, *list_variants(n)]:
            c = load_case(n + (f":{v}" if v else ""))
            for s in ("dem", "mpm"):
                assert memory_error(c, s) is None, (c.label, s, memory_error(c, s))
                assert derived.memory_estimate(c, s)["total"] < 2e9, (c.label, s)
    limit, how = memory_limit(load_case("chute_40"), "dem")
    assert "physical memory" in how or "cgroup" in how
    assert 0 < limit < 1e15


def test_show_prints_the_estimate_per_solver(capsys):
    assert main(["show", "chute_40", *_sets(HUGE)]) == 0
    out = capsys.readouterr().out
    mem = out[out.index("\nmemory"):]
    assert re.search(r"  dem: [0-9.e+]+ GB \(1,574,549,145 grains", mem), mem
    assert re.search(r"  mpm: [0-9.e+]+ GB \(10,000 points, 48,384 grid nodes", mem), mem
    assert "ABOVE the limit" in mem and "within the limit" in mem
    assert "numerics.dem.max_memory_GB" in mem and "--max-memory" in mem


# ------------------------------------------------------------------ item 7: output schedule
@pytest.mark.parametrize("sets, key, rule", [
    (["output.timeseries_interval_s=1e-12"], "output.timeseries_interval_s' = 1e-12",
     f"at most {MAX_TIMESERIES_ROWS:,} are allowed"),
    (["output.snapshot_interval_s=1e-4"], "output.snapshot_interval_s' = 0.0001",
     f"at most {MAX_SNAPSHOTS:,} are allowed"),
    (["run.end_time_s=0.001", "output.timeseries_interval_s=1e-6", "output.snapshot_interval_s=0.001"],
     "output.timeseries_interval_s' = 1e-06", "must not be shorter than the DEM time step (1.25e-05 s)"),
    (["run.end_time_s=0.01", "output.snapshot_interval_s=2e-6", "output.timeseries_interval_s=0.001"],
     "output.snapshot_interval_s' = 2e-06", "must not be shorter than the DEM time step"),
    (["numerics.mpm.dt_s=1e-4", "run.end_time_s=0.01", "output.timeseries_interval_s=5e-5",
      "output.snapshot_interval_s=0.001"],
     "output.timeseries_interval_s' = 5e-05", "must not be shorter than numerics.mpm.dt_s (0.0001 s)"),
    (["run.end_time_s=0"], "run.end_time_s' = 0.0", "must be > 0"),
    (["run.end_time_s=-1"], "run.end_time_s' = -1.0", "must be > 0"),
])
def test_output_schedule_is_bounded(capsys, tmp_path, monkeypatch, sets, key, rule):
    use_fake(monkeypatch)
    for cmd in (["show", "chute_40"], ["run", "chute_40", "--results", str(tmp_path / "r"), "-q"]):
        _refused(capsys, [*cmd, *_sets(sets)], str(LIB / "chute_40.toml"), "(override --set", key, rule)
    _nothing_written(tmp_path)


def test_output_schedule_in_a_file_is_bounded(capsys, tmp_path):
    p = _case_file(tmp_path, BASE.replace("timeseries_interval_s = 0.005", "timeseries_interval_s = 1e-12", 1))
    _refused(capsys, ["show", p], f"{p}: key 'output.timeseries_interval_s' = 1e-12", "time-series rows")


def test_bounce_interval_below_the_mpm_step_is_fine():
    """MPM cuts its adaptive step to the output times: only an explicit dt_s bounds the interval."""
    c = load_case("bounce")
    assert c.output.timeseries_interval_s < derived.mpm_cfl_dt(
        c.numerics.mpm.cell_size_m, derived.p_wave_speed(derived.constrained_modulus(
            c.continuum.youngs_modulus_Pa, c.continuum.poisson_ratio), c.material.bulk_density_kg_m3), 0.0,
        c.numerics.mpm.cfl)


# ------------------------------------------------------------------ item 8: unreadable case files
@pytest.mark.parametrize("what, make, needles", [
    ("binary", lambda d: (d / "bin.toml").write_bytes(bytes(range(256)) * 4) and d / "bin.toml",
     ("bin.toml", "not a text file: byte 0x80 at offset 128 is not UTF-8")),
    ("directory", lambda d: (d / "folder.toml").mkdir() or d / "folder.toml",
     ("folder.toml", "is a directory, not a case file")),
    ("directory-no-suffix", lambda d: (d / "folder").mkdir() or d / "folder",
     ("folder", "is a directory, not a case file")),
    ("variant-not-a-table", lambda d: _case_file(d, BASE + "\n[variants]\nbroken = 3\n", "v.toml"),
     ("v.toml", "key 'variants.broken' = 3", "expected a table of blocks")),
    ("variants-not-a-table", lambda d: _case_file(d, 'variants = 3\n' + BASE[:BASE.index("[variants.small]")], "w.toml"),
     ("w.toml", "key 'variants' = 3", "expected a table of named variants")),
    ("nested-too-deeply", lambda d: _case_file(d, "x = " + "[" * 5000 + "]" * 5000 + "\n", "deep.toml"),
     ("deep.toml", "nested too deeply")),
])
def test_unreadable_case_files(capsys, tmp_path, monkeypatch, what, make, needles):
    use_fake(monkeypatch)
    src = tmp_path / "src"
    src.mkdir()
    p = make(src)
    res = tmp_path / "results"
    for spec in (str(p), f"{p}:small"):
        _refused(capsys, ["show", spec], *needles)
        _refused(capsys, ["run", spec, "--results", res, "-q"], *needles)
    _nothing_written(res)


def test_unreadable_case_file_in_a_subprocess(tmp_path):
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe\x00name")
    r = cli("show", tmp_path / "bin.toml")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert f"{tmp_path / 'bin.toml'}: not a text file" in r.stderr


# ------------------------------------------------------------------ item 15: bounded text
def test_50_MB_description_refused_fast(tmp_path):
    """Read once, refused with the key and the length, the value shown cut; a few copies of the 50 MB
    text at most: the peak resident memory of the process that reads it stays below 1 GB (248 MiB
    measured, most of it the interpreter and its imports). Measured
    in a child process (its own ru_maxrss: the interpreter, numpy and the copies), not with
    tracemalloc in this one, which made tomllib's parse 16× slower (45 s against 2.8 s)."""
    p = _case_file(tmp_path, re.sub(r'^description = ".*"$', 'description = "' + "x" * 50_000_000 + '"', BASE,
                                    count=1, flags=re.M))
    code = ("import resource, sys\nfrom granbench.cli.main import main\nrc = main(['show', sys.argv[1]])\n"
            "print('RESULT', rc, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)")
    out = subprocess.run([sys.executable, "-c", code, str(p)], capture_output=True, text=True, timeout=600)
    _, rc, rss_kib = out.stdout.strip().splitlines()[-1].split()
    err = out.stderr
    assert int(rc) == 2 and err.startswith("error: ") and "Traceback" not in err, (rc, err)
    for needle in (f"{p}: key 'description' = 'xxx", "(50000000 characters)",
                   f"too long: a string may have at most {MAX_DESCRIPTION_CHARS:,} characters"):
        assert needle in err, f"{needle!r} not in {err!r}"
    assert int(rss_kib) * 1024 < 1e9, f"peak RSS {int(rss_kib) / 1024:.0f} MiB"
    assert len(err) < 500  # the value is shown cut


@pytest.mark.parametrize("sets, needle", [
    ([f'citation="{"c" * 2001}"'], "key 'reference.citation'"),
    ([f'measured="{"m" * 2001}"'], "key 'reference.measured'"),
    ([f'reconstructed=["{"r" * 2001}"]'], "key 'reference.reconstructed'"),
    (["reconstructed=[" + ", ".join(['"a"'] * 101) + "]"], "a list of 101 items; at most 100"),
    ([f'description="{"d" * (MAX_DESCRIPTION_CHARS + 1)}"'], "key 'description'"),
])
def test_string_keys_are_bounded(capsys, sets, needle):
    sets = [s if s.startswith("description") else f"reference.{s}" for s in sets]
    _refused(capsys, ["show", "chute_40", *_sets(sets)], str(LIB / "chute_40.toml"), needle)


def test_longest_allowed_description_shows(capsys):
    d = ("granular " * 2000)[:MAX_DESCRIPTION_CHARS]
    assert main(["show", "chute_40", "--set", f'description="{d}"']) == 0
    out = capsys.readouterr().out
    lines = out.split("\n")
    body = lines[1:next(i for i, ln in enumerate(lines) if ln.startswith("  overrides:"))]
    assert len(body) > 50 and all(len(ln) <= 100 for ln in body)
    assert " ".join(ln.strip() for ln in body) == d.strip()


def test_wrap_keeps_the_text_and_cuts_long_words_into_line_pieces():
    """No timing here (a test asserts no timings): the wrap is linear by construction (each piece of a
    long word is sliced once); a 2-million-character word must come back as whole 98-character
    pieces and its rest, in order."""
    for text in ("x" * 2_000_000, "ab " * 700_000, "a  b\n\tc " * 100_000):
        w = _wrap(text, 100, "  ")
        lines = w.split("\n")
        assert all(len(ln) <= 100 and ln.startswith("  ") for ln in lines)
        assert "".join(w.split()) == "".join(text.split())
    assert _wrap("one two three", 9, "  ") == "  one two\n  three"
    word = "".join(chr(97 + i % 26) for i in range(1000))
    pieces = _wrap("head " + word + " tail", 12, "  ").split("\n")
    assert pieces[0] == "  head" and pieces[-1] == "  tail"       # 10 + 1 + 4 > 10: tail on its own line
    assert [p.strip() for p in pieces[1:-1]] == [word[i:i + 10] for i in range(0, 1000, 10)]
    assert _wrap("head " + word[:15] + " t", 12, "  ") == "  head\n  abcdefghij\n  klmno t"
    assert _wrap("x" * 20, 12, "  ") == "  xxxxxxxxxx\n  xxxxxxxxxx"      # an exact multiple: no empty piece
    assert _wrap("", 100) == ""


# ------------------------------------------------------------------ item 17: the key
@pytest.mark.parametrize("solver", ["dem", "mpm"])
def test_execution_resources_are_not_in_the_key(tmp_path, solver):
    base = Target("chute_40:small", solver, (), results_dir=tmp_path)
    for ov in ([f"numerics.{solver}.threads=1"], [f"numerics.{solver}.threads=7"],
               [f"numerics.{solver}.max_memory_GB=3.5"]):
        t = Target("chute_40:small", solver, tuple(ov), results_dir=tmp_path)
        assert t.key == base.key and t.case_hash == base.case_hash, ov
        assert t.case.content_hash != base.case.content_hash     # the whole case still differs
    # a physics or accuracy key still makes a new target
    assert Target("chute_40:small", solver, ("numerics.dem.dt_safety=0.04" if solver == "dem"
                                             else "numerics.mpm.cfl=0.3",), results_dir=tmp_path).key != base.key


def test_solver_hash_of_library_cases_did_not_move():
    """The stored baselines' solver_case_hash (threads pinned, max_memory_GB dropped)."""
    import json
    for f in sorted((Path(__file__).resolve().parents[1] / "baselines").glob("*.json")):
        b = json.loads(f.read_text())
        if "solver_case_hash" in b and "case" in b and "solver" in b:
            assert load_case(b["case"]).solver_hash(b["solver"]) == b["solver_case_hash"], f.name


def _datasets(path):
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda n, o: out.__setitem__(n, o[()]) if isinstance(o, h5py.Dataset) else None)
    return out


def test_mpm_results_do_not_depend_on_the_thread_count(tmp_path):
    """Why numerics.mpm.threads may leave the key: P2G scatters x-slabs of one colour (which
    thread takes a slab changes no sum), points keep their index order within a slab (stable
    counting sort) and the wall sums run in node order in a serial pass, so no sum depends on
    the thread count (also seen on chute_40:small, 1 vs 3 threads, 1.5 s: every dataset equal)."""
    from granbench.cases.runner import run_target
    sets = ("run.end_time_s=0.1", "output.snapshot_interval_s=0.05")
    paths = []
    for th in (1, 2):
        t = Target("impact_block:small", "mpm", (*sets, f"numerics.mpm.threads={th}"), results_dir=tmp_path / f"t{th}")
        assert run_target(t)["status"] == "done"
        with h5py.File(t.path, "r") as f:
            assert int(f.attrs["taichi_threads"]) == th
        paths.append(t.path)
    a, b = _datasets(paths[0]), _datasets(paths[1])
    assert sorted(a) == sorted(b) and len(a) > 20
    for name in a:
        assert np.array_equal(a[name], b[name], equal_nan=True), name


def test_undecodable_override_text_is_refused(capsys):
    """A byte that is not UTF-8 on the command line arrives as a lone surrogate."""
    _refused(capsys, ["show", "chute_40", "--set", "reference.citation=ab\udcffcd"],
             "key 'reference.citation' = 'ab\\udcffcd'", "must be valid UTF-8 text")
    _refused(capsys, ["show", "chute_40", "--set", "run.seed\udcff=1"], "key 'run.seed\\udcff'", "a key is names of letters")
