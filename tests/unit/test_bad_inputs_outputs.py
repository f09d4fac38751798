"""Bad outputs and folders are refused (issue 24 items 1, 4, 12, 13, 14's export half, 16): exit
status 2, a message naming the option, the path and why, no traceback, and nothing written,
removed or changed outside the folders the command may write (the test's own folder is
compared file by file before and after; the repository's top level too).

Every entry goes through the CLI in process (``granbench.cli.main.main``) with the fake solver, like
tests/unit/test_bad_inputs.py, whose helpers (``Bad``, ``args``, ``with_ro``, ``RUN``, …) it uses.
The hostile files are made in the test's folder: FIFOs, sockets, symlinks, folders in the way and,
as root, device nodes made with ``mknod`` (never the system's /dev entries, which a regression run
as root would replace; without root the system's /dev/null, /dev/zero and /dev/full, which a user
cannot replace, stand in).
"""

from __future__ import annotations

import os
import shutil
import socket
import stat
from dataclasses import dataclass
from pathlib import Path

import pytest

from granbench.cli.main import main
from tests.fakes.util import ROOT, use_fake
from tests.unit.test_bad_inputs import RUN, SWEEP, Bad, args, read_only_folder

REPORT_NO_RUN = ("report", "chute_40:small", "--solver", "dem", "-q", "--no-run")


@dataclass(frozen=True)
class Out(Bad):
    """A Bad entry whose command may write only under ``allowed`` (folders relative to the test's
    folder); ``setup(tmp)`` makes the hostile files before the command runs."""
    setup: object = None
    allowed: tuple = ()
    rc: int = 2


# ---------------------------------------------------------------- hostile files
def device(tmp: Path, name: str, major: int, minor: int) -> Path:
    """A character device node ``tmp/name`` (root: mknod; otherwise the system's own, which a
    user cannot replace): 1,3 null, 1,5 zero, 1,7 full."""
    p = tmp / name
    if os.geteuid() == 0:
        os.mknod(p, 0o666 | stat.S_IFCHR, os.makedev(major, minor))
        return p
    return Path({3: "/dev/null", 5: "/dev/zero", 7: "/dev/full"}[minor])


def fifo(tmp: Path, name: str) -> Path:
    p = tmp / name
    os.mkfifo(p)
    return p


def sock(tmp: Path, name: str) -> Path:
    """A Unix socket ``tmp/name`` (bound by a relative name: a socket path is limited to 108 bytes)."""
    p = tmp / name
    here = os.getcwd()
    s = socket.socket(socket.AF_UNIX)
    try:
        os.chdir(tmp)
        s.bind(name)
    finally:
        os.chdir(here)
        s.close()
    return p


def link(tmp: Path, name: str, to: Path) -> Path:
    p = tmp / name
    p.symlink_to(to)
    return p


RESULT = None   # a small result file, made once (module fixture below)


def ex(*argv, setup=None):
    """Arguments with placeholders: ``{res}`` a fresh copy of a result file (tmp/in/res.h5),
    ``{tmp}`` the test's folder, ``{X}`` the path ``setup(tmp)`` returned under key X."""
    def build(tmp):
        (tmp / "in").mkdir(exist_ok=True)
        res = tmp / "in" / "res.h5"
        if not res.exists():
            shutil.copyfile(RESULT, res)
        made = setup(tmp) if setup else {}
        out = []
        for a in argv:
            a = a.replace("{res}", str(res)).replace("{tmp}", str(tmp))
            for k, v in made.items():
                a = a.replace("{" + k + "}", str(v))
            out.append(a)
        return out
    return build


def _target_stem(tmp: Path) -> str:
    from granbench.cases.runner import Target
    return Target("chute_40:small", "dem", results_dir=tmp / "res").path.stem


def in_case_folder(maker):
    """setup: the case folder tmp/res/chute_40__small with ``maker(folder, stem)`` in it."""
    def setup(tmp):
        d = tmp / "res" / "chute_40__small"
        d.mkdir(parents=True)
        maker(d, _target_stem(tmp))
        return {}
    return setup


def symlinked_case_folder(tmp):
    (tmp / "elsewhere").mkdir()
    (tmp / "elsewhere" / "precious.txt").write_text("keep me\n")
    (tmp / "res").mkdir()
    link(tmp / "res", "chute_40__small", tmp / "elsewhere")
    return {}


def symlinked_case_folder_with_results(tmp):
    """A symlinked case folder that holds a result of this target and of another key (clean
    --all-keys must remove neither)."""
    symlinked_case_folder(tmp)
    stem = _target_stem(tmp)
    for n in (f"{stem}.h5", f"{stem}.log", "dem-0123456789abcdef.h5"):
        shutil.copyfile(RESULT, tmp / "elsewhere" / n)
    return {}


def symlinked_root(tmp):
    (tmp / "real").mkdir()
    link(tmp, "res", tmp / "real")
    return {}


def symlinked_parent_of_root(tmp):
    (tmp / "real").mkdir()
    link(tmp, "lnk", tmp / "real")
    return {}


S = "{res}"
OUT_CSV = ("export", S, "--csv")
E = ("an empty folder name is refused",)
TABLE = [
    # ---------------------------------------------------------------- item 1: export --csv PATH
    Out("csv-onto-full-device", ex(*OUT_CSV, "{d}", setup=lambda t: {"d": device(t, "full", 1, 7)}),
        ("--csv", "full", "character device", "not a regular file")),
    Out("csv-onto-null-device", ex(*OUT_CSV, "{d}", setup=lambda t: {"d": device(t, "null", 1, 3)}),
        ("--csv", "null", "character device")),
    Out("csv-onto-zero-device", ex(*OUT_CSV, "{d}", setup=lambda t: {"d": device(t, "zero", 1, 5)}),
        ("--csv", "zero", "character device")),
    Out("csv-onto-fifo", ex(*OUT_CSV, "{f}", setup=lambda t: {"f": fifo(t, "pipe.csv")}),
        ("--csv", "pipe.csv", "FIFO", "not a regular file")),
    Out("csv-onto-socket", ex(*OUT_CSV, "{s}", setup=lambda t: {"s": sock(t, "s.csv")}),
        ("--csv", "s.csv", "a socket")),
    Out("csv-onto-directory", ex(*OUT_CSV, "{tmp}/in"), ("--csv", "/in", "it is a folder")),
    Out("csv-onto-the-input", ex(*OUT_CSV, S), ("--csv", "res.h5", "the input", "itself")),
    Out("csv-onto-a-hard-link-of-the-input",
        ex(*OUT_CSV, "{tmp}/in/hard.csv", setup=lambda t: (os.link(t / "in" / "res.h5", t / "in" / "hard.csv"), {})[1]),
        ("--csv", "hard.csv", "the input", "itself")),
    Out("csv-missing-folder", ex(*OUT_CSV, "{tmp}/no/such/x.csv"),
        ("--csv", "no/such/x.csv", "its folder", "does not exist", "nothing is created silently")),
    Out("csv-folder-is-a-file", ex(*OUT_CSV, "{tmp}/in/res.h5/x.csv"),
        ("--csv", "res.h5/x.csv", "a regular file, not a folder")),
    Out("csv-symlink-to-a-file",
        ex(*OUT_CSV, "{l}", setup=lambda t: {"l": link(t, "l.csv", (t / "in" / "res.h5"))}),
        ("--csv", "l.csv", "is a symbolic link", "never written through a symlink")),
    Out("csv-dangling-symlink", ex(*OUT_CSV, "{l}", setup=lambda t: {"l": link(t, "d.csv", t / "nowhere.csv")}),
        ("--csv", "d.csv", "symbolic link")),
    Out("csv-symlinked-folder",
        ex(*OUT_CSV, "{l}/x.csv", setup=lambda t: ((t / "real").mkdir(), {"l": link(t, "lnk", t / "real")})[1]),
        ("--csv", "lnk/x.csv", "lnk is a symbolic link", "give the real path")),
    Out("csv-symlinked-grandparent",
        ex(*OUT_CSV, "{l}/sub/x.csv",
           setup=lambda t: ((t / "real" / "sub").mkdir(parents=True), {"l": link(t, "lnk", t / "real")})[1]),
        ("--csv", "lnk/sub/x.csv", "lnk is a symbolic link")),
    Out("csv-empty-path", ex(*OUT_CSV, ""), ("--csv ''", "an empty path")),
    Out("csv-dot", ex(*OUT_CSV, "."), ("--csv", "it is a folder")),
    Out("csv-trailing-slash", ex(*OUT_CSV, "{tmp}/new/"), ("--csv", "new/", "ends with a slash")),
    Out("csv-through-dotdot-after-a-symlink",
        ex(*OUT_CSV, "{l}/../x.csv", setup=lambda t: ((t / "real").mkdir(), {"l": link(t, "lnk", t / "real")})[1]),
        ("--csv", "lnk is a symbolic link")),
    Out("csv-read-only-folder", ex(*OUT_CSV, "{ro}/x.csv", setup=lambda t: {"ro": read_only_folder(t)}),
        ("--csv", "x.csv", "could not write the export")),
    Out("snapshots-onto-device", ex(*OUT_CSV, "{tmp}/o.csv", "--snapshots", "{d}",
                                    setup=lambda t: {"d": _npz_device(t)}),
        ("--snapshots", "character device")),
    Out("snapshots-onto-fifo", ex(*OUT_CSV, "{tmp}/o.csv", "--snapshots", "{f}", setup=lambda t: {"f": fifo(t, "p.npz")}),
        ("--snapshots", "p.npz", "FIFO")),
    Out("snapshots-onto-directory", ex(*OUT_CSV, "{tmp}/o.csv", "--snapshots", "{tmp}/d.npz",
                                       setup=lambda t: ((t / "d.npz").mkdir(), {})[1]),
        ("--snapshots", "d.npz", "it is a folder")),
    Out("snapshots-onto-the-input",
        ex("export", "{tmp}/in/r.npz", "--csv", "{tmp}/o.csv", "--snapshots", "{tmp}/in/r.npz",
           setup=lambda t: (shutil.copyfile(RESULT, t / "in" / "r.npz"), {})[1]),
        ("--snapshots", "r.npz", "the input", "itself")),
    Out("snapshots-same-as-csv", ex(*OUT_CSV, "{tmp}/o.npz", "--snapshots", "{tmp}/o.npz"),
        ("--snapshots", "o.npz", "the same file as --csv")),
    Out("snapshots-not-npz", ex(*OUT_CSV, "{tmp}/o.csv", "--snapshots", "{tmp}/o.dat"), ("--snapshots", "o.dat", ".npz")),
    Out("snapshots-symlinked-folder",
        ex(*OUT_CSV, "{tmp}/o.csv", "--snapshots", "{l}/s.npz",
           setup=lambda t: ((t / "real").mkdir(), {"l": link(t, "lnk", t / "real")})[1]),
        ("--snapshots", "lnk is a symbolic link")),
    Out("snapshots-missing-folder", ex(*OUT_CSV, "{tmp}/o.csv", "--snapshots", "{tmp}/none/s.npz"),
        ("--snapshots", "none/s.npz", "does not exist")),
    # ---------------------------------------------------------------- item 14 (export half): inputs
    Out("export-input-fifo", ex("export", "{f}", setup=lambda t: {"f": fifo(t, "in.h5")}), ("in.h5", "FIFO", "not a result file")),
    Out("export-csv-input-fifo", ex("export", "{f}", "--csv", "{tmp}/o.csv", setup=lambda t: {"f": fifo(t, "in.h5")}),
        ("in.h5", "FIFO", "not a result file")),
    Out("export-input-null-device", ex("export", "{d}", setup=lambda t: {"d": device(t, "null", 1, 3)}),
        ("null", "character device", "not a result file")),
    Out("export-csv-input-zero-device", ex("export", "{d}", "--csv", "{tmp}/o.csv",
                                           setup=lambda t: {"d": device(t, "zero", 1, 5)}),
        ("zero", "character device", "not a result file")),
    Out("export-input-directory", ex("export", "{tmp}/in"), ("/in", "it is a folder", "not a result file")),
    Out("export-input-missing", ex("export", "{tmp}/none.h5"), ("none.h5", "no such file")),
    Out("export-input-socket", ex("export", "{s}", setup=lambda t: {"s": sock(t, "s.h5")}), ("s.h5", "socket")),
    # ---------------------------------------------------------------- item 1: the XDMF pair
    Out("xdmf-fifo-in-the-way", ex("export", S, setup=lambda t: {"f": fifo(t / "in", "res.xdmf")}),
        ("res.xdmf", "FIFO", "refusing to replace it")),
    Out("xdmf-sidecar-device-in-the-way", ex("export", S, setup=lambda t: {"d": _sidecar_device(t)}),
        ("character device",)),
    Out("xdmf-symlink-in-the-way", ex("export", S, setup=lambda t: {"l": link(t / "in", "res.xdmf", t / "victim")}),
        ("res.xdmf", "symbolic link")),
    Out("xdmf-sidecar-symlink",
        ex("export", S, setup=lambda t: {"l": link(t / "in", "res.xdmf-connectivity.hdf5", t / "victim")}),
        ("res.xdmf-connectivity.hdf5", "symbolic link")),
    Out("xdmf-sidecar-directory",
        ex("export", S, setup=lambda t: ((t / "in" / "res.xdmf-connectivity.hdf5").mkdir(), {})[1]),
        ("res.xdmf-connectivity.hdf5", "it is a folder")),
    Out("xdmf-would-be-the-input", ex("export", "{tmp}/in/r.xdmf",
                                      setup=lambda t: (shutil.copyfile(RESULT, t / "in" / "r.xdmf"), {})[1]),
        ("r.xdmf", "the input", "itself")),
    Out("xdmf-input-in-a-symlinked-folder",
        ex("export", "{l}/res.h5", setup=lambda t: {"l": link(t, "lnk", t / "in")}),
        ("lnk is a symbolic link",)),
    Out("xdmf-read-only-folder", ex("export", "{ro}/res.h5", setup=lambda t: {"ro": _ro_with_result(t)}),
        ("res.h5", "could not write its XDMF")),
    # ---------------------------------------------------------------- item 13: --who, --results
    Out("who-newline", ex(*OUT_CSV, "{tmp}/o.csv", "--who", "me\n# case: evil"),
        ("--who", "control character", "'\\n'")),
    Out("who-carriage-return", ex(*OUT_CSV, "{tmp}/o.csv", "--who", "me\rx"), ("--who", "'\\r'")),
    Out("who-escape-sequence", ex(*OUT_CSV, "{tmp}/o.csv", "--who", "me\x1b[2J"), ("--who", "'\\x1b'")),
    Out("who-nul", ex(*OUT_CSV, "{tmp}/o.csv", "--who", "me\x00x"), ("--who", "'\\x00'")),
    Out("who-line-separator", ex(*OUT_CSV, "{tmp}/o.csv", "--who", "me\u2028# case: evil"), ("--who", "\\u2028")),
    Out("who-next-line", ex(*OUT_CSV, "{tmp}/o.csv", "--who", "me\x85x"), ("--who", "\\x85")),
    Out("who-not-utf8", ex(*OUT_CSV, "{tmp}/o.csv", "--who", "me\udc85x"),   # the byte 0x85 of a Latin-1 shell
        ("--who", "\\udc85", "a byte that is not UTF-8 text")),
    Out("who-bidi-override", ex(*OUT_CSV, "{tmp}/o.csv", "--who", "\u202eevil"), ("--who", "\\u202e")),
    Out("who-blank", ex(*OUT_CSV, "{tmp}/o.csv", "--who", "   "), ("--who", "blank")),
    Out("who-too-long", ex(*OUT_CSV, "{tmp}/o.csv", "--who", "x" * 5000), ("--who", "5000 characters", "at most 2000")),
    Out("who-without-csv", ex("export", S, "--who", "me"), ("go with --csv",)),
    Out("export-case-honours-results", ex("export", "--case", "chute_40:small", "--results", "{tmp}/other",
                                          "--csv", "{tmp}/o.csv"),
        ("other/chute_40__small/dem-", "run it first")),
    Out("export-case-hint-makes-this-target", ex("export", "--case", "chute_40:small", "--set",
                                                 "geometry.inclination_deg=35", "--results", "{tmp}/other",
                                                 "--csv", "{tmp}/o.csv"),   # the hint once dropped both
        ("run it first: granbench run chute_40:small --solver dem --set geometry.inclination_deg=35 --results ",
         "/other\n")),
    Out("export-case-results-symlinked", ex("export", "--case", "chute_40:small", "--results", "{tmp}/res",
                                            "--csv", "{tmp}/o.csv", setup=symlinked_root),
        ("--results", "res is a symbolic link")),
    Out("export-results-without-case", ex(*OUT_CSV, "{tmp}/o.csv", "--results", "{tmp}/res"), ("go with --case",)),
    Out("export-results-without-csv", ex("export", S, "--results", "{tmp}/res"), ("go with --csv",)),
    Out("export-results-empty", ex("export", "--case", "chute_40:small", "--csv", "{tmp}/o.csv", "--results", ""), E),
    # ---------------------------------------------------------------- item 12: an empty results folder
    Out("run-results-empty", args(*RUN, "--results", ""), ("--results", *E)),
    Out("run-results-blank", args(*RUN, "--results", "  "), ("--results", *E)),
    Out("status-results-empty", args("status", "chute_40:small", "--results", ""), E),
    Out("clean-results-empty", args("clean", "chute_40:small", "--results", ""), E),
    Out("sweep-results-empty", args(*SWEEP, "--results", ""), E),
    Out("sweep-out-empty", args(*SWEEP, "--results", "{tmp}/res", "--out", ""), ("--out", *E)),
    Out("report-results-empty", args(*REPORT_NO_RUN, "--results", ""), E),
    Out("report-out-empty", args(*REPORT_NO_RUN, "--out", ""), ("--out", *E)),
    Out("baseline-results-empty", args("baseline", "check", "chute_40:small", "--results", ""), E),
    Out("import-results-empty", args("import", "{file}", "--name", "x", "--results", ""), E),
    Out("calibrate-results-empty", args("calibrate", "chute_40", "--results", ""), E),
    Out("env-results-empty-run", args(*RUN), ("$GRANBENCH_RESULTS = ''", *E), env=(("GRANBENCH_RESULTS", ""),)),
    Out("env-results-blank-run", args(*RUN), ("$GRANBENCH_RESULTS", *E), env=(("GRANBENCH_RESULTS", " "),)),
    Out("env-results-empty-status", args("status", "chute_40:small"), ("$GRANBENCH_RESULTS", *E),
        env=(("GRANBENCH_RESULTS", ""),)),
    Out("env-results-empty-report", args(*REPORT_NO_RUN, "--out", "{tmp}/rep"), ("$GRANBENCH_RESULTS", *E),
        env=(("GRANBENCH_RESULTS", ""),)),
    Out("env-results-empty-sweep", args(*SWEEP), ("$GRANBENCH_RESULTS", *E), env=(("GRANBENCH_RESULTS", ""),)),
    Out("env-results-empty-export-case", args("export", "--case", "chute_40:small", "--csv", "{tmp}/o.csv"),
        ("$GRANBENCH_RESULTS", *E), env=(("GRANBENCH_RESULTS", ""),)),
    # ---------------------------------------------------------------- item 4: symlinks in a results folder
    Out("run-symlinked-case-folder", ex(*RUN, "--results", "{tmp}/res", setup=symlinked_case_folder),
        ("refusing symlinked", "chute_40__small", "never followed")),
    Out("run-symlinked-results-folder", ex(*RUN, "--results", "{tmp}/res", setup=symlinked_root),
        ("--results", "res is a symbolic link", "give the real path")),
    Out("run-results-under-a-symlink", ex(*RUN, "--results", "{tmp}/lnk/res", setup=symlinked_parent_of_root),
        ("--results", "lnk is a symbolic link")),
    Out("run-symlinked-results-from-env", ex(*RUN, setup=symlinked_root), ("--results", "res is a symbolic link"),
        env=(("GRANBENCH_RESULTS", "res"),)),
    Out("status-symlinked-results-folder", ex("status", "chute_40:small", "--results", "{tmp}/res", setup=symlinked_root),
        ("res is a symbolic link",)),
    Out("clean-symlinked-case-folder", ex("clean", "chute_40:small", "--solver", "dem", "--results", "{tmp}/res",
                                          setup=symlinked_case_folder_with_results),
        ("refusing", "chute_40__small", "nothing removed through it")),
    Out("clean-all-keys-symlinked-case-folder",
        ex("clean", "chute_40:small", "--solver", "dem", "--all-keys", "--results", "{tmp}/res",
           setup=symlinked_case_folder_with_results), ("nothing removed through it",)),
    Out("clean-symlinked-results-folder", ex("clean", "chute_40:small", "--results", "{tmp}/res", setup=symlinked_root),
        ("res is a symbolic link",)),
    Out("sweep-symlinked-results-folder", ex(*SWEEP, "--results", "{tmp}/res", setup=symlinked_root),
        ("--results", "res is a symbolic link")),
    Out("report-symlinked-out-folder", ex(*REPORT_NO_RUN, "--out", "{tmp}/res", setup=symlinked_root),
        ("--out", "res is a symbolic link")),
    Out("run-fifo-at-the-log", ex(*RUN, "--results", "{tmp}/res",
                                  setup=in_case_folder(lambda d, s: os.mkfifo(d / f"{s}.log"))),
        ("refusing", ".log", "FIFO", "regular files")),
    Out("run-socket-at-the-lock", ex(*RUN, "--results", "{tmp}/res",
                                     setup=in_case_folder(lambda d, s: sock(d, f"{s}.lock"))),
        ("refusing", ".lock", "socket")),
    Out("run-device-at-the-failure-record",
        ex(*RUN, "--results", "{tmp}/res", setup=in_case_folder(lambda d, s: device(d, f"{s}.failed.json", 1, 7)
                                                                if os.geteuid() == 0 else os.mkfifo(d / f"{s}.failed.json"))),
        ("refusing", ".failed.json")),
    Out("run-folder-at-the-tmp-file", ex(*RUN, "--results", "{tmp}/res",
                                         setup=in_case_folder(lambda d, s: (d / f"{s}.partial.h5.tmp").mkdir())),
        ("refusing", ".partial.h5.tmp", "a folder, not a regular file")),
    Out("run-case-folder-is-a-file",
        ex(*RUN, "--results", "{tmp}/res",
           setup=lambda t: ((t / "res").mkdir(), (t / "res" / "chute_40__small").write_text("x"), {})[2]),
        ("refusing", "chute_40__small", "a regular file, not a folder")),
    Out("status-fifo-at-the-failure-record", ex("status", "--results", "{tmp}/res", "--state", "stale",
                                                setup=in_case_folder(lambda d, s: os.mkfifo(d / f"{s}.failed.json"))),
        ("stale", ".failed.json", "FIFO"), rc=0),                        # listed, never opened (no hang)
    Out("status-fifo-at-the-lock", ex("status", "--results", "{tmp}/res", "--state", "stale",
                                      setup=in_case_folder(lambda d, s: os.mkfifo(d / f"{s}.lock"))),
        ("stale", ".lock", "FIFO"), rc=0),
    Out("export-case-fifo-at-the-result", ex("export", "--case", "chute_40:small", "--results", "{tmp}/res",
                                             "--csv", "{tmp}/o.csv",
                                             setup=in_case_folder(lambda d, s: os.mkfifo(d / f"{s}.h5"))),
        ("stale", "FIFO", "run it first")),
    Out("csv-folder-is-a-device", ex(*OUT_CSV, "{d}/x.csv", setup=lambda t: {"d": device(t, "null", 1, 3)}),
        ("--csv", "null/x.csv", "character device, not a folder")),
    Out("status-fifo-at-the-log", ex("status", "chute_40:small", "--solver", "dem", "--results", "{tmp}/res",
                                     setup=in_case_folder(lambda d, s: os.mkfifo(d / f"{s}.log"))),
        ("stale", "FIFO"), rc=0),
]


def _npz_device(tmp: Path) -> Path:
    if os.geteuid() == 0:
        return device(tmp, "dev.npz", 1, 7)
    return fifo(tmp, "dev.npz")          # no device without root: the refusal is the same rule


def _sidecar_device(tmp: Path) -> Path:
    p = tmp / "in" / "res.xdmf-connectivity.hdf5"
    if os.geteuid() == 0:
        os.mknod(p, 0o666 | stat.S_IFCHR, os.makedev(1, 7))
    else:
        os.mkfifo(p)
    return p


def _ro_with_result(tmp: Path) -> str:
    ro = tmp / "ro"
    ro.mkdir()
    shutil.copyfile(RESULT, ro / "res.h5")
    ro.chmod(0o555)
    if os.access(ro, os.W_OK):            # root: permissions do not bind; a read-only bind of it instead
        pytest.skip("needs a folder this user cannot write (root: see test_outputs.py's tmpfs tests)")
    return str(ro)


@pytest.fixture(scope="module", autouse=True)
def _result_file(tmp_path_factory):
    from granbench.compare.synthetic import write_synthetic
    global RESULT
    p, _ = write_synthetic(tmp_path_factory.mktemp("res") / "dem-k.h5", "dem", end_time_s=0.2)
    RESULT = p
    yield


def _snapshot(root: Path) -> dict:
    """Every path under ``root`` (symlinks not followed) → (kind, size, mtime_ns)."""
    out = {}
    for dirpath, dirs, files in os.walk(root, followlinks=False):
        for n in dirs + files:
            p = Path(dirpath) / n
            st = os.lstat(p)
            kind = stat.S_IFMT(st.st_mode)
            out[p] = (kind, st.st_size if stat.S_ISREG(st.st_mode) else 0, st.st_mtime_ns)
    return out


def test_the_table_is_large_and_ids_are_unique():
    assert len(TABLE) >= 35
    assert len({b.id for b in TABLE}) == len(TABLE)


@pytest.mark.parametrize("bad", TABLE, ids=[b.id for b in TABLE])
def test_bad_output_is_refused_with_a_message_and_nothing_written(bad, tmp_path, monkeypatch, capsys):
    use_fake(monkeypatch)
    monkeypatch.chdir(tmp_path)
    for k, v in bad.env:
        monkeypatch.setenv(k, v)
    argv = bad.build(tmp_path)
    repo_before = sorted(os.listdir(ROOT))
    before = _snapshot(tmp_path)
    try:
        rc = main(argv)
    except SystemExit as e:      # argparse refusing an option
        rc = e.code
    except Exception as e:       # noqa: BLE001 — a traceback is what this table forbids
        pytest.fail(f"{bad.id}: {argv} raised {type(e).__name__}: {e}")
    finally:
        for p in tmp_path.rglob("*"):   # let pytest remove a read-only folder
            if p.is_dir() and not p.is_symlink():
                p.chmod(0o755)
    out, err = capsys.readouterr()
    assert rc == bad.rc, f"{bad.id}: exit {rc}\nstdout: {out}\nstderr: {err}"
    text = err if bad.rc == 2 else out + err
    assert "Traceback" not in out + err
    if bad.rc == 2:
        assert "error" in err, err
    for needle in bad.needles:
        assert needle in text, f"{bad.id}: {needle!r} not in: {text}"
    after = _snapshot(tmp_path)
    allowed = [tmp_path / a for a in bad.allowed]
    ok = lambda p: any(p == a or a in p.parents for a in allowed)   # noqa: E731
    new = [p for p in after if p not in before and not ok(p)]
    gone = [p for p in before if p not in after and not ok(p)]
    changed = [p for p in before if p in after and before[p][:2] != after[p][:2] and not ok(p)
               and not stat.S_ISDIR(before[p][0])]
    assert not new, f"{bad.id}: written outside the allowed folders: {new}"
    assert not gone, f"{bad.id}: removed: {gone}"
    assert not changed, f"{bad.id}: changed: {changed}"
    assert sorted(os.listdir(ROOT)) == repo_before, f"{bad.id}: the repository's top level changed"
