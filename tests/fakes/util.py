"""Helpers for the runner and sweep tests (fake solver wiring, case copies, result comparison)."""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
LIB = ROOT / "cases" / "library"
FAKE = "tests.fakes.fake_solver"


def use_fake(monkeypatch, dem: str = FAKE, mpm: str = FAKE, **env):
    """Point both solvers at the fake (and set GRANBENCH_FAKE_* switches: mode=, step_s=, …)."""
    monkeypatch.setenv("GRANBENCH_SOLVER_MODULE_DEM", dem)
    monkeypatch.setenv("GRANBENCH_SOLVER_MODULE_MPM", mpm)
    for k in ("MODE", "STEP_S", "DT", "N", "CKPT_STYLE"):
        monkeypatch.delenv(f"GRANBENCH_FAKE_{k}", raising=False)
    for k, v in env.items():
        monkeypatch.setenv(f"GRANBENCH_FAKE_{k.upper()}", str(v))


def case_copy(tmp_path: Path, end_time: float = 0.3, name: str = "c.toml") -> Path:
    """chute_40.toml copied into tmp_path with the small variant's end time set to ``end_time``."""
    text = (LIB / "chute_40.toml").read_text()
    text = text.replace("run = { end_time_s = 1.5 }", f"run = {{ end_time_s = {end_time} }}")
    p = tmp_path / name
    p.write_text(text)
    return p


def edit(path: Path, pattern: str, repl: str):
    text = path.read_text()
    new, n = re.subn(pattern, repl, text, count=1, flags=re.M)
    assert n == 1, f"pattern {pattern!r} not in {path}"
    path.write_text(new)


def copy_fake_package(tmp_path: Path, monkeypatch, pkg: str = "fakecopy") -> Path:
    """A copy of tests/fakes as an importable package ``pkg`` (to edit a solver's source)."""
    dest = tmp_path / "src" / pkg
    shutil.copytree(ROOT / "tests" / "fakes", dest, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.syspath_prepend(str(tmp_path / "src"))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return dest


def cli(*args, env=None, timeout=120, **kw) -> subprocess.CompletedProcess:
    """Run ``python -m granbench.cli ARGS`` in a subprocess (current environment + ``env``)."""
    e = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), **(env or {}))
    return subprocess.run([sys.executable, "-m", "granbench.cli", *map(str, args)], capture_output=True, text=True,
                          env=e, cwd=ROOT, timeout=timeout, **kw)


def popen_cli(*args, env=None) -> subprocess.Popen:
    e = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), **(env or {}))
    # a shell's background job inherits SIGINT ignored, and Python keeps an ignored SIGINT
    # ignored: reset it in the child so the Ctrl-C tests test the CLI, not the caller's shell
    return subprocess.Popen([sys.executable, "-m", "granbench.cli", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=e, cwd=ROOT, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def wait_for(pred, timeout=30.0, every=0.05, what="condition"):
    t0 = time.time()
    while time.time() - t0 < timeout:
        v = pred()
        if v:
            return v
        time.sleep(every)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


VOLATILE = {"start_time", "end_time", "wall_seconds", "git_commit"}


def assert_results_equal(a, b):
    """Two Result objects carry the same data (time series, snapshots, non-volatile attributes)."""
    assert sorted(a.timeseries) == sorted(b.timeseries)
    for k in a.timeseries:
        assert np.array_equal(a.timeseries[k], b.timeseries[k]), f"timeseries {k} differs"
    assert len(a.snapshots) == len(b.snapshots)
    for sa, sb in zip(a.snapshots, b.snapshots):
        assert sa.time_s == sb.time_s
        assert sorted(sa.fields) == sorted(sb.fields)
        for k in sa.fields:
            assert np.array_equal(sa.fields[k], sb.fields[k]), f"snapshot {sa.time_s} field {k} differs"
    for k in set(a.attrs) | set(b.attrs):
        if k not in VOLATILE:
            assert a.attrs.get(k) == b.attrs.get(k), f"attribute {k}: {a.attrs.get(k)!r} != {b.attrs.get(k)!r}"
