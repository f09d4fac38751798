"""Make-style runner: a run target is (case, variant, overrides, solver) → one result file.

Targets and keys
----------------
The target key hashes what determines the answer: the part of the resolved case
that the solver reads (:meth:`cases.schema.Case.solver_hash`: shared physics +
that solver's physics block + its numerics block), the solver's source (every
``.py`` file of its package, and the ``cases/`` modules a run executes: schema,
loader, derived, results, worker — not the orchestration modules in
:data:`ORCHESTRATION`, whose edits cannot change a result) and the result schema
version. So an ``numerics.mpm`` change stales only the mpm target, a physics
change (geometry, material, …) stales both, a ``contact`` change only dem, and
an edit of ``dem/*.py`` only the dem targets.

A target lives in ``results/<case label>[/<overrides>]/<solver>-<key>.h5``. The
key is in the file name and in the file (``target_key`` attribute, stamped by
the worker before the file gets its final name), so a target is up to date
exactly when that file exists and reads as completed; nothing relies on
modification times. A result of the same target for another key makes the
target *stale*; ``state()`` names what changed (case keys, solver source).

Beside the result: ``.log`` (the worker's output), ``.failed.json`` (failure
record: exit status, error, log tail), ``.lock`` (held while a runner writes it),
``.ckpt`` + ``.ckpt.<gen>.h5`` (checkpoint), ``.partial.h5[.tmp]`` (in progress).

Execution
---------
Each run executes in its own worker process (``python -m cases.worker``), so
numba's and Taichi's process state never mix, with an optional timeout; the
worker gets SIGTERM if its runner dies. A lock (``flock`` on the ``.lock`` file,
released by the OS when its holder dies, so a dead runner's lock never blocks)
keeps two runners — local threads, other processes or dask workers — from
writing the same target: the second reports it as ``locked`` and leaves it
alone. ``run_targets(jobs=N)`` runs N at a time; ``run_targets(scheduler=ADDR)``
hands the same task list to a dask.distributed cluster (:mod:`cases.distributed`).
Ctrl-C (or SIGTERM) terminates the workers, keeps finished results and checkpoints, removes
the locks and raises :class:`Interrupted`.

Test seam: ``$GRANBENCH_SOLVER_MODULE_DEM`` / ``_MPM`` make the worker import
another module instead of ``dem.solver`` / ``mpm.solver`` (the tests use
``tests.fakes.fake_solver``); that module's package (or file) is what the key
hashes as "solver source" then.

Checkpoint protocol (for the solver engineers)
----------------------------------------------
The worker inspects ``<solver>.solver.run``. If it accepts ``checkpoint_path``
and ``checkpoint_interval_s`` it is called as::

    run(case, out_path, progress=cb, checkpoint_path=P, checkpoint_interval_s=S, resume=R)

``resume`` (passed if accepted) is True when a usable checkpoint of this very
target key exists (from an interrupted, killed or timed-out earlier run). The
solver provides the FULL state — positions, velocities, spins, contact/spring
history, RNG state (``rng.bit_generator.state``), step counter, time, interval
accumulators (wall impulses since the last row), and the OutputSchedule's
``state()`` — either as a picklable dict or by writing its own file, which is
what ``dem.solver.save_state(system, path, extra)`` and
``mpm.solver.save_state(sim, path, extra)`` already do. Everything else
(interval timing, atomic generations, the copy of the result file so far,
reopening the writer on resume, removal after completion) is done by
:class:`cases.worker.Checkpoints`::

    from cases.worker import Checkpoints
    ck = Checkpoints(checkpoint_path, checkpoint_interval_s) if checkpoint_path else None
    got = ck.resume(out_path) if (ck and resume) else None
    if got:
        state_file, writer = got             # writer reopened on the checkpointed result file
        extra = load_state(sim, state_file)  # your loader; restore the schedule from extra
        schedule.restore(extra["schedule"])
    else:
        writer = ResultWriter(out_path, ...); <write the t = 0 output>
    with writer:
        while not finished:
            <step; write rows / snapshots when due; progress(...)>
            if ck:
                ck.maybe_save(writer, lambda path: save_state(sim, path, extra={
                    "schedule": schedule.state(), ...accumulators...}), sim_t)
        return writer.close(completed=True, steps=n)

``maybe_save(writer, f, t)`` calls ``f`` only when ``checkpoint_interval_s`` of
wall time has passed: ``f(path)`` writes the solver's state file at ``path``
(a name ending in ``.npz``) and ``resume`` then returns that file's Path;
``f()`` returning a dict works too and ``resume`` returns the dict. Call it
where the state is consistent (after that step's outputs). The resumed run
must write a result equal to an uninterrupted one (rows and snapshots after the
checkpoint are discarded and rewritten): tests/unit/test_runner_checkpoint.py
checks this for the fake solver in both styles; a solver test can do the same
by calling its ``run`` twice. A solver whose ``run`` lacks these arguments just
restarts from t = 0 (the worker logs a note).
"""

from __future__ import annotations

import fcntl
import functools
import hashlib
import importlib.util
import json
import os
import re
import subprocess
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path

import h5py

from .loader import load_case
from .results import SCHEMA_VERSION, ResultFormatError, incomplete_path, read_result, tmp_path  # noqa: F401
from .worker import Checkpoints, partial_path, solver_module_name

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_RESULTS = Path(os.environ.get("GRANBENCH_RESULTS", ROOT / "results"))
SOLVERS = ("dem", "mpm")
# cases/ modules that orchestrate runs but never execute inside one: not hashed into keys
ORCHESTRATION = frozenset({"runner.py", "cli.py", "sweep.py", "distributed.py", "progress.py", "baseline.py"})
DEFAULT_CHECKPOINT_INTERVAL_S = float(os.environ.get("GRANBENCH_CHECKPOINT_INTERVAL_S", 300))


def default_results() -> Path:
    """$GRANBENCH_RESULTS at the time of the call, else ./results of the repository."""
    return Path(os.environ.get("GRANBENCH_RESULTS", ROOT / "results"))


# ------------------------------------------------------------------ source version
def _find_module_file(module: str) -> Path | None:
    """The file of ``module`` without importing it (searches the repo, $PYTHONPATH, sys.path)."""
    parts = module.split(".")
    roots = [ROOT, *(Path(p) for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p),
             *(Path(p) for p in sys.path if p)]
    for r in roots:
        base = r.joinpath(*parts)
        for cand in (base.with_suffix(".py"), base / "__init__.py"):
            if cand.is_file():
                return cand
    try:
        spec = importlib.util.find_spec(module)
    except (ImportError, ValueError):
        return None
    return Path(spec.origin) if spec and spec.origin and spec.origin != "built-in" else None


def solver_source_files(solver: str) -> list[Path]:
    """The files whose content is the solver's source version (see the module docstring)."""
    module = solver_module_name(solver)
    if module == f"{solver}.solver":
        files = sorted((ROOT / solver).rglob("*.py"))
    else:
        f = _find_module_file(module)
        if f is None:
            raise ModuleNotFoundError(f"solver module {module!r} (from ${'GRANBENCH_SOLVER_MODULE_' + solver.upper()}) "
                                      "not found")
        pkg = f.parent
        files = sorted(pkg.rglob("*.py")) if (pkg / "__init__.py").exists() else [f]
    files += sorted(p for p in (ROOT / "cases").rglob("*.py") if p.name not in ORCHESTRATION)
    return files


_SRC_CACHE: dict = {}


def _hash_files(files, base: Path) -> str:
    sig = tuple((str(p), *(lambda s: (s.st_mtime_ns, s.st_size))(p.stat())) for p in files)
    hit = _SRC_CACHE.get(sig)
    if hit:
        return hit
    h = hashlib.sha256()
    for p in files:
        try:
            rel = p.relative_to(base).as_posix()
        except ValueError:
            rel = p.name
        h.update(rel.encode())
        h.update(p.read_bytes())
    _SRC_CACHE[sig] = out = h.hexdigest()[:12]
    return out


def source_version(package: str) -> str:
    """SHA-256 (12 hex) of a solver's sources (its package, or its $GRANBENCH_SOLVER_MODULE_* override)
    and the cases/ modules a run executes; for another name, that package's and those modules' sources."""
    if package in SOLVERS:
        files = solver_source_files(package)
    else:
        files = sorted((ROOT / package).rglob("*.py"))
        files += sorted(p for p in (ROOT / "cases").rglob("*.py") if p.name not in ORCHESTRATION)
        files = sorted(set(files))
    return _hash_files(files, ROOT)


# ------------------------------------------------------------------ result attributes
def _read_attrs(path: Path) -> dict | None:
    """Root attributes (+ case_json) of a result file, cheaply; None if unreadable."""
    try:
        with h5py.File(path, "r") as f:
            a = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
            if "provenance" in f:
                cj = f["provenance"].attrs.get("case_json")
                a["_case_json"] = cj.decode() if isinstance(cj, bytes) else cj
            return a
    except (OSError, KeyError):
        return None


_SOLVER_DROPS = {"dem": ("continuum", "numerics.mpm", "description", "reference"),
                 "mpm": ("contact", "numerics.dem", "description", "reference")}


def _flatten(d, prefix=""):
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _case_diff(old_json: str | None, new: dict, solver: str, limit: int = 4) -> list[str]:
    if not old_json:
        return []
    try:
        a, b = _flatten(json.loads(old_json)), _flatten(new)
    except (TypeError, ValueError):
        return []
    drops = _SOLVER_DROPS[solver]
    keys = sorted(k for k in set(a) | set(b) if not any(k == d or k.startswith(d + ".") for d in drops)
                  and a.get(k, "∅") != b.get(k, "∅"))
    out = [f"{k} {a.get(k, '∅')!r}→{b.get(k, '∅')!r}" for k in keys[:limit]]
    if len(keys) > limit:
        out.append(f"… {len(keys) - limit} more")
    return out


# ------------------------------------------------------------------ targets
_INDEX_CACHE: dict = {}


def _folder_index(folder: Path, solver: str) -> list[tuple[Path, str, list]]:
    """[(path, key, sorted overrides)] of the completed ``<solver>-<key>.h5`` files in ``folder``,
    newest first (cached on the files' names and modification times)."""
    if not folder.exists():
        return []
    pat = re.compile(rf"^{solver}-([0-9a-f]{{16}})\.h5$")
    files = []
    for p in folder.iterdir():
        m = pat.match(p.name)
        if m:
            try:
                files.append((p, m.group(1), p.stat().st_mtime_ns))
            except FileNotFoundError:
                pass
    files.sort(key=lambda x: x[2], reverse=True)
    out = []
    for p, k, mt in files:
        sig = (str(p), mt)
        if sig not in _INDEX_CACHE:
            ov = []
            try:
                with h5py.File(p, "r") as f:
                    raw = f["provenance"].attrs.get("overrides_json", "[]") if "provenance" in f else "[]"
                    ov = sorted(json.loads(raw.decode() if isinstance(raw, bytes) else raw))
            except (OSError, KeyError, ValueError):
                ov = None
            _INDEX_CACHE[sig] = ov
        if _INDEX_CACHE[sig] is not None:
            out.append((p, k, _INDEX_CACHE[sig]))
    return out


def _slug(text: str, limit: int = 120) -> str:
    s = re.sub(r"[^A-Za-z0-9_.=,+-]+", "__", text)
    if len(s) > limit:
        s = s[:80] + "~" + hashlib.sha256(text.encode()).hexdigest()[:10]
    return s


@dataclass(frozen=True)
class Target:
    """One solver run of one resolved case."""

    spec: str                 # "chute_40:small" or "path/to/case.toml[:variant]"
    solver: str
    overrides: tuple = ()
    results_dir: Path = field(default_factory=default_results)

    def __post_init__(self):
        object.__setattr__(self, "overrides", tuple(self.overrides))
        object.__setattr__(self, "results_dir", Path(self.results_dir))
        if self.solver not in SOLVERS:
            raise ValueError(f"solver must be one of {SOLVERS}, got {self.solver!r}")

    @functools.cached_property
    def case(self):
        return load_case(self.spec, self.overrides)

    @property
    def case_hash(self) -> str:
        return self.case.solver_hash(self.solver)

    @property
    def source(self) -> str:
        return source_version(self.solver)

    @property
    def key(self) -> str:
        h = hashlib.sha256(f"{self.case_hash}|{self.source}|{SCHEMA_VERSION}".encode())
        return h.hexdigest()[:16]

    @property
    def folder(self) -> Path:
        return Path(self.results_dir) / _slug(self.case.label)

    def path_for(self, key: str) -> Path:
        return self.folder / f"{self.solver}-{key}.h5"

    @property
    def path(self) -> Path:
        return self.path_for(self.key)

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
    def checkpoint_path(self) -> Path:
        return self.path.with_suffix(".ckpt")

    @property
    def name(self) -> str:
        ov = f" [{', '.join(self.overrides)}]" if self.overrides else ""
        return f"{self.case.label}{ov} / {self.solver}"

    def stamp(self) -> dict:
        """Attributes the worker writes into the result besides target_key."""
        return {"target_spec": self.spec, "target_solver": self.solver,
                "target_overrides_json": json.dumps(list(self.overrides)),
                "target_solver_hash": self.case_hash, "target_source_version": self.source,
                "target_schema_version": SCHEMA_VERSION}

    def other_results(self, key: str | None = None) -> list[Path]:
        """Completed results of this same target (case label, solver, overrides) for keys other
        than ``key`` (default: current), newest first. Results of other override sets share the
        folder (equal keys are shared: a sweep over a DEM-only key reuses one MPM run) and are
        told apart by the overrides recorded in each file's provenance."""
        key = key or self.key
        mine = sorted(self.overrides)
        return [p for p, k, ov in _folder_index(self.folder, self.solver) if k != key and ov == mine]

    def outputs(self, key: str | None = None) -> list[Path]:
        """Every file this target has for ``key`` (default: current): result, log, records, checkpoints, partials."""
        p = self.path_for(key or self.key)
        if not p.parent.exists():
            return []
        stem = p.stem  # "<solver>-<key>"
        return sorted(q for q in p.parent.iterdir() if q.name.startswith(stem + "."))

    def _stale_reason(self, other: Path) -> str:
        a = _read_attrs(other) or {}
        why = []
        if a.get("target_solver_hash") and a["target_solver_hash"] != self.case_hash:
            diff = _case_diff(a.get("_case_json"), self.case.physics_dict(), self.solver)
            why.append("case changed" + (f" ({'; '.join(diff)})" if diff else ""))
        if a.get("target_source_version") and a["target_source_version"] != self.source:
            why.append(f"{self.solver} source changed ({a['target_source_version']}→{self.source})")
        if a.get("target_schema_version") and a["target_schema_version"] != SCHEMA_VERSION:
            why.append(f"result schema {a['target_schema_version']}→{SCHEMA_VERSION}")
        return ", ".join(why) or f"result for another key ({other.name}): case or source changed"

    def state(self) -> tuple[str, str]:
        """('done' | 'stale' | 'missing' | 'failed' | 'running', why)."""
        key = self.key
        path = self.path_for(key)
        if path.exists():
            a = _read_attrs(path)
            if a is None:
                return "stale", f"{path.name} is not a readable HDF5 file"
            if a.get("target_key") == key and bool(a.get("completed", False)):
                return "done", f"{path.name} is complete"
            return "stale", f"{path.name} is incomplete or carries another key"
        holder = Lock.holder(path.with_suffix(".lock"))
        if holder:
            return "running", f"locked by {holder}"
        fail = path.with_suffix(".failed.json")
        if fail.exists():
            try:
                rec = json.loads(fail.read_text())
                err = rec.get("error", "")
                return "failed", err if "exit status" in err else f"{err} (exit status {rec.get('exit_status')})"
            except ValueError:
                return "failed", f"unreadable failure record {fail.name}"
        others = self.other_results(key)
        ck = Checkpoints(path.with_suffix(".ckpt"), key=key)
        resume = ""
        if ck.exists():
            m = ck.meta()
            resume = f"; a checkpoint at t = {m.get('sim_t'):.4g} s will be resumed" if m.get("sim_t") is not None \
                else "; a checkpoint will be resumed"
        if others:
            return "stale", self._stale_reason(others[0]) + resume
        if resume:
            return "missing", "interrupted run" + resume
        return "missing", "no result yet"


# ------------------------------------------------------------------ lock
class Locked(RuntimeError):
    """The target is being written by another runner."""


class Lock:
    """Exclusive lock on a target: ``flock`` on ``path`` (holding ``pid@host``).

    The OS releases it when the holder dies, so a crashed runner never leaves a
    lock that blocks; the file itself is removed on a clean release. Raises
    :class:`Locked` (a RuntimeError) if another process or thread holds it.
    """

    def __init__(self, path: Path, info: str = ""):
        self.path = Path(path)
        self.info = info          # second line of the file (the runner writes the target's identity)
        self._fd = None

    def __enter__(self):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(20):
            fd = os.open(self.path, os.O_CREAT | os.O_RDWR, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                holder = self.holder(self.path) or "another runner"
                raise Locked(f"target is being written by {holder} ({self.path} is locked)") from None
            try:  # the file we locked may have been unlinked by a releasing holder meanwhile
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                os.ftruncate(fd, 0)
                os.write(fd, f"{os.getpid()}@{os.uname().nodename}\n{self.info}".encode())
                self._fd = fd
                return self
            os.close(fd)
        raise Locked(f"could not take lock {self.path}")

    def __exit__(self, *exc):
        if self._fd is not None:
            self.path.unlink(missing_ok=True)
            os.close(self._fd)
            self._fd = None
        return False

    @staticmethod
    def holder(path: Path) -> str | None:
        """``pid@host`` of a live holder of the lock at ``path``, or None if it is free."""
        path = Path(path)
        try:
            fd = os.open(path, os.O_RDONLY)
        except OSError:
            return None
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
            except BlockingIOError:
                try:
                    first = os.pread(fd, 4096, 0).decode(errors="replace").split("\n", 1)[0].strip()
                    return first or "another runner"
                except OSError:
                    return "another runner"
            fcntl.flock(fd, fcntl.LOCK_UN)
            return None
        finally:
            os.close(fd)


# ------------------------------------------------------------------ running
class Interrupted(KeyboardInterrupt):
    """Ctrl-C during run_targets; ``records`` holds what finished (and what was stopped)."""

    def __init__(self, records):
        super().__init__("interrupted")
        self.records = records


_ACTIVE: dict = {}          # Popen → Target name, for Ctrl-C
_ACTIVE_LOCK = threading.Lock()
_CANCEL = threading.Event()


def _tail(path: Path, n: int = 40) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return ""


def _describe_exit(rc: int, timed_out: bool, timeout) -> str:
    if timed_out:
        return f"timed out after {timeout:g} s (worker killed)"
    if rc == 3:
        return "solver stopped: blow-up (non-finite values or instability), exit status 3"
    if rc == 2:
        return "bad case, exit status 2"
    if rc < 0:
        import signal as _s
        try:
            name = _s.Signals(-rc).name
        except ValueError:
            name = f"signal {-rc}"
        return f"worker killed by {name}"
    return f"worker crashed, exit status {rc}"


def worker_env(threads: int | None = None) -> dict:
    """Environment of a worker process; ``threads`` caps its solver threads.

    With ``-j N`` on C cores each worker gets C // N threads (numba's
    NUMBA_NUM_THREADS for DEM, GRANBENCH_MPM_THREADS for Taichi), so N parallel
    runs do not oversubscribe the cores: an OpenMP barrier waiting on a
    descheduled thread slows a DEM step many times over. A value the user set
    in the environment is kept. Threads do not enter the target key: the DEM
    result is bitwise the same for any thread count; each file records the
    threads it used.
    """
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    if threads:
        env.setdefault("NUMBA_NUM_THREADS", str(threads))
        env.setdefault("GRANBENCH_MPM_THREADS", str(threads))
    return env


def run_target(target: Target, *, force: bool = False, timeout: float | None = None, on_line=None,
               checkpoint_interval: float | None = None, expected_key: str | None = None,
               threads: int | None = None) -> dict:
    """Run one target in a worker process unless it is up to date.

    Returns a record {target, status, why, path, seconds[, log_tail, exit_status]}, status one of
    skipped | done | failed | locked | interrupted. ``on_line(target, line)`` receives the worker's
    output lines (progress). ``expected_key`` (dask path) refuses to run if this machine computes
    another key. ``checkpoint_interval``: wall seconds between checkpoints (default
    $GRANBENCH_CHECKPOINT_INTERVAL_S or 300).
    """
    key = target.key
    path = target.path_for(key)
    rec = {"target": target.name, "key": key, "path": str(path), "seconds": 0.0}
    if expected_key and expected_key != key:
        return {**rec, "status": "failed", "exit_status": None,
                "why": f"this machine computes key {key}, the runner {expected_key}: its source or case "
                       "files differ from the runner's"}
    state, why = target.state()
    if state == "done" and not force:
        return {**rec, "status": "skipped", "why": why}
    if _CANCEL.is_set():
        return {**rec, "status": "interrupted", "why": "not started (interrupted)"}
    t0 = time.time()
    fail_path, log_path = path.with_suffix(".failed.json"), path.with_suffix(".log")
    ck_path = path.with_suffix(".ckpt")
    try:
        ident = json.dumps({"spec": target.spec, "solver": target.solver, "overrides": list(target.overrides)})
        lock = Lock(path.with_suffix(".lock"), ident).__enter__()
    except Locked as e:
        return {**rec, "status": "locked", "why": str(e)}
    timed_out = threading.Event()
    try:
        st2, why2 = target.state()  # another runner may have finished it while we waited
        if st2 == "done" and not force:
            return {**rec, "status": "skipped", "why": why2}
        if force:
            Checkpoints(ck_path).remove()
        fail_path.unlink(missing_ok=True)
        cmd = [sys.executable, "-u", "-m", "cases.worker", "--case", target.spec, "--solver", target.solver,
               "--out", str(path), "--key", key, "--checkpoint", str(ck_path),
               "--checkpoint-interval", str(checkpoint_interval or DEFAULT_CHECKPOINT_INTERVAL_S),
               "--stamp-json", json.dumps(target.stamp())]
        for o in target.overrides:
            cmd += ["--set", o]
        env = worker_env(threads)
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(log_path, "w") as log:
            log.write(f"# {target.name}  key {key}  (python -m cases.worker …)\n")
            log.flush()
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                                    cwd=ROOT, start_new_session=True)
            with _ACTIVE_LOCK:
                _ACTIVE[proc] = target.name
            timer = None
            if timeout:
                def _kill():
                    timed_out.set()
                    proc.kill()
                timer = threading.Timer(timeout, _kill)
                timer.daemon = True
                timer.start()
            try:
                for line in proc.stdout:
                    log.write(line)
                    log.flush()
                    if on_line:
                        on_line(target, line.rstrip("\n"))
                rc = proc.wait()
            except KeyboardInterrupt:
                _CANCEL.set()
                proc.terminate()
                try:
                    proc.wait(10)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
                raise
            finally:
                if timer:
                    timer.cancel()
                with _ACTIVE_LOCK:
                    _ACTIVE.pop(proc, None)
    finally:
        lock.__exit__(None, None, None)
    seconds = time.time() - t0
    rec["seconds"] = seconds
    if rc == 0 and path.exists():
        return {**rec, "status": "done", "why": why}
    if _CANCEL.is_set() and not timed_out.is_set():
        return {**rec, "status": "interrupted", "why": "stopped by Ctrl-C"
                + ("; its checkpoint will be resumed" if Checkpoints(ck_path, key=key).exists() else ""),
                "exit_status": rc}
    error = _describe_exit(rc, timed_out.is_set(), timeout)
    if rc == 0:
        error = "worker exited 0 but wrote no result"
    tail = _tail(log_path)
    fail = {"target": target.name, "spec": target.spec, "solver": target.solver,
            "overrides": list(target.overrides), "key": key, "status": "failed", "exit_status": rc,
            "timed_out": timed_out.is_set(), "error": error, "seconds": seconds, "host": os.uname().nodename,
            "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "log": str(log_path), "log_tail": tail,
            "checkpoint": str(ck_path) if Checkpoints(ck_path, key=key).exists() else None,
            "command": cmd}
    fail_path.write_text(json.dumps(fail, indent=2))
    return {**rec, "status": "failed", "why": error, "record": str(fail_path), "exit_status": rc,
            "log_tail": tail}


def _terminate_active():
    with _ACTIVE_LOCK:
        procs = list(_ACTIVE)
    for p in procs:
        try:
            p.terminate()
        except OSError:
            pass


def run_targets(targets, *, jobs: int = 1, force: bool = False, timeout: float | None = None,
                quiet: bool = False, out=None, scheduler: str | None = None,
                checkpoint_interval: float | None = None, progress=None) -> list[dict]:
    """Run targets, ``jobs`` at a time (or on the dask cluster at ``scheduler``);
    one record per target, in order. Raises :class:`Interrupted` on Ctrl-C after
    stopping the workers (finished results and checkpoints are kept, locks released)."""
    from .progress import Progress

    all_targets = list(targets)
    # targets with equal result paths (e.g. sweep points differing only in another solver's keys)
    # run once; the others share that record
    first: dict = {}
    dup_of: dict = {}
    for i, t in enumerate(all_targets):
        j = first.setdefault(t.path, i)
        if j != i:
            dup_of[i] = j
    targets = [t for i, t in enumerate(all_targets) if i not in dup_of]
    prog = progress or Progress(len(targets), stream=out or sys.stdout, quiet=quiet)
    for t in targets:  # say up front what is skipped and why
        state, why = t.state()
        if state == "done" and not force:
            prog.log(f"skip {t.name}: up to date ({why})")
    for i, j in dup_of.items():
        prog.log(f"same {all_targets[i].name}: equal key, shares the result of {all_targets[j].name}")

    def _expand(recs):
        by_idx = dict(zip([i for i in range(len(all_targets)) if i not in dup_of], recs))
        out = []
        for i, t in enumerate(all_targets):
            if i in dup_of:
                r = dict(by_idx[dup_of[i]])
                r["target"] = t.name
                r["shared_with"] = all_targets[dup_of[i]].name
                if r["status"] in ("done", "skipped"):
                    r["status"], r["why"] = "skipped", f"equal key: the result of {r['shared_with']}"
                out.append(r)
            else:
                out.append(by_idx[i])
        return out

    if scheduler:
        from .distributed import run_on_cluster
        try:
            recs = run_on_cluster(targets, scheduler, force=force, timeout=timeout, progress=prog,
                                  checkpoint_interval=checkpoint_interval)
        except Interrupted as e:
            prog.log("interrupted: tasks not started were cancelled; running ones finish on the cluster",
                     important=True)
            raise Interrupted(_expand(e.records)) from None
        finally:
            if progress is None:
                prog.close()
        return _expand(recs)

    todo = sum(1 for t in targets if force or t.state()[0] != "done")
    parallel = min(jobs, todo)
    threads = max(1, (os.cpu_count() or 1) // parallel) if parallel > 1 else None

    def one(t):
        state, why = t.state()
        if state != "done" or force:
            prog.start(t.name, f"{state} ({why})" if state != "done" else "forced")
        rec = run_target(t, force=force, timeout=timeout, checkpoint_interval=checkpoint_interval,
                         on_line=lambda tt, line: prog.update(tt.name, line), threads=threads)
        _report(prog, rec)
        return rec

    _CANCEL.clear()
    recs: list = [None] * len(targets)
    old_term = _sigterm_as_interrupt()
    try:
        if jobs <= 1:
            for i, t in enumerate(targets):
                recs[i] = one(t)
        else:
            with ThreadPoolExecutor(max_workers=jobs) as ex:
                futs = {ex.submit(one, t): i for i, t in enumerate(targets)}
                try:
                    pending = set(futs)
                    while pending:
                        done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                        for f in done:
                            recs[futs[f]] = f.result()
                except KeyboardInterrupt:
                    _CANCEL.set()
                    _terminate_active()
                    for f, i in futs.items():
                        f.cancel()
                    for f, i in futs.items():
                        if not f.cancelled():
                            try:
                                recs[i] = f.result()
                            except KeyboardInterrupt:
                                pass
                    raise
    except KeyboardInterrupt:
        _CANCEL.set()
        _terminate_active()
        recs = [r or {"target": t.name, "status": "interrupted", "why": "not started (interrupted)",
                      "path": "", "seconds": 0.0} for r, t in zip(recs, targets)]
        prog.log("interrupted: finished results and checkpoints are kept, locks released", important=True)
        if progress is None:
            prog.close()
        _CANCEL.clear()
        raise Interrupted(_expand(recs)) from None
    finally:
        _restore_sigterm(old_term)
    if progress is None:
        prog.close()
    return _expand(recs)


def _sigterm_as_interrupt():
    """In the main thread, SIGTERM (CI cancel, ``timeout``) stops a run like Ctrl-C does."""
    import signal
    if threading.current_thread() is not threading.main_thread():
        return None

    def _raise(signum, frame):
        raise KeyboardInterrupt

    try:
        return signal.signal(signal.SIGTERM, _raise)
    except (ValueError, OSError):
        return None


def _restore_sigterm(old):
    import signal
    if old is not None:
        try:
            signal.signal(signal.SIGTERM, old)
        except (ValueError, OSError):
            pass


def _report(prog, rec):
    s = rec["status"]
    if s == "done":
        prog.finish(rec["target"], "done", f"{rec['seconds']:.1f} s → {rec['path']}")
    elif s == "skipped":
        prog.finish(rec["target"], "skipped", "")
    elif s == "failed":
        prog.finish(rec["target"], "failed", f"{rec['why']} (record: {rec.get('record', '—')})")
    else:
        prog.finish(rec["target"], s, rec["why"])


# ------------------------------------------------------------------ discovery (status over a results folder)
def discover(results_dir=None) -> list[Target]:
    """Targets found in a results folder (from the target attributes stamped in
    results, failure records and held locks), e.g. sweep points; unloadable ones skipped."""
    root = Path(results_dir or default_results())
    seen, out = set(), []
    if not root.exists():
        return out
    for p in sorted(root.rglob("*")):
        ident = None
        if re.match(r"^(dem|mpm)-[0-9a-f]{16}\.h5$", p.name):
            a = _read_attrs(p) or {}
            if a.get("target_spec"):
                ident = (a["target_spec"], a.get("target_solver", p.name[:3]),
                         tuple(json.loads(a.get("target_overrides_json", "[]"))))
        elif p.suffix == ".lock" and Lock.holder(p):
            try:
                r = json.loads(p.read_text().split("\n", 1)[1])
                ident = (r["spec"], r["solver"], tuple(r.get("overrides", ())))
            except (ValueError, KeyError, IndexError, OSError):
                pass
        elif p.name.endswith(".failed.json"):
            try:
                r = json.loads(p.read_text())
                ident = (r["spec"], r["solver"], tuple(r.get("overrides", ())))
            except (ValueError, KeyError, OSError):
                pass
        if ident and ident not in seen:
            seen.add(ident)
            t = Target(*ident, results_dir=root)
            try:
                t.case
            except Exception:  # noqa: BLE001 — a case file since removed or broken
                continue
            out.append(t)
    return out
