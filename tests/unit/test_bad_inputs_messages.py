"""Bad input of the import format, the case-file reader, ``--set`` and the Python API is refused
with a message that names what is wrong, and nothing outside the results folder is read or
written (issue 24 items 6, 10, 11, 14, 15).

:data:`TABLE` runs each entry through the CLI in process (``granbench.cli.main.main``,
the fake solver, ``--results`` under the test's folder) and asserts its exit status (2 unless
the entry says otherwise), the named message (file, line/key, value), no traceback, no result
file and no new file outside ``<tmp>/results``. A SIGALRM guard fails an entry that blocks (a FIFO
must never be waited on). The Python API's table and the behaviour tests (what the refusals
protect) are in tests/unit/test_bad_inputs_api.py.
"""

from __future__ import annotations

import os
import signal
import socket
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from granbench.cli.main import main
from tests.fakes.util import LIB, use_fake
from tests.unit.test_bad_inputs import Bad

HEAD = "# case: chute_40:small\n# code: TestCode\n# version: 1.2\n# who: tester\n"
COLS = "time [s],retaining normal [N]\n"
ROWS = "0.0,1.0\n0.01,2.0\n0.02,3.0\n"          # the force history's span: [0, 0.02] s
GOOD = HEAD + COLS + ROWS
BLOCK_S = 20                                   # an entry that takes longer than this is blocked


@dataclass(frozen=True)
class Probe(Bad):
    exit: int = 2
    no_dask: bool = False                      # import of dask.distributed fails (simulated)
    patch: tuple = ()                          # (dotted attribute, value) set for the command


def _res(tmp: Path) -> str:
    return str(tmp / "results")


def imp(text: str | bytes | None = None, *, name="f.csv", files=(), snapshots=None, args=()):
    """``granbench import`` of a force file of ``text`` (None: ``name`` is made by ``files``);
    ``files``: (relative path, maker(path)) made first; ``snapshots``: the --snapshots path."""
    def build(tmp):
        for rel, make in files:
            p = tmp / rel
            p.parent.mkdir(parents=True, exist_ok=True)
            make(p)
        p = tmp / name
        if text is not None:
            p.parent.mkdir(parents=True, exist_ok=True)
            (p.write_bytes if isinstance(text, bytes) else p.write_text)(text)
        extra = ["--snapshots", str(tmp / snapshots)] if snapshots else []
        return ["import", str(p), "--name", "probe", "--results", _res(tmp), *extra,
                *[a.replace("{tmp}", str(tmp)) for a in args]]
    return build


def rows(*cells: str, cols: str = COLS, head: str = HEAD) -> str:
    return head + cols + "".join(c + "\n" for c in cells)


def npz(**arrays):
    """A maker of an NPZ of these arrays (values: arrays, or callables of nothing)."""
    def make(p):
        np.savez(p, **{k: (v() if callable(v) else v) for k, v in arrays.items()})
    return make


def snap(**over):
    """One valid snapshot at t = 0 of two points, with ``over`` replacing arrays (None drops one)."""
    a = {"time_s": np.array([0.0]), "position_m_0": np.zeros((2, 3)), "velocity_m_s_0": np.zeros((2, 3)),
         "mass_kg_0": np.ones(2)}
    a.update(over)
    return npz(**{k: v for k, v in a.items() if v is not None})


def raw_npz(**members):
    """A maker of a zip of raw ``NAME.npy`` members (bytes), or arrays saved as .npy."""
    def make(p):
        import io
        import zipfile
        with zipfile.ZipFile(p, "w") as zf:
            for name, m in members.items():
                if not isinstance(m, bytes):
                    b = io.BytesIO()
                    np.save(b, m)
                    m = b.getvalue()
                zf.writestr(f"{name}.npy", m)
    return make


def lying_header(shape=(10 ** 12,)) -> bytes:
    """An .npy header that claims ``shape`` float64 values, followed by 16 bytes."""
    import io
    b = io.BytesIO()
    np.lib.format.write_array_header_1_0(b, {"descr": "<f8", "fortran_order": False, "shape": shape})
    return b.getvalue() + b"\0" * 16


REQUIRED = {"time_s": np.array([0.0]), "position_m_0": np.zeros((2, 3)), "velocity_m_s_0": np.zeros((2, 3))}


def fifo(p):
    os.mkfifo(p)


def folder(p):
    p.mkdir()


def sock(p):
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(p))
    s.close()


def text_file(text):
    return lambda p: p.write_text(text)


def link_to(target):
    return lambda p: p.symlink_to(target)


def case_file(p):
    p.write_text((LIB / "chute_40.toml").read_text())


def cli(*argv, files=()):
    """Fixed arguments after ``files`` are made; ``{tmp}`` is the test's folder, ``{res}`` its results."""
    def build(tmp):
        for rel, make in files:
            q = tmp / rel
            q.parent.mkdir(parents=True, exist_ok=True)
            make(q)
        return [a.replace("{res}", _res(tmp)).replace("{tmp}", str(tmp)) for a in argv]
    return build


def panel_case(p):
    """drum.toml with a fixed panel under the sample: valid, but the MPM model has no panel contact."""
    t = (LIB / "drum.toml").read_text()
    panel = ('\n[[bodies]]\nname = "shelf"\nkind = "panel"\npoint_m = [-0.02, 0.0, -0.07]\n'
             'edge_u_m = [0.04, 0.0, 0.0]\nedge_v_m = [0.0, 0.045, 0.0]\nfriction = 0.5\nmotion = "fixed"\n\n')
    i = t.index("[material]")
    p.write_text(t[:i] + panel + t[i:])


SHOW = ("show", "chute_40:small")
RUN = ("run", "chute_40:small", "--solver", "dem", "-q", "--results", "{res}")
BIG_CELL = "9" * 200_000

TABLE = [
    # ---------------------------------------------------------------- item 6: the file's case line
    Probe("case-line-climbs-to-passwd", imp(GOOD.replace("chute_40:small", "../../../../../../../etc/passwd")),
          ("f.csv, line 1", "key 'case'", "'../../../../../../../etc/passwd'", "library name")),
    Probe("case-line-absolute-system-file", imp(GOOD.replace("chute_40:small", "/etc/passwd")),
          ("line 1", "key 'case' = '/etc/passwd'", "library name")),
    Probe("case-line-toml-outside-folder", imp(GOOD.replace("chute_40:small", "../out/x.toml"), name="in/f.csv",
                                               files=(("out/x.toml", case_file),)),
          ("in/f.csv, line 1", "'../out/x.toml'", "outside the import file's folder", "--case")),
    Probe("case-line-symlink-out", imp(GOOD.replace("chute_40:small", "evil.toml"),
                                       files=(("evil.toml", link_to("/etc/passwd")),)),
          ("key 'case' = 'evil.toml'", "resolves to /etc/passwd", "outside")),
    Probe("case-line-fifo", imp(GOOD.replace("chute_40:small", "pipe.toml"), files=(("pipe.toml", fifo),)),
          ("key 'case' = 'pipe.toml'", "FIFO", "not a case file")),
    Probe("case-line-directory", imp(GOOD.replace("chute_40:small", "d.toml"), files=(("d.toml", folder),)),
          ("key 'case' = 'd.toml'", "a directory")),
    Probe("case-line-missing-file", imp(GOOD.replace("chute_40:small", "none.toml")),
          ("key 'case' = 'none.toml'", "no such case file", "import file's folder")),
    Probe("case-line-not-in-library", imp(GOOD.replace("chute_40:small", "passwd"), files=(("passwd", case_file),)),
          ("key 'case' = 'passwd'", "not a library case", "library only")),
    Probe("case-line-device", imp(GOOD.replace("chute_40:small", "/dev/zero")), ("'/dev/zero'", "library name")),
    Probe("case-line-empty", imp(GOOD.replace("chute_40:small", "")), ("key 'case'", "missing required")),
    Probe("case-option-fifo", imp(GOOD, files=(("pipe.toml", fifo),), args=("--case", "{tmp}/pipe.toml")),
          ("pipe.toml", "FIFO")),
    # ---------------------------------------------------------------- items 10, 11: lines, cells, values
    Probe("cell-too-long-for-a-line", imp(rows("0.0," + BIG_CELL, "0.01,2", "0.02,3")),
          ("f.csv, line 6", "a line of 200,004 characters", "at most 100,000")),
    Probe("cell-too-long", imp(rows("0.0,1" + "0" * 80, "0.01,2", "0.02,3")),
          ("line 6, column 2", "a cell of 81 characters", "at most 64")),
    Probe("provenance-line-too-long", imp(HEAD + "# notes: " + "x" * 120_000 + "\n" + COLS + ROWS),
          ("line 5", "a line of", "at most 100,000")),
    Probe("nul-in-a-cell", imp(rows("0.0,1\x00", "0.01,2", "0.02,3")), ("line 6, column 2", "not a number")),
    Probe("overflow-to-inf-after-conversion", imp(rows("0.0,1e306", "0.01,2", "0.02,3",
                                                       cols="time [s],retaining normal [kN/m]\n")),
          ("line 6, column 2", "'retaining normal [kN/m]'", "'1e306'", "inf", "after conversion", "channel width")),
    Probe("force-beyond-bound", imp(rows("0.0,1e300", "0.01,2", "0.02,3", cols="time [s],retaining normal [kN]\n")),
          ("line 6, column 2", "'1e300'", "|v| ≤ 1e+15")),
    Probe("channel-width-1e308", imp(HEAD + "# channel_width_m: 1e308\ntime [s],retaining normal [kN/m]\n" + ROWS),
          ("line 5", "key 'channel_width_m' = '1e308'", "[1e-06, 1000] m")),
    Probe("energy-beyond-bound", imp(rows("0.0,1,1e20", "0.01,2,0", "0.02,3,0",
                                          cols="time [s],retaining normal [N],kinetic_energy [J]\n")),
          ("line 6, column 3", "'kinetic_energy [J]'", "'1e20'")),
    Probe("negative-time", imp(rows("-0.01,1", "0.0,2", "0.01,3")),
          ("line 6, column 1", "'time [s]' = '-0.01'", "negative time")),
    Probe("negative-time-ms", imp(rows("-5,1", "0,2", "5,3", cols="time [ms],retaining normal [N]\n")),
          ("line 6, column 1", "'-5'", "negative time")),
    Probe("time-not-monotonic", imp(rows("0.0,1", "0.02,2", "0.01,3")), ("line 8, column 1", "increase strictly")),
    Probe("time-beyond-bound", imp(rows("0.0,1", "1e10,2", "1e20,3")), ("line 8, column 1", "'1e20'", "≤ 1e+15")),
    Probe("sampling-too-uneven", imp(rows("0,1", "1e-9,2", "2e-9,3", "3e-9,3", "1e6,4")),
          ("too uneven", "uniform time base", "at most 4,000,000")),
    Probe("too-many-rows", imp(rows(*(f"{0.01 * i!r},1" for i in range(8)))), ("more than 5 data rows",),
          patch=(("granbench.cases.external_checks.MAX_TIMESERIES_ROWS", 5),)),
    Probe("snapshot-csv-too-many-rows", imp(GOOD, snapshots="s.csv", files=(("s.csv", text_file(
        "snapshot_time [s],x [m],y [m],z [m],vx [m/s],vy [m/s],vz [m/s],mass [kg]\n" + "0,0,0,0,0,0,0,1\n" * 6)),)),
          ("s.csv", "more than 4 data rows"), patch=(("granbench.cases.external_checks.MAX_SNAPSHOT_CSV_ROWS", 4),)),
    Probe("two-rows", imp(rows("0.0,1", "0.01,2")), ("line 5", "2 data row(s)", "at least 3")),
    Probe("no-rows", imp(HEAD + COLS), ("0 data row(s)", "at least 3")),
    Probe("steps-beyond-bound", imp(HEAD + "# steps: 100000000000000000000000\n" + COLS + ROWS),
          ("line 5", "key 'steps'", "≤ 1e+15")),
    Probe("dt-longer-than-the-record", imp(HEAD + "# dt_s: 100\n" + COLS + ROWS),
          ("line 5", "key 'dt_s' = '100'", "span of the force history")),
    Probe("parameters-json-too-deep", imp(HEAD + "# parameters: " + "[" * 5000 + "]" * 5000 + "\n" + COLS + ROWS),
          ("line 5", "key 'parameters'", "nested deeper than 32")),
    Probe("overrides-json-too-deep", imp(HEAD + "# overrides: " + "[" * 40 + "]" * 40 + "\n" + COLS + ROWS),
          ("line 5", "key 'overrides'", "nested deeper than 32")),
    Probe("channel-width-tiny", imp(HEAD + "# channel_width_m: 1e-300\n" + COLS + ROWS),
          ("key 'channel_width_m' = '1e-300'", "[1e-06, 1000] m")),
    Probe("wall-seconds-beyond-bound", imp(HEAD + "# wall_seconds: 1e300\n" + COLS + ROWS),
          ("key 'wall_seconds' = '1e300'", "≤ 1e+10")),
    # ---------------------------------------------------------------- item 14: what the input file is
    Probe("import-a-directory", imp(None, name="adir", files=(("adir", folder),)), ("adir", "is a directory")),
    Probe("import-the-zero-device", cli("import", "/dev/zero", "--name", "z", "--results", "{res}"),
          ("/dev/zero", "is a character device", "not a regular file")),
    Probe("import-a-fifo", imp(None, name="pipe.csv", files=(("pipe.csv", fifo),)), ("pipe.csv", "FIFO")),
    Probe("import-a-socket", imp(None, name="s.csv", files=(("s.csv", sock),)), ("s.csv", "a socket")),
    Probe("import-a-symlink-to-a-device", imp(None, name="z.csv", files=(("z.csv", link_to("/dev/zero")),)),
          ("z.csv", "character device")),
    Probe("import-missing", imp(None, name="none.csv"), ("none.csv", "no such file")),
    # ---------------------------------------------------------------- items 10, 11: snapshots
    Probe("npz-object-mass", imp(GOOD, snapshots="s.npz",
                                 files=(("s.npz", snap(mass_kg_0=np.array([1, "a"], dtype=object))),)),
          ("s.npz", "key 'mass_kg_0'", "object array")),
    Probe("npz-object-time", imp(GOOD, snapshots="s.npz", files=(("s.npz", snap(time_s=np.array([0.0, None]))),)),
          ("key 'time_s'", "object array")),
    Probe("npz-nan-position", imp(GOOD, snapshots="s.npz", files=(("s.npz", snap(
        position_m_0=np.array([[0.0, 0, 0], [np.nan, 0, 0]]))),)), ("key 'position_m_0'", "point 1 is not finite")),
    Probe("npz-inf-velocity", imp(GOOD, snapshots="s.npz", files=(("s.npz", snap(
        velocity_m_s_0=np.array([[0.0, np.inf, 0], [0, 0, 0]]))),)), ("key 'velocity_m_s_0'", "point 0")),
    Probe("npz-time-after-the-series", imp(GOOD, snapshots="s.npz", files=(("s.npz", snap(time_s=np.array([100.0]))),)),
          ("s.npz", "t = 100.0 s", "outside the force history's time span", "f.csv")),
    Probe("npz-time-before-release", imp(GOOD, snapshots="s.npz", files=(("s.npz", snap(time_s=np.array([-1.0]))),)),
          ("t = -1.0 s", "outside")),
    Probe("npz-negative-mass", imp(GOOD, snapshots="s.npz", files=(("s.npz", snap(mass_kg_0=np.array([1.0, -1.0]))),)),
          ("key 'mass_kg_0'", "point 1", "must be > 0")),
    Probe("npz-zero-mass", imp(GOOD, snapshots="s.npz", files=(("s.npz", snap(mass_kg_0=np.zeros(2))),)),
          ("key 'mass_kg_0'", "point 0", "> 0")),
    Probe("npz-negative-volume", imp(GOOD, snapshots="s.npz", files=(("s.npz", snap(volume_m3_0=np.array([1e-6, -1e-6]))),)),
          ("key 'volume_m3_0'", "> 0")),
    Probe("npz-zero-radius", imp(GOOD, snapshots="s.npz", files=(("s.npz", snap(radius_m_0=np.zeros(2))),)),
          ("key 'radius_m_0'", "> 0")),
    Probe("npz-times-not-increasing", imp(GOOD, snapshots="s.npz", files=(("s.npz", snap(
        time_s=np.array([0.01, 0.0]), position_m_1=np.zeros((2, 3)), velocity_m_s_1=np.zeros((2, 3)),
        mass_kg_1=np.ones(2))),)), ("key 'time_s'", "increasing strictly")),
    Probe("npz-position-beyond-bound", imp(GOOD, snapshots="s.npz", files=(("s.npz", snap(
        position_m_0=np.full((2, 3), 1e20))),)), ("key 'position_m_0'", "≤ 1e+15")),
    Probe("npz-id-beyond-int64", imp(GOOD, snapshots="s.npz", files=(("s.npz", snap(id_0=np.array([0.0, 1e300]))),)),
          ("key 'id_0'", "point 1")),
    Probe("npz-complex-mass", imp(GOOD, snapshots="s.npz", files=(("s.npz", snap(mass_kg_0=np.ones(2) * 1j)),)),
          ("key 'mass_kg_0'", "not numeric")),
    Probe("npz-text-mass", imp(GOOD, snapshots="s.npz", files=(("s.npz", snap(mass_kg_0=np.array(["a", "b"]))),)),
          ("key 'mass_kg_0'", "not numeric")),
    Probe("npz-not-a-zip", imp(GOOD, snapshots="s.npz", files=(("s.npz", lambda p: p.write_bytes(b"PK\x03\x04junk")),)),
          ("s.npz", "not a readable NPZ")),
    Probe("npz-expands-too-far", imp(GOOD, snapshots="s.npz", files=(("s.npz", snap(mass_kg_0=np.ones(2))),)),
          ("s.npz", "expand to", "at most 100"), patch=(("granbench.cases.external_checks.MAX_NPZ_EXPANDED_BYTES", 100),)),
    Probe("npz-too-many-snapshots", imp(GOOD, snapshots="s.npz", files=(("s.npz", snap(
        time_s=np.linspace(0, 0.02, 10_001))),)), ("key 'time_s'", "at most 10,000")),
    Probe("npz-header-claims-1e12-values", imp(GOOD, snapshots="s.npz", files=(("s.npz", raw_npz(
        **REQUIRED, mass_kg_0=lying_header())),)), ("key 'mass_kg_0'", "declares shape (1000000000000,)", "holds 16")),
    Probe("npz-structured-dtype", imp(GOOD, snapshots="s.npz", files=(("s.npz", raw_npz(
        **REQUIRED, mass_kg_0=np.zeros(2, dtype=[("a", "<f8")]))),)), ("key 'mass_kg_0'", "structured dtype")),
    Probe("npz-member-not-npy", imp(GOOD, snapshots="s.npz", files=(("s.npz", raw_npz(time_s=b"hello world")),)),
          ("key 'time_s'", "not a readable .npy member")),
    Probe("npz-is-a-fifo", imp(GOOD, snapshots="s.npz", files=(("s.npz", fifo),)), ("s.npz", "FIFO")),
    Probe("npz-is-a-directory", imp(GOOD, snapshots="s.npz", files=(("s.npz", folder),)), ("s.npz", "a directory")),
    Probe("snapshot-csv-negative-mass", imp(GOOD, snapshots="s.csv", files=(("s.csv", text_file(
        "snapshot_time [s],x [m],y [m],z [m],vx [m/s],vy [m/s],vz [m/s],mass [kg]\n0,0,0,0,0,0,0,1\n0,0,0,0,0,0,0,-2\n")),)),
          ("s.csv, line 3, column 8", "'mass [kg]' = '-2'", "must be > 0")),
    Probe("snapshot-csv-time-outside", imp(GOOD, snapshots="s.csv", files=(("s.csv", text_file(
        "snapshot_time [s],x [m],y [m],z [m],vx [m/s],vy [m/s],vz [m/s],mass [kg]\n5,0,0,0,0,0,0,1\n")),)),
          ("s.csv", "t = 5.0 s", "outside the force history's time span")),
    Probe("snapshot-csv-huge-position", imp(GOOD, snapshots="s.csv", files=(("s.csv", text_file(
        "snapshot_time [s],x [m],y [m],z [m],vx [m/s],vy [m/s],vz [m/s],mass [kg]\n0,1e300,0,0,0,0,0,1\n")),)),
          ("s.csv, line 2, column 2", "'1e300'", "≤ 1e+15")),
    # ---------------------------------------------------------------- item 14: case files that are not files
    Probe("show-a-fifo-case", cli("show", "{tmp}/pipe.toml", files=(("pipe.toml", fifo),)),
          ("pipe.toml", "is a FIFO (named pipe), not a case file")),
    Probe("run-a-fifo-case", cli("run", "{tmp}/pipe.toml", "--solver", "dem", "-q", "--results", "{res}",
                                 files=(("pipe.toml", fifo),)), ("pipe.toml", "FIFO")),
    Probe("show-a-fifo-without-suffix", cli("show", "{tmp}/pipe", files=(("pipe", fifo),)), ("pipe", "FIFO")),
    Probe("status-a-fifo-case", cli("status", "{tmp}/pipe.toml", "--results", "{res}", files=(("pipe.toml", fifo),)),
          ("pipe.toml", "FIFO")),
    Probe("show-the-zero-device", cli("show", "/dev/zero"), ("/dev/zero", "is a character device")),
    Probe("show-a-socket-case", cli("show", "{tmp}/s.toml", files=(("s.toml", sock),)), ("s.toml", "is a socket")),
    Probe("show-a-symlink-to-a-fifo", cli("show", "{tmp}/l.toml", files=(("pipe", fifo), ("l.toml", link_to("pipe")))),
          ("FIFO",)),
    # ---------------------------------------------------------------- item 14: --set forms
    Probe("set-empty-key", cli(*SHOW, "--set", "=5"), ("(override --set =5)", "no key before '='")),
    Probe("set-blank-key", cli(*SHOW, "--set", "  =5"), ("(override --set   =5)", "no key before '='")),
    Probe("set-four-parts", cli(*SHOW, "--set", "a.b.c.d=1"), ("(override --set a.b.c.d=1)", "at most 3 parts")),
    Probe("set-list-index", cli(*SHOW, "--set", "bodies[0].radius_m=0.04"),
          ("(override --set bodies[0].radius_m=0.04)", "key 'bodies[0].radius_m'", "whole list")),
    Probe("set-unknown-table", cli(*SHOW, "--set", "a.b=1"), ("(override --set a.b=1)", "key 'a'", "unknown top-level")),
    Probe("set-below-a-key", cli(*SHOW, "--set", "geometry.x.y=1"),
          ("(override --set geometry.x.y=1)", "key 'geometry.x'", "unknown key")),
    Probe("set-into-a-string", cli(*SHOW, "--set", "name.x=1"), ("(override --set name.x=1)", "'name' is not a table")),
    Probe("set-empty-part", cli(*SHOW, "--set", "geometry..x=1"), ("(override --set geometry..x=1)", "letters, digits")),
    Probe("set-space-in-key", cli(*SHOW, "--set", "geo metry.x=1"), ("(override --set geo metry.x=1)",)),
    Probe("set-empty-key-on-run", cli(*RUN, "--set", "=5"), ("(override --set =5)",)),
    Probe("set-empty-key-on-import", imp(GOOD, args=("--set", "=5")), ("(override --set =5)", "no key")),
    # ---------------------------------------------------------------- item 10: refused before a worker starts
    Probe("mpm-run-of-a-panel", cli("run", "{tmp}/p.toml", "--solver", "mpm", "-q", "--results", "{res}",
                                    files=(("p.toml", panel_case),)),
          ("p.toml", "bodies[1] 'shelf'", "bounded-panel", "run.solvers")),
    Probe("both-run-of-a-panel", cli("run", "{tmp}/p.toml", "-q", "--results", "{res}", files=(("p.toml", panel_case),)),
          ("bodies[1] 'shelf'",)),
    Probe("scheduler-without-dask", cli(*RUN, "--scheduler", "tcp://127.0.0.1:1"),
          ("--scheduler tcp://127.0.0.1:1", "dask.distributed", "granbench[dist]"), no_dask=True),
    Probe("sweep-scheduler-without-dask", cli("sweep", "chute_40:small", "--grid", "contact.kn_N_m=3e5,4e5", "--solver",
                                              "dem", "-q", "--results", "{res}", "--scheduler", "tcp://127.0.0.1:1"),
          ("--scheduler", "dask.distributed"), no_dask=True),
    Probe("calibrate-end-time-too-short", cli("calibrate", "chute_40", "--end-time", "1e-9", "--results", "{res}",
                                              "--out", "{res}/cal"), ("--end-time 1e-09", "too short")),
    Probe("calibrate-length-too-short", cli("calibrate", "chute_40", "--length-d50", "1", "--results", "{res}",
                                            "--out", "{res}/cal"), ("--length-d50 1", "too short")),
]


def _tree(root: Path) -> set:
    return {p for p in root.rglob("*")}


class _Blocked(Exception):
    pass


def _alarm(signum, frame):
    raise _Blocked(f"blocked for {BLOCK_S} s")


def test_the_table_is_large_and_ids_are_unique():
    assert len(TABLE) >= 40
    assert len({b.id for b in TABLE}) == len(TABLE)


@pytest.mark.parametrize("bad", TABLE, ids=[b.id for b in TABLE])
def test_bad_input_is_refused_naming_it(bad, tmp_path, monkeypatch, capsys):
    use_fake(monkeypatch)
    monkeypatch.chdir(tmp_path)
    for k, v in bad.env:
        monkeypatch.setenv(k, v)
    for target, value in bad.patch:
        monkeypatch.setattr(target, value)
    if bad.no_dask:
        monkeypatch.setitem(sys.modules, "distributed", None)   # `import distributed` raises ImportError
    argv = bad.build(tmp_path)
    before = _tree(tmp_path)
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(BLOCK_S)
    try:
        rc = main(argv)
    except SystemExit as e:
        rc = e.code
    except _Blocked as e:
        pytest.fail(f"{bad.id}: {argv} {e}")
    except Exception as e:  # noqa: BLE001 — a traceback is what this table forbids
        pytest.fail(f"{bad.id}: {argv} raised {type(e).__name__}: {e}")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    out, err = capsys.readouterr()
    assert rc == bad.exit, f"{bad.id}: exit {rc}\nstdout: {out}\nstderr: {err}"
    assert "Traceback" not in out + err
    assert "error" in err, err
    for needle in bad.needles:
        assert needle in err, f"{bad.id}: {needle!r} not in: {err}"
    assert not [p for p in tmp_path.rglob("*.h5") if p.is_file()], f"{bad.id}: a result file was written"
    outside = [p for p in _tree(tmp_path) - before if not p.is_relative_to(tmp_path / "results")]
    assert not outside, f"{bad.id}: written outside the results folder: {outside}"
