"""Make-style runner: a run target is (case, variant, overrides, solver) → one result file.

The target key hashes what determines the answer: the part of the resolved case
that the solver reads (:meth:`cases.schema.Case.solver_hash`), the solver's
source (every ``.py`` file of its package and of ``cases/``) and the result
schema version. The key is in the file name and in the file (``target_key``
attribute), so a file is up to date exactly when a file with the current key
exists and reads as completed; nothing relies on modification times.

Each run executes in its own worker process (``python -m cases.worker``), so
numba's and Taichi's process state never mix, with an optional timeout. A
lock file (O_EXCL) keeps two runners from writing the same target. A failed
run leaves ``<key>.failed.json`` with its exit status and log tail.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from .loader import load_case
from .results import SCHEMA_VERSION, ResultFormatError, read_result

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_RESULTS = Path(os.environ.get("GRANBENCH_RESULTS", ROOT / "results"))
SOLVERS = ("dem", "mpm")


def source_version(package: str) -> str:
    """SHA-256 (12 hex) of the package's and cases/'s .py sources."""
    h = hashlib.sha256()
    for pkg in sorted({package, "cases"}):
        for p in sorted((ROOT / pkg).rglob("*.py")):
            h.update(p.relative_to(ROOT).as_posix().encode())
            h.update(p.read_bytes())
    return h.hexdigest()[:12]


@dataclass(frozen=True)
class Target:
    """One solver run of one resolved case."""

    spec: str                 # "chute_40:small" or "path/to/case.toml[:variant]"
    solver: str
    overrides: tuple = ()
    results_dir: Path = field(default=DEFAULT_RESULTS)

    @property
    def case(self):
        return load_case(self.spec, self.overrides)

    @property
    def key(self) -> str:
        c = self.case
        h = hashlib.sha256(f"{c.solver_hash(self.solver)}|{source_version(self.solver)}|{SCHEMA_VERSION}".encode())
        return h.hexdigest()[:16]

    @property
    def folder(self) -> Path:
        label = re.sub(r"[^A-Za-z0-9_.-]+", "__", self.case.label)
        return Path(self.results_dir) / label

    @property
    def path(self) -> Path:
        return self.folder / f"{self.solver}-{self.key}.h5"

    @property
    def failure_path(self) -> Path:
        return self.path.with_suffix(".failed.json")

    @property
    def log_path(self) -> Path:
        return self.path.with_suffix(".log")

    @property
    def lock_path(self) -> Path:
        return self.path.with_suffix(".lock")

    @property
    def name(self) -> str:
        ov = f" [{', '.join(self.overrides)}]" if self.overrides else ""
        return f"{self.case.label}{ov} / {self.solver}"

    def state(self) -> tuple[str, str]:
        """('done' | 'stale' | 'missing' | 'failed' | 'running', why)."""
        if self.path.exists():
            try:
                r = read_result(self.path)
                if r.attrs.get("target_key") == self.key:
                    return "done", f"{self.path.name} is complete"
            except ResultFormatError as e:
                return "stale", str(e)
        if self.lock_path.exists():
            return "running", f"locked by {self.lock_path.read_text().strip()}"
        if self.failure_path.exists():
            return "failed", json.loads(self.failure_path.read_text()).get("error", "")
        others = sorted(self.folder.glob(f"{self.solver}-*.h5")) if self.folder.exists() else []
        if others:
            return "stale", f"result(s) for another key ({', '.join(o.name for o in others)}): case or source changed"
        return "missing", "no result yet"


class Lock:
    """Exclusive lock file holding ``pid@host``; a lock of a dead local pid is stale and broken."""

    def __init__(self, path: Path):
        self.path = path

    def __enter__(self):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
                os.write(fd, f"{os.getpid()}@{os.uname().nodename}".encode())
                os.close(fd)
                return self
            except FileExistsError:
                if not self._stale():
                    raise RuntimeError(f"target is being written by another runner ({self.path} exists)")
                self.path.unlink(missing_ok=True)
        raise RuntimeError(f"could not take lock {self.path}")

    def _stale(self) -> bool:
        try:
            pid, host = self.path.read_text().split("@", 1)
            if host != os.uname().nodename:
                return False
            os.kill(int(pid), 0)
            return False
        except ProcessLookupError:
            return True
        except (ValueError, OSError):
            return False

    def __exit__(self, *exc):
        self.path.unlink(missing_ok=True)
        return False


def _tail(path: Path, n: int = 40) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return ""


def run_target(target: Target, *, force: bool = False, timeout: float | None = None,
               on_line=None) -> dict:
    """Run one target in a worker process unless it is up to date.

    Returns a record {target, status: skipped|done|failed, why, path, seconds}.
    ``on_line(target, line)`` receives the worker's output lines (progress).
    """
    state, why = target.state()
    if state == "done" and not force:
        return {"target": target.name, "status": "skipped", "why": why, "path": str(target.path), "seconds": 0.0}
    t0 = time.time()
    with Lock(target.lock_path):
        target.failure_path.unlink(missing_ok=True)
        cmd = [sys.executable, "-u", "-m", "cases.worker", "--case", target.spec, "--solver", target.solver,
               "--out", str(target.path), "--key", target.key]
        for o in target.overrides:
            cmd += ["--set", o]
        env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
        target.folder.mkdir(parents=True, exist_ok=True)
        with open(target.log_path, "w") as log:
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                                    cwd=ROOT)
            timer = None
            timed_out = threading.Event()
            if timeout:
                def _kill():
                    timed_out.set()
                    proc.kill()
                timer = threading.Timer(timeout, _kill)
                timer.start()
            try:
                for line in proc.stdout:
                    log.write(line)
                    log.flush()
                    if on_line:
                        on_line(target, line.rstrip("\n"))
                rc = proc.wait()
            except KeyboardInterrupt:
                proc.kill()
                proc.wait()
                raise
            finally:
                if timer:
                    timer.cancel()
    seconds = time.time() - t0
    if rc == 0 and target.path.exists():
        return {"target": target.name, "status": "done", "why": why, "path": str(target.path), "seconds": seconds}
    error = f"timed out after {timeout} s" if timed_out.is_set() else f"worker exited with status {rc}"
    rec = {"target": target.name, "spec": target.spec, "solver": target.solver, "overrides": list(target.overrides),
           "key": target.key, "status": "failed", "exit_status": rc, "error": error, "seconds": seconds,
           "log": str(target.log_path), "log_tail": _tail(target.log_path)}
    target.failure_path.write_text(json.dumps(rec, indent=2))
    return {"target": target.name, "status": "failed", "why": error, "path": str(target.failure_path),
            "seconds": seconds, "log_tail": rec["log_tail"]}


def run_targets(targets, *, jobs: int = 1, force: bool = False, timeout: float | None = None,
                quiet: bool = False, out=sys.stdout) -> list[dict]:
    """Run targets, ``jobs`` at a time; returns one record per target (order kept)."""
    lock = threading.Lock()

    def say(msg):
        if not quiet:
            with lock:
                print(msg, file=out, flush=True)

    def on_line(t, line):
        if line.startswith("progress "):
            say(f"  {t.name}: {line[len('progress '):]}")
        elif line.strip():
            say(f"  {t.name}| {line}")

    def one(t):
        state, why = t.state()
        if state == "done" and not force:
            say(f"skip {t.name}: up to date ({why})")
        else:
            say(f"run  {t.name}: {state} ({why})")
        rec = run_target(t, force=force, timeout=timeout, on_line=on_line)
        if rec["status"] == "done":
            say(f"done {t.name} in {rec['seconds']:.1f} s → {rec['path']}")
        elif rec["status"] == "failed":
            say(f"FAIL {t.name}: {rec['why']} (record: {rec['path']})")
        return rec

    targets = list(targets)
    if jobs <= 1:
        return [one(t) for t in targets]
    with ThreadPoolExecutor(max_workers=jobs) as ex:
        return list(ex.map(one, targets))
