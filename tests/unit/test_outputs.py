"""The output rule (cases/outputs.py) and issue 24's items on outputs and folders, one test or more
each: 1 (export --csv and the XDMF pair: regular files only, by temporary file and rename, nothing
left on an error), 4 (a symlinked case folder is never followed by run, status or clean), 12 (an
empty results folder is refused everywhere), 13 (export --case honours --results), 16 (leftovers:
the old .incomplete.h5, a killed worker's .partial.h5.tmp, a checkpoint cut short by a full disk;
the interrupt status is documented; a done target on a read-only folder is up to date).

Disk-full and read-only file systems are real ones where this runs as root (a small tmpfs mounted
for the test, unmounted after); elsewhere those tests are skipped and the simulated ones remain.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from granbench.cases import outputs
from granbench.cli.main import main
from granbench.cases.loader import CaseError
from granbench.cases.outputs import OutputError, output_problem, replacing, write_output
from granbench.cases.runner import Target, execute, run_target, run_targets
from granbench.cases.runner.targets import default_results
from tests.fakes.util import case_copy, use_fake


@pytest.fixture(scope="module")
def result_file(tmp_path_factory):
    from granbench.compare.synthetic import write_synthetic
    p, _ = write_synthetic(tmp_path_factory.mktemp("res") / "dem-k.h5", "dem", end_time_s=0.2)
    return p


@contextlib.contextmanager
def tmpfs(path: Path, size: str):
    """A tmpfs of ``size`` mounted at ``path`` (root only; skips the test otherwise)."""
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a small tmpfs needs root")
    path.mkdir(parents=True, exist_ok=True)
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True)
    if p.returncode:
        pytest.skip(f"cannot mount a tmpfs here: {p.stderr.decode().strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def remount_ro(path: Path):
    subprocess.run(["mount", "-o", "remount,ro", str(path)], check=True, capture_output=True)


def listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


# ---------------------------------------------------------------- the rule itself
def test_output_problem_names_each_kind_of_refusal(tmp_path):
    (tmp_path / "d").mkdir()
    os.mkfifo(tmp_path / "f")
    (tmp_path / "real").mkdir()
    (tmp_path / "lnk").symlink_to(tmp_path / "real")
    (tmp_path / "file").write_text("x")
    (tmp_path / "to_file").symlink_to(tmp_path / "file")
    os.link(tmp_path / "file", tmp_path / "hard")
    assert output_problem(tmp_path / "new.csv") is None
    assert output_problem(tmp_path / "file") is None                         # a regular file: replaced
    assert "it is a folder, not a regular file" in output_problem(tmp_path / "d")
    assert "FIFO" in output_problem(tmp_path / "f")
    assert "it is a symbolic link" in output_problem(tmp_path / "to_file")
    assert f"{tmp_path / 'lnk'} is a symbolic link" in output_problem(tmp_path / "lnk" / "x.csv")
    assert f"give the real path {tmp_path / 'real' / 'x.csv'}" in output_problem(tmp_path / "lnk" / "x.csv")
    assert "does not exist" in output_problem(tmp_path / "none" / "x.csv")
    assert "a regular file, not a folder" in output_problem(tmp_path / "file" / "x.csv")
    assert "the input" in output_problem(tmp_path / "file", inputs=(tmp_path / "file",))
    assert "the input" in output_problem(tmp_path / "hard", inputs=(tmp_path / "file",))   # same inode
    assert "empty path" in output_problem("")
    assert outputs.folder_name_problem("") and outputs.folder_name_problem("  ")
    assert outputs.folder_name_problem("res") is None


def test_replacing_renames_a_new_file_over_the_old_one(tmp_path):
    old = tmp_path / "x.csv"
    old.write_text("old\n")
    os.link(old, tmp_path / "other-name")                 # a hard link is never written through
    write_output(old, "new\n")
    assert old.read_text() == "new\n" and (tmp_path / "other-name").read_text() == "old\n"
    assert listing(tmp_path) == ["other-name", "x.csv"]


def test_replacing_leaves_no_temporary_file_on_any_error(tmp_path):
    old = tmp_path / "x.csv"
    old.write_text("old\n")
    with pytest.raises(RuntimeError):
        with replacing(old) as tmp:
            tmp.write_text("half")
            (tmp.parent / "side-file.tmp").write_text("a writer's own temporary file")
            raise RuntimeError("writer failed")
    assert listing(tmp_path) == ["x.csv"] and old.read_text() == "old\n"
    fixed = tmp_path / "y.xdmf"
    with pytest.raises(OSError):
        with replacing(fixed, tmp=tmp_path / "y.xdmf.tmp") as tmp:
            tmp.write_text("half")
            raise OSError(errno.ENOSPC, "No space left on device")
    assert listing(tmp_path) == ["x.csv"]


def test_replacing_checks_again_before_the_rename(tmp_path):
    dest = tmp_path / "x.csv"
    with pytest.raises(OutputError, match="FIFO"):
        with replacing(dest) as tmp:
            tmp.write_text("data")
            os.mkfifo(dest)                                # raced in while the writer wrote
    assert listing(tmp_path) == ["x.csv"] and not dest.is_file()


def test_open_regular_refuses_a_fifo_without_blocking(tmp_path):
    os.mkfifo(tmp_path / "log")
    with pytest.raises(OutputError, match="FIFO"):
        outputs.open_regular(tmp_path / "log")
    with pytest.raises(OutputError, match="FIFO"):          # raced in after the check: O_NONBLOCK, ENXIO
        outputs.open_regular(tmp_path / "log", checked=True)


# ---------------------------------------------------------------- item 1: export
def test_export_csv_replaces_a_regular_file_through_a_rename(tmp_path, result_file, capsys):
    out = tmp_path / "o.csv"
    out.write_text("old\n")
    os.link(out, tmp_path / "keep")
    assert main(["export", str(result_file), "--csv", str(out), "--snapshots", str(tmp_path / "o.npz")]) == 0
    assert out.read_text().startswith("# format: ") and (tmp_path / "keep").read_text() == "old\n"
    assert listing(tmp_path) == ["keep", "o.csv", "o.npz"]


def test_export_that_fails_midway_leaves_the_old_file_and_no_temporary_file(tmp_path, result_file, monkeypatch,
                                                                              capsys):
    import granbench.cases.external as external
    out = tmp_path / "o.csv"
    out.write_text("old\n")

    def full(src, csv_path, snapshots_path=None, **kw):
        Path(csv_path).write_text("# format: 1\n# half")
        Path(str(csv_path) + ".tmp").write_text("its own temporary file")
        raise OSError(errno.ENOSPC, "No space left on device", str(csv_path))
    monkeypatch.setattr(external, "export_csv", full)
    rc = main(["export", str(result_file), "--csv", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err
    assert f"error: --csv {out}: could not write the export: no space left on device (disk full)" in err, err
    assert "[Errno" not in err                                             # item 14: no raw errno text
    assert listing(tmp_path) == ["o.csv"] and out.read_text() == "old\n"


def fill(folder: Path):
    """Fill the file system of ``folder`` (a file 'filler' until ENOSPC)."""
    with open(folder / "filler", "wb", buffering=0) as f:
        with contextlib.suppress(OSError):
            while True:
                f.write(b"\0" * 4096)
                f.flush()


def test_export_on_a_full_and_a_read_only_file_system(tmp_path, result_file, capsys):
    with tmpfs(tmp_path / "small", "64k") as small:
        (small / "o.csv").write_text("old\n")
        fill(small)
        assert main(["export", str(result_file), "--csv", str(small / "o.csv")]) == 2
        assert "no space left on device (disk full)" in capsys.readouterr().err
        assert listing(small) == ["filler", "o.csv"] and (small / "o.csv").read_text() == "old\n"
        (small / "filler").unlink()
        remount_ro(small)
        assert main(["export", str(result_file), "--csv", str(small / "p.csv")]) == 2
        assert "could not write the export: read-only file system" in capsys.readouterr().err
        assert listing(small) == ["o.csv"]


def test_xdmf_pair_is_written_by_the_rule_and_rewritten_cleanly(tmp_path, result_file, capsys):
    r = tmp_path / "r.h5"
    shutil.copyfile(result_file, r)
    assert main(["export", str(r)]) == 0 and main(["export", str(r)]) == 0     # the second replaces both
    assert listing(tmp_path) == ["r.h5", "r.xdmf", "r.xdmf-connectivity.hdf5"]
    (tmp_path / "r.xdmf").unlink()
    (tmp_path / "r.xdmf").symlink_to(tmp_path / "victim")
    assert main(["export", str(r)]) == 2
    assert "symbolic link" in capsys.readouterr().err and not (tmp_path / "victim").exists()


# ---------------------------------------------------------------- item 4: symlinked case folder
def test_symlinked_case_folder_is_never_followed(tmp_path, monkeypatch, capsys):
    use_fake(monkeypatch)
    case, res, elsewhere = case_copy(tmp_path), tmp_path / "res", tmp_path / "elsewhere"
    t = Target(f"{case}:small", "dem", results_dir=res)
    real = run_target(t)                                    # a real result, then moved away and linked
    assert real["status"] == "done"
    shutil.move(str(t.folder), str(elsewhere))
    t.folder.symlink_to(elsewhere)
    other = elsewhere / f"dem-{'0' * 16}.h5"                 # another key's result, for --all-keys
    shutil.copyfile(elsewhere / t.path.name, other)
    before = listing(elsewhere)
    st, why = t.state()
    assert st == "stale" and "refusing symlinked" in why and "chute_40__small" in why
    assert main(["run", f"{case}:small", "--solver", "dem", "-q", "--force", "--results", str(res)]) == 2
    assert "refusing symlinked" in capsys.readouterr().err
    assert main(["clean", f"{case}:small", "--solver", "dem", "--all-keys", "--results", str(res)]) == 2
    assert "nothing removed through it" in capsys.readouterr().err
    assert listing(elsewhere) == before and t.folder.is_symlink()
    assert t.other_results() == [] and t.owned_files() == []


# ---------------------------------------------------------------- item 12: empty results folder
def test_an_empty_results_folder_is_refused_by_the_api_the_environment_and_targets(tmp_path, monkeypatch):
    import granbench
    use_fake(monkeypatch)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(CaseError, match="results = '': an empty folder name is refused"):
        granbench.run("chute_40:small", results="")
    with pytest.raises(CaseError, match="results = '  '"):
        Target("chute_40:small", "dem", results_dir="  ")
    monkeypatch.setenv("GRANBENCH_RESULTS", "")
    with pytest.raises(CaseError, match=r"\$GRANBENCH_RESULTS = ''"):
        default_results()
    with pytest.raises(CaseError, match=r"\$GRANBENCH_RESULTS"):
        granbench.run("chute_40:small")
    assert listing(tmp_path) == []                           # nothing written in the working folder
    monkeypatch.setenv("GRANBENCH_RESULTS", str(tmp_path / "elsewhere"))   # the variable is the default
    assert Path(default_results()).resolve() == (tmp_path / "elsewhere").resolve()
    monkeypatch.delenv("GRANBENCH_RESULTS")
    assert default_results().name == "results"


# ---------------------------------------------------------------- item 13: export --case --results
def test_export_case_reads_the_results_folder_it_is_given(tmp_path, monkeypatch, capsys):
    use_fake(monkeypatch)
    mine = tmp_path / "mine"
    assert main(["run", "chute_40:small", "--solver", "dem", "-q", "--results", str(mine)]) == 0
    capsys.readouterr()
    out = tmp_path / "o.csv"
    who = "A. Researcher, Univ. X — ünïcødé"
    assert main(["export", "--case", "chute_40:small", "--results", str(mine), "--csv", str(out), "--who", who]) == 0
    assert f"from {mine}/chute_40__small/dem-" in capsys.readouterr().out
    lines = out.read_text(encoding="utf-8").splitlines()
    assert f"# who: {who}" in lines and sum(ln.startswith("# case:") for ln in lines) == 1


# ---------------------------------------------------------------- item 16: leftovers, exit status, EROFS
def test_a_completed_rerun_removes_the_old_incomplete_file(tmp_path, monkeypatch):
    use_fake(monkeypatch, mode="crash")
    t = Target(f"{case_copy(tmp_path)}:small", "dem", results_dir=tmp_path / "res")
    rec = run_target(t)
    assert rec["status"] == "failed"
    assert "exit status 1: RuntimeError: fake crash requested" in rec["why"]     # the cause, not only the log
    assert t.path.with_suffix(".incomplete.h5").exists()
    use_fake(monkeypatch)
    assert run_target(t)["status"] == "done"
    assert listing(t.folder) == [t.path.name, t.log_path.name, t.log_path.name + ".1"]


def test_a_timed_out_worker_leaves_no_partial_file(tmp_path, monkeypatch):
    use_fake(monkeypatch, mode="hang")
    t = Target(f"{case_copy(tmp_path)}:small", "dem", results_dir=tmp_path / "res")
    rec = run_target(t, timeout=2.0)
    assert rec["status"] == "failed" and "timed out" in rec["why"]
    assert listing(t.folder) == [t.failure_path.name, t.log_path.name]


def test_tidy_keeps_the_manifest_generation_and_removes_what_a_cut_save_left(tmp_path, monkeypatch):
    use_fake(monkeypatch, step_s=0.02)
    t = Target(f"{case_copy(tmp_path, end_time=1.0)}:small", "dem", results_dir=tmp_path / "res")
    assert run_target(t, timeout=3.0, checkpoint_interval=0.1)["status"] == "failed"
    from granbench.cases.checkpoint import Checkpoints
    m = Checkpoints(t.checkpoint_path, key=t.key).meta()
    assert m is not None
    kept = sorted(p.name for p in t.folder.iterdir())
    g = m["generation"] + 1                                  # a save the disk cut short
    junk = [f"{t.checkpoint_path.name}.{g}.h5.part", f"{t.checkpoint_path.name}.{g}.state.npz",
            f"{t.checkpoint_path.name}.part", f"{t.path.stem}.partial.h5.tmp"]
    for n in junk:
        (t.folder / n).write_bytes(b"half")
    execute.tidy(t.path, t.key, completed=False)
    assert sorted(p.name for p in t.folder.iterdir()) == kept
    assert "checkpoint at t =" in t.state()[1] or t.state()[0] == "failed"


def test_disk_full_during_a_checkpoint_leaves_no_part_files(tmp_path, monkeypatch):
    use_fake(monkeypatch, step_s=0.002)
    with tmpfs(tmp_path / "full", "1200k") as full:
        t = Target(f"{case_copy(tmp_path, end_time=1.5)}:small", "dem", results_dir=full)
        rec = run_target(t, checkpoint_interval=0.2)       # the result and its checkpoint copy outgrow 1.2 MB
        assert rec["status"] == "failed", rec
        assert "No space left on device" in rec["why"] and rec["why"].startswith("the disk is full"), rec["why"]
        assert f"free space in {t.folder} and rerun the same command" in rec["why"] and rec["disk_full"]
        names = listing(t.folder)
        assert not [n for n in names if n.endswith((".part", ".tmp"))], names
        m = __import__("granbench.cases.checkpoint", fromlist=["Checkpoints"]).Checkpoints(t.checkpoint_path, key=t.key).meta()
        ck = [n for n in names if ".ckpt." in n]
        if m is None:
            assert ck == [], names
        else:                                                  # exactly the manifest's generation
            assert sorted(ck) == sorted([m["result_copy"], m["state_file"]]), names


def test_the_interrupt_exit_status_is_documented(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    top = " ".join(capsys.readouterr().out.split())
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    run = " ".join(capsys.readouterr().out.split())
    for text in (top, run):
        assert "130 interrupted (Ctrl-C or SIGTERM" in text, text


def test_a_done_target_on_a_read_only_file_system_is_up_to_date(tmp_path, monkeypatch, capsys):
    use_fake(monkeypatch)
    with tmpfs(tmp_path / "ro", "4m") as ro:
        assert main(["run", "chute_40:small", "--solver", "dem", "-q", "--results", str(ro)]) == 0
        remount_ro(ro)
        capsys.readouterr()
        assert main(["run", "chute_40:small", "--solver", "dem", "--results", str(ro)]) == 0
        out, err = capsys.readouterr()
        assert "up to date" in out and "error" not in err, out + err
        assert main(["run", "chute_40:small", "--solver", "dem", "-q", "--force", "--results", str(ro)]) == 2
        err = capsys.readouterr().err
        assert "read-only file system" in err and "permission denied" not in err, err
        assert main(["clean", "chute_40:small", "--solver", "dem", "--results", str(ro)]) == 1
        err = capsys.readouterr().err
        assert "could not remove" in err and "read-only file system" in err and "Traceback" not in err


def test_status_and_clean_never_block_on_a_fifo_at_a_lock(tmp_path, monkeypatch, capsys):
    use_fake(monkeypatch)
    t = Target("chute_40:small", "dem", results_dir=tmp_path / "res")
    t.folder.mkdir(parents=True)
    os.mkfifo(t.lock_path)
    assert main(["status", "--results", str(t.results_dir), "--state", "stale"]) == 0   # discover() too
    assert "FIFO" in capsys.readouterr().out
    assert main(["clean", "chute_40:small", "--solver", "dem", "--results", str(t.results_dir)]) == 0
    assert t.lock_path.name in capsys.readouterr().out and not os.path.lexists(t.lock_path)
