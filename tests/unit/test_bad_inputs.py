"""Bad input is refused with exit status 2, a message naming what is wrong, and no traceback (issue 12).

One table across the categories: schema values (a broken copy of chute_40.toml, or a
``--set`` override), file-level faults (the case file itself), command-line options
(every numeric option of every command, bench's workloads included) and folders
(``--results`` / ``--out`` that cannot be written). Each entry runs through the CLI in
process (``granbench.cli.main.main``) with the fake solver, so that an entry that were
wrongly accepted would run quickly instead of hanging; afterwards nothing may read as
complete (no result file anywhere under the test's folder).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import pytest

from granbench.cli.main import main
from tests.fakes.util import LIB, use_fake

BASE = (LIB / "chute_40.toml").read_text()


@dataclass(frozen=True)
class Bad:
    id: str
    build: Callable[[Path], list]        # tmp_path → argv
    needles: tuple                        # substrings the error output must contain
    env: tuple = ()                       # (name, value) set for the command


def _edit(old: str, new: str) -> Callable[[str], str]:
    def f(text):
        assert old in text, old
        return text.replace(old, new, 1)
    return f


def _drop_table(name: str, upto: str) -> Callable[[str], str]:
    def f(text):
        i, j = text.index(f"[{name}]"), text.index(f"[{upto}]")
        return text[:i] + text[j:]
    return f


def case(edit, variant=":small", cmd=("run",), extra=()):
    """A broken copy of chute_40.toml, run (or shown, …) through the CLI."""
    def build(tmp):
        p = tmp / "case.toml"
        p.write_text(edit(BASE))
        return [*cmd, f"{p}{variant}", *(["--solver", "dem", "-q"] if cmd == ("run",) else []), *extra]
    return build


def raw(data: bytes | str | None, variant="", name="case.toml"):
    """A case file of these bytes (None: a folder of that name; 'missing': no file at all)."""
    def build(tmp):
        p = tmp / name
        if data is None:
            p.mkdir()
        elif isinstance(data, bytes):
            p.write_bytes(data)
        elif data != "missing":
            p.write_text(data)
        return ["run", f"{p}{variant}", "--solver", "dem", "-q"]
    return build


def args(*argv):
    """Fixed arguments; ``{file}`` is a regular file, ``{tmp}`` the test's folder."""
    def build(tmp):
        f = tmp / "a_file"
        f.write_text("not a folder\n")
        return [a.replace("{file}", str(f)).replace("{tmp}", str(tmp)) for a in argv]
    return build


def read_only_folder(tmp: Path) -> str:
    """A folder nobody can write: chmod 555, or (as root, where permissions do not bind)
    /proc/1, a folder of a virtual file system."""
    d = tmp / "ro"
    d.mkdir()
    d.chmod(0o555)
    return str(d) if not os.access(d, os.W_OK) else "/proc/1"


def with_ro(*argv):
    def build(tmp):
        ro = read_only_folder(tmp)
        return [a.replace("{ro}", ro) for a in argv]
    return build


RUN = ("run", "chute_40:small", "--solver", "dem", "-q")
SWEEP = ("sweep", "chute_40:small", "--grid", "contact.kn_N_m=3e5,4e5", "--solver", "dem", "-q")
REPORT = ("report", "chute_40:small", "--solver", "dem", "-q")

TABLE = [
    # ---------------------------------------------------------------- schema values (case file)
    Bad("negative-stiffness", case(_edit("ks_N_m = 100.0e3", "ks_N_m = -100.0e3")),
        ("case.toml", "contact.ks_N_m", "-100000", "must be > 0")),
    Bad("zero-stiffness", case(_edit("kn_N_m = 400.0e3", "kn_N_m = 0")), ("contact.kn_N_m", "must be > 0")),
    Bad("negative-friction", case(_edit("friction_base = 0.466", "friction_base = -0.1")),
        ("material.friction_base", "-0.1", "≥ 0")),
    Bad("porosity-one", case(_edit("porosity = 0.48", "porosity = 1.0")), ("material.porosity", "must be < 1")),
    Bad("porosity-zero", case(_edit("porosity = 0.48", "porosity = 0")), ("material.porosity", "must be > 0")),
    Bad("sample-outside-chute", case(_edit("gate_x_m = 0.25 ", "gate_x_m = 2.0 "), variant=""),
        ("geometry.gate_x_m", "must fit in the chute")),
    Bad("grain-larger-than-box", case(_edit("d_max_m = 0.0188", "d_max_m = 0.3")),
        ("material.d_max_m", "must fit in the sample box")),
    Bad("dmin-above-dmax", case(_edit("d_min_m = 0.0094", "d_min_m = 0.02")), ("material.d_min_m", "must not exceed")),
    Bad("wall-before-gate", case(_edit("wall_x_m = 1.25", "wall_x_m = 0.2"), variant=""),
        ("geometry.wall_x_m", "downstream of the gate")),
    Bad("inclination-90", case(_edit("inclination_deg = 40.0", "inclination_deg = 90.0")),
        ("geometry.inclination_deg", "must be < 90")),
    Bad("inclination-negative", case(_edit("inclination_deg = 40.0", "inclination_deg = -5.0")),
        ("geometry.inclination_deg", "≥ 0")),
    Bad("damping-ratio-one", case(_edit("damping_ratio = 0.3", "damping_ratio = 1.0")),
        ("contact.damping_ratio", "must be < 1")),
    Bad("poisson-half", case(_edit("poisson_ratio = 0.25", "poisson_ratio = 0.5")),
        ("continuum.poisson_ratio", "must be < 0.5")),
    Bad("negative-cohesion", case(_edit("cohesion_Pa = 0.0", "cohesion_Pa = -1.0")), ("continuum.cohesion_Pa", "≥ 0")),
    Bad("nan-value", case(_edit("kn_N_m = 400.0e3", "kn_N_m = nan")), ("contact.kn_N_m", "finite")),
    Bad("inf-value", case(_edit("end_time_s = 3.0", "end_time_s = inf"), variant=""), ("run.end_time_s", "finite")),
    Bad("unknown-key-suggestion", case(_edit("kn_N_m =", "kn_Nm =")),
        ("contact.kn_Nm", "unknown key", "did you mean 'kn_N_m'")),
    Bad("unknown-table-suggestion", case(_edit("[geometry]", "[geometri]\nx = 1\n[geometry]")),
        ("geometri", "unknown top-level key", "did you mean 'geometry'")),
    Bad("wrong-type-number", case(_edit("kn_N_m = 400.0e3", 'kn_N_m = "stiff"')),
        ("contact.kn_N_m", "stiff", "expected a number")),
    Bad("wrong-type-bool", case(_edit("retaining_wall = true", "retaining_wall = 1")),
        ("geometry.retaining_wall", "expected true or false")),
    Bad("wrong-type-int", case(_edit("seed = 1", "seed = 1.5")), ("run.seed", "expected an integer")),
    Bad("table-is-a-number", case(lambda t: _drop_table("geometry", "material")(t).replace(
        'description =', "geometry = 3\ndescription =", 1), variant=""), ("'geometry' = 3", "expected a table")),
    Bad("missing-required-key", case(_edit("\nporosity = 0.48\n", "\n")), ("material.porosity", "missing required key")),
    Bad("missing-required-table", case(_drop_table("continuum", "preparation")),
        ("missing required table [continuum]",)),
    Bad("wall-keys-required", case(_edit("wall_height_m = 0.40 ", "# "), variant=""),
        ("geometry.wall_height_m", "required when geometry.retaining_wall")),
    Bad("bad-choice", case(_edit('release = "gate"', 'release = "trapdoor"')),
        ("preparation.release", "trapdoor", "must be one of")),
    Bad("velocity-release-needs-velocity", case(_edit('release = "gate"', 'release = "velocity"')),
        ("preparation.initial_velocity_m_s", "required when preparation.release")),
    Bad("variant-unknown-key", case(_edit("run = { end_time_s = 1.5 }", "run = { end_time_s = 1.5, nope = 2 }")),
        ("[variant small]", "run.nope", "unknown key")),
    Bad("bad-value-in-status", case(_edit("porosity = 0.48", "porosity = 1.5"), cmd=("status",)),
        ("material.porosity", "must be < 1")),
    # ---------------------------------------------------------------- schema values (--set overrides)
    Bad("set-negative-stiffness", args(*RUN, "--set", "contact.kn_N_m=-1"),
        ("override --set contact.kn_N_m=-1", "contact.kn_N_m", "must be > 0")),
    Bad("set-unknown-key", args(*RUN, "--set", "geometry.nope=1"), ("geometry.nope", "unknown key")),
    Bad("set-not-a-number", args(*RUN, "--set", "material.porosity=abc"), ("material.porosity", "abc", "expected a number")),
    Bad("set-without-equals", args(*RUN, "--set", "contact.kn_N_m"), ("contact.kn_N_m", "block.key=value")),
    Bad("set-sample-outside-chute", args(*RUN, "--set", "geometry.gate_x_m=2.0"),
        ("geometry.gate_x_m", "must fit in the chute")),
    Bad("sweep-one-bad-point", args(*SWEEP[:3], "contact.kn_N_m=3e5,-1", "--dry-run"),
        ("1 of 2 sweep point(s) are invalid", "contact.kn_N_m=-1", "must be > 0")),
    Bad("sweep-grid-without-values", args("sweep", "chute_40:small", "--grid", "contact.kn_N_m", "--dry-run"),
        ("--grid", "contact.kn_N_m", "expected KEY=v1,v2")),
    Bad("sweep-grid-zero-step", args("sweep", "chute_40:small", "--grid", "contact.kn_N_m=1:0:0", "--dry-run"),
        ("1:0:0", "step must be > 0")),
    Bad("report-bad-override", args(*REPORT, "--no-run", "--set", "contact.kn_N_m=-1", "--out", "{tmp}/rep"),
        ("contact.kn_N_m", "must be > 0")),
    # ---------------------------------------------------------------- file-level faults
    Bad("binary-file", raw(bytes(range(256)) * 4, name="binary.toml"), ("binary.toml", "not a text file")),
    Bad("directory-as-case", raw(None, name="folder.toml"), ("folder.toml", "is a directory")),
    Bad("missing-file", raw("missing", name="nofile.toml"), ("nofile.toml", "no such case file")),
    Bad("empty-file", raw(""), ("case.toml", "'name'")),
    Bad("invalid-toml", raw('name = "x"\ninclination_deg = = 40\n'), ("case.toml", "malformed TOML", "line 2")),
    Bad("variant-not-a-table", raw(BASE.replace("[variants.small]", "[variants]\nbad = 1\n\n[variants.small]"),
                                   variant=":bad"), ("case.toml", "variants.bad", "expected a table")),
    Bad("variant-not-a-table-unselected", raw(BASE.replace("[variants.small]", "[variants]\nbad = 1\n\n[variants.small]")),
        ("case.toml", "variants.bad", "expected a table")),
    Bad("unknown-variant", raw(BASE, variant=":smal"), ("case.toml", "no such variant", "did you mean 'small'")),
    Bad("unknown-library-variant", args(*RUN[:1], "chute_40:nope", "-q"), ("variants.nope", "no such variant")),
    Bad("unknown-library-case", args("run", "chute_41", "-q"), ("chute_41", "did you mean 'chute_40'")),
    Bad("export-not-hdf5", args("export", "{file}"), ("a_file", "not a readable HDF5 file")),
    Bad("export-missing", args("export", "{tmp}/none.h5"), ("none.h5", "no such file")),
    Bad("baseline-missing", args("baseline", "check", "chute_40", "--solver", "dem"),
        ("no baseline for chute_40 / dem", "baseline update")),
    Bad("baseline-empty-reason", args("baseline", "update", "chute_40:small", "--solver", "dem", "--reason", " "),
        ("needs --reason",)),
    # ---------------------------------------------------------------- command-line options
    Bad("run-timeout-nan", args(*RUN, "--timeout", "nan"), ("--timeout", "'nan'", "finite number > 0")),
    Bad("run-timeout-negative", args(*RUN, "--timeout", "-5"), ("--timeout", "'-5'", "> 0")),
    Bad("run-timeout-inf", args(*RUN, "--timeout", "inf"), ("--timeout", "'inf'")),
    Bad("run-timeout-zero", args(*RUN, "--timeout", "0"), ("--timeout", "'0'")),
    Bad("run-jobs-zero", args(*RUN, "-j", "0"), ("-j/--jobs", "'0'", "integer in [1, 256]")),
    Bad("run-jobs-negative", args(*RUN, "-j", "-3"), ("-j/--jobs", "'-3'")),
    Bad("run-jobs-not-integer", args(*RUN, "--jobs", "2.5"), ("-j/--jobs", "'2.5'")),
    Bad("run-checkpoint-negative", args(*RUN, "--checkpoint-interval", "-1"), ("--checkpoint-interval", "'-1'")),
    Bad("run-checkpoint-zero", args(*RUN, "--checkpoint-interval", "0"), ("--checkpoint-interval", "'0'")),
    Bad("run-checkpoint-nan", args(*RUN, "--checkpoint-interval", "NaN"), ("--checkpoint-interval", "'NaN'")),
    Bad("run-max-memory-nan", args(*RUN, "--max-memory", "nan"), ("--max-memory", "'nan'", "finite number > 0")),
    Bad("run-max-memory-negative", args(*RUN, "--max-memory", "-1"), ("--max-memory", "'-1'")),
    Bad("run-bad-solver", args("run", "chute_40:small", "--solver", "fem"), ("--solver", "invalid choice")),
    Bad("sweep-jobs-zero", args(*SWEEP, "-j", "0"), ("-j/--jobs", "'0'")),
    Bad("sweep-timeout-nan", args(*SWEEP, "--timeout", "nan"), ("--timeout", "'nan'")),
    Bad("sweep-checkpoint-negative", args(*SWEEP, "--checkpoint-interval", "-1"), ("--checkpoint-interval", "'-1'")),
    Bad("report-jobs-zero", args(*REPORT, "-j", "0"), ("-j/--jobs", "'0'")),
    Bad("report-cutoff-negative", args(*REPORT, "--cutoff-hz", "-1"), ("--cutoff-hz", "'-1'", "≥ 0")),
    Bad("report-cutoff-nan", args(*REPORT, "--cutoff-hz", "nan"), ("--cutoff-hz", "'nan'")),
    Bad("report-timeout-zero", args(*REPORT, "--timeout", "0"), ("--timeout", "'0'")),
    Bad("baseline-jobs-zero", args("baseline", "check", "chute_40:small", "-j", "0"), ("-j/--jobs", "'0'")),
    Bad("bench-dem-n-zero", args("bench", "dem-bed", "--n", "0"), ("--n", "'0'", "integer ≥ 1")),
    Bad("bench-dem-steps-negative", args("bench", "dem-bed", "--steps", "-2"), ("--steps", "'-2'")),
    Bad("bench-dem-threads-negative", args("bench", "dem-bed", "--threads", "-1"), ("--threads", "'-1'", "≥ 0")),
    Bad("bench-mpm-particles-negative", args("bench", "mpm-collapse", "--particles", "-5"), ("--particles", "'-5'")),
    Bad("bench-mpm-steps-negative", args("bench", "mpm-collapse", "--steps", "-1"), ("--steps", "'-1'")),
    Bad("bench-mpm-warmup-not-integer", args("bench", "mpm-collapse", "--warmup", "x"), ("--warmup", "'x'")),
    # ---------------------------------------------------------------- results / output folders
    Bad("results-in-proc", args(*RUN, "--results", "/proc/granbench_x"),
        ("--results /proc/granbench_x", "cannot create a file in its parent /proc")),
    Bad("results-under-a-file", args(*RUN, "--results", "{file}/results"),
        ("a_file/results", "its parent", "a_file is a file, not a folder")),
    Bad("results-is-a-file", args(*RUN, "--results", "{file}"), ("--results", "a_file", "it is a file")),
    Bad("results-read-only", with_ro(*RUN, "--results", "{ro}"), ("--results", "cannot be used as a folder")),
    Bad("results-read-only-parent", with_ro(*RUN, "--results", "{ro}/sub"), ("--results", "cannot be used as a folder")),
    Bad("results-from-environment", args(*RUN), ("--results /proc/granbench_y",),
        env=(("GRANBENCH_RESULTS", "/proc/granbench_y"),)),
    Bad("status-results-is-a-file", args("status", "chute_40:small", "--results", "{file}"), ("--results", "is a file")),
    Bad("clean-results-under-a-file", args("clean", "chute_40:small", "--results", "{file}/r"), ("--results", "a_file")),
    Bad("sweep-results-under-a-file", args(*SWEEP, "--results", "{file}/r"), ("--results", "a_file")),
    Bad("sweep-out-under-a-file", args(*SWEEP, "--results", "{tmp}/res", "--out", "{file}/o"), ("--out", "a_file")),
    Bad("sweep-out-in-proc", args(*SWEEP, "--results", "{tmp}/res", "--out", "/proc/granbench_z"),
        ("--out /proc/granbench_z",)),
    Bad("report-out-under-a-file", args(*REPORT, "--out", "{file}/rep"), ("--out", "a_file", "is a file")),
    Bad("report-out-read-only", with_ro(*REPORT, "--no-run", "--out", "{ro}"), ("--out", "cannot be used as a folder")),
    Bad("report-results-in-proc", args(*REPORT, "--out", "{tmp}/rep", "--results", "/proc/granbench_x"),
        ("--results /proc/granbench_x",)),
    Bad("baseline-run-results-in-proc", args("baseline", "check", "chute_40:small", "--solver", "dem", "--run",
                                             "--results", "/proc/granbench_x"), ("--results /proc/granbench_x",)),
    Bad("baseline-results-under-a-file", args("baseline", "check", "chute_40:small", "--solver", "dem",
                                              "--results", "{file}/r"), ("--results", "a_file")),
]


def test_the_table_is_large_and_ids_are_unique():
    assert len(TABLE) >= 45
    assert len({b.id for b in TABLE}) == len(TABLE)


@pytest.mark.parametrize("bad", TABLE, ids=[b.id for b in TABLE])
def test_bad_input_exits_2_with_a_message_and_no_traceback(bad, tmp_path, monkeypatch, capsys):
    use_fake(monkeypatch)
    monkeypatch.chdir(tmp_path)
    for k, v in bad.env:
        monkeypatch.setenv(k, v)
    argv = bad.build(tmp_path)
    try:
        rc = main(argv)
    except SystemExit as e:      # argparse refusing an option
        rc = e.code
    except Exception as e:       # noqa: BLE001 — a traceback is what this table forbids
        pytest.fail(f"{bad.id}: {argv} raised {type(e).__name__}: {e}")
    out, err = capsys.readouterr()
    assert rc == 2, f"{bad.id}: exit {rc}\nstdout: {out}\nstderr: {err}"
    assert "Traceback" not in out + err
    assert "error" in err, err
    for needle in bad.needles:
        assert needle in err, f"{bad.id}: {needle!r} not in: {err}"
    complete = [p for p in tmp_path.rglob("*.h5") if p.is_file()]
    assert not complete, f"{bad.id}: a result file exists after a refused input: {complete}"
