"""Targets: one solver run of one resolved case, its key, its files, its state.

The key hashes what determines the answer: the part of the resolved case that
the solver reads (:meth:`cases.schema.Case.solver_hash`), the solver's source
version (:mod:`cases.runner.sources`) and the result schema version. A target
lives in ``<results>/<case label>/<solver>-<key>.h5``; it is up to date exactly
when that file exists, carries the key (``target_key``, stamped by the worker)
and reads as completed. A completed result of the same target for another key
makes it *stale*; :meth:`Target.state` names what changed. A completed file
that does not read back whole (:func:`cases.results.verify_result`: a dataset
checksum, the attribute digest, or a file of an older writer without checksums)
is *stale* too, so a run replaces it; a symlink on the way to the target's folder
or among its files, or one of them not a regular file (a FIFO, a device), is never
followed nor opened (cases/outputs.py; reported stale, the runner refuses it).
:func:`discover` finds the targets a results folder holds (sweep points, …).

The files a target owns are exactly :meth:`Target.owned_files` (``granbench
clean`` removes those and nothing else that shares the name prefix).
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import re
import stat
import threading
from dataclasses import dataclass, field
from pathlib import Path

import h5py

from .. import environment, limits
from ..checkpoint import Checkpoints
from ..loader import LIBRARY, NO_VALUE, CaseError, load_case, resolve_path
# the memory limit of a run and of a report's results: cases.limits (every run limit in one place)
from ..limits import MEMORY_FRACTION, machine_memory, memory_error, memory_limit, results_memory_error  # noqa: F401
from ..outputs import describe_unsafe, folder_name_problem, symlink_on_path, unsafe_entries
from ..results import SCHEMA_VERSION, read_root_attrs, verify_result
from .locks import Lock
from ..solvers import descriptor
from .sources import ROOT, SOLVERS, source_version

DEFAULT_RESULTS = Path(os.environ.get("GRANBENCH_RESULTS") or ROOT / "results")  # at import; see default_results()


def results_folder(value, source: str = "results") -> Path:
    """``value`` as a Path; an empty or blank one raises CaseError naming ``source`` (issue 24 item 12)."""
    why = folder_name_problem(value)
    if why:
        raise CaseError(source, None, os.fspath(value), why)
    return Path(value)


def default_results() -> Path:
    """$GRANBENCH_RESULTS at the time of the call, else ./results of the repository; a variable set
    to an empty string is refused (:func:`results_folder`), never taken as the current folder."""
    env = os.environ.get("GRANBENCH_RESULTS")
    return ROOT / "results" if env is None else results_folder(env, "$GRANBENCH_RESULTS")


# ------------------------------------------------------------------ result attributes
def read_attrs(path: Path) -> dict | None:
    """Root attributes (+ case_json) of a result file, cheaply; None if unreadable."""
    return read_root_attrs(path)


class _Verdicts:
    """verify_result verdicts cached on the file's (path, inode, mtime_ns, size): status and
    run query every target's state, and reading a whole file back is the costly part."""

    def __init__(self):
        self._cache: dict[tuple, str | None] = {}
        self._lock = threading.Lock()

    def __call__(self, path: Path) -> str | None:
        try:
            st = path.stat()
        except OSError as e:
            return f"damaged: {e}"
        sig = (str(path), st.st_ino, st.st_mtime_ns, st.st_size)
        with self._lock:
            if sig in self._cache:
                return self._cache[sig]
        verdict = verify_result(path)
        with self._lock:
            self._cache[sig] = verdict
        return verdict


VERIFY = _Verdicts()

# rotated logs kept beside the current one: <stem>.log.1 (the previous run) … <stem>.log.LOG_KEEP
LOG_KEEP = 5


def _solver_drops(solver: str) -> tuple:
    """The case keys a solver does not read (they never make its target stale): the solver-specific
    blocks its descriptor does not read, the other solvers' numerics, the texts, its execution keys."""
    from ..solvers import EXECUTION_KEYS, SOLVER_BLOCKS, descriptors
    d = descriptors().get(solver)
    if d is None:
        return ("description", "reference")
    return (*(b for b in SOLVER_BLOCKS if b not in d.reads), *(f"numerics.{o}" for o in descriptors() if o != solver),
            "description", "reference", *(f"numerics.{solver}.{k}" for k in EXECUTION_KEYS))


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
    drops = _solver_drops(solver)
    keys = sorted(k for k in set(a) | set(b) if not any(k == d or k.startswith(d + ".") for d in drops)
                  and a.get(k, "∅") != b.get(k, "∅"))
    out = [f"{k} {a.get(k, '∅')!r}→{b.get(k, '∅')!r}" for k in keys[:limit]]
    if len(keys) > limit:
        out.append(f"… {len(keys) - limit} more")
    return out


class ResultIndex:
    """The completed ``<solver>-<key>.h5`` files of a folder with the overrides each records.

    Reading a file's overrides opens it, so they are cached on (path, mtime): a
    rewritten file is read again. One instance per process (:data:`INDEX`) holds
    that cache; it is thread-safe."""

    def __init__(self):
        self._overrides: dict[tuple, list | None] = {}
        self._lock = threading.Lock()

    def _read_overrides(self, p: Path) -> list | None:
        try:
            with h5py.File(p, "r") as f:
                raw = f["provenance"].attrs.get("overrides_json", "[]") if "provenance" in f else "[]"
                return sorted(json.loads(raw.decode() if isinstance(raw, bytes) else raw))
        except Exception:  # noqa: BLE001 — a damaged file: not listed
            return None

    def completed(self, folder: Path, solver: str) -> list[tuple[Path, str, list]]:
        """[(path, key, sorted overrides)] of ``folder``'s ``<solver>-<key>.h5`` files, newest first."""
        if not folder.exists():
            return []
        pat = re.compile(rf"^{re.escape(solver)}-([0-9a-f]{{16}})\.h5$")
        files = []
        if symlink_on_path(folder):   # never followed (Target.unsafe_files says so)
            return []
        for p in folder.iterdir():
            m = pat.match(p.name)
            if m:
                try:
                    st = p.lstat()
                except FileNotFoundError:
                    continue
                if stat.S_ISREG(st.st_mode):   # a symlink or a device node is never read
                    files.append((p, m.group(1), st.st_mtime_ns))
        files.sort(key=lambda x: x[2], reverse=True)
        out = []
        for p, k, mt in files:
            sig = (str(p), mt)
            with self._lock:
                known = sig in self._overrides
                ov = self._overrides.get(sig)
            if not known:
                ov = self._read_overrides(p)
                with self._lock:
                    self._overrides[sig] = ov
            if ov is not None:
                out.append((p, k, ov))
        return out


INDEX = ResultIndex()


def slug(text: str, limit: int = 120) -> str:
    """A file-name-safe form of ``text`` (a case label, a sweep name), shortened with a hash."""
    s = re.sub(r"[^A-Za-z0-9_.=,+-]+", "__", text)
    if len(s) > limit:
        s = s[:80] + "~" + hashlib.sha256(text.encode()).hexdigest()[:10]
    return s



def solver_label(solver: str) -> str:
    """The registered solver's display name ("DEM")."""
    return descriptor(solver).label


@dataclass(frozen=True)
class Target:
    """One solver run of one resolved case."""

    spec: str                 # "chute_40:small" or "path/to/case.toml[:variant]"
    solver: str
    overrides: tuple = ()
    results_dir: Path = field(default_factory=default_results)

    def __post_init__(self):
        object.__setattr__(self, "overrides", tuple(self.overrides))
        # absolute: the worker runs in the repository root, so a relative folder would point elsewhere there
        object.__setattr__(self, "results_dir", results_folder(self.results_dir).absolute())
        object.__setattr__(self, "spec", _absolute_spec(self.spec))
        if self.solver not in SOLVERS:
            raise ValueError(f"solver must be one of {SOLVERS}, got {self.solver!r}")

    @functools.cached_property
    def case(self):
        return load_case(self.spec, self.overrides)

    @property
    def case_hash(self) -> str:
        return self.case.solver_hash(self.solver)

    def refusal(self) -> str | None:
        """Why this case cannot be run by this solver (the case's ``run.solvers`` leaves it out,
        with ``run.solver_notes`` as the reason), or None."""
        r = self.case.run
        if self.solver in r.solvers:
            return None
        d, kind = descriptor(self.solver), self.case.geometry.kind
        if kind not in d.families:     # a registered solver of other families: not in the case's default list
            return (f"{self.case.label}: {d.label} does not run {kind} cases (it runs "
                    f"{', '.join(d.families)} cases: its descriptor)")
        return f"{self.case.label}: the case is not run with {solver_label(self.solver)}: {r.solver_notes}"

    def check_memory(self, max_memory_GB: float | None = None):
        """Raise :class:`cases.loader.CaseError` (naming the case file, the estimate, the limit and
        how to raise it) if this run would need more memory than :func:`memory_limit` allows, more
        time steps than ``numerics.<solver>.max_steps`` or an estimated wall time above
        ``numerics.<solver>.max_hours`` (:func:`cases.limits.run_time_error`), or more DEM threads than
        numba can start here (:func:`cases.limits.threads_error`); called for every target before any
        worker starts."""
        origin = self.case.source + (f" (--set {', '.join(self.overrides)})" if self.overrides else "")
        why = memory_error(self.case, self.solver, max_memory_GB)
        if why:
            raise CaseError(origin, None, NO_VALUE, why)
        bad = limits.run_time_error(self.case, self.solver) or limits.threads_error(self.case, self.solver)
        if bad is not None:
            key, value, rule = bad
            raise CaseError(origin, key, NO_VALUE if key is None else value, rule)

    @property
    def source(self) -> str:
        return source_version(self.solver)

    @property
    def key(self) -> str:
        h = hashlib.sha256(f"{self.case_hash}|{self.source}|{SCHEMA_VERSION}".encode())
        return h.hexdigest()[:16]

    @property
    def folder(self) -> Path:
        return Path(self.results_dir) / slug(self.case.label)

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
        return [p for p, k, ov in INDEX.completed(self.folder, self.solver) if k != key and ov == mine]

    def owned_names(self, key: str | None = None) -> list[str]:
        """The names of every file the runner may write for ``key`` (default: current), exactly:
        the result and its in-progress and failed forms, the log and its rotations, the failure
        record, the lock, the XDMF pair ``granbench export`` writes beside the result (the
        checkpoint's files come from :class:`cases.checkpoint.Checkpoints`)."""
        stem = self.path_for(key or self.key).stem  # "<solver>-<key>"
        return [f"{stem}{suffix}" for suffix in (
            ".h5", ".h5.tmp", ".incomplete.h5",                                 # ResultWriter on the final name
            ".partial.h5", ".partial.h5.tmp", ".partial.incomplete.h5",           # the worker's unstamped file
            ".log", *(f".log.{i}" for i in range(1, LOG_KEEP + 1)),               # this run's log, earlier runs'
            ".failed.json", ".failed.json.tmp", ".lock",
            ".xdmf", ".xdmf.tmp",                                                 # granbench export's, beside it
            ".xdmf-connectivity.hdf5", ".xdmf-connectivity.hdf5.tmp",             # (compare.xdmf.sidecar_path)
            ".xdmf.h5", ".xdmf.h5.tmp")]                                          # its sidecar before issue 30

    def owned_files(self, key: str | None = None) -> list[Path]:
        """The files (symlinks included, never followed) this target has for ``key``
        (default: current): :meth:`owned_names` that exist and the checkpoint's files."""
        p = self.path_for(key or self.key)
        if not p.parent.is_dir() or symlink_on_path(p.parent):
            return []                        # a symlinked folder is never listed (unsafe_files refuses it)
        ck = re.compile(rf"^{re.escape(p.stem)}\.ckpt(\.part|\.\d+\.(h5|h5\.part|state\.npz))?$")
        files = [p.parent / n for n in self.owned_names(key) if os.path.lexists(p.parent / n)]
        files += [q for q in Checkpoints(p.with_suffix(".ckpt")).files() if ck.match(q.name)]
        return sorted(set(files))

    def outputs(self, key: str | None = None) -> list[Path]:
        """Every file this target has for ``key`` (default: current): :meth:`owned_files`."""
        return self.owned_files(key)

    def unsafe_files(self, key: str | None = None) -> list[tuple[Path, str]]:
        """[(path, what)] that make the runner refuse this target (:func:`cases.outputs.unsafe_entries`):
        a symlink on the way to its folder or among its files, a file that is not a regular file."""
        return unsafe_entries(self.folder, self.owned_files(key))

    def _stale_reason(self, other: Path) -> str:
        a = read_attrs(other) or {}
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
        bad = self.unsafe_files(key)
        if bad:
            return "stale", describe_unsafe(bad, names=True)
        if path.exists():
            a = read_attrs(path)
            if a is None:
                return "stale", f"{path.name}: damaged: not a readable HDF5 file"
            if a.get("target_key") == key and bool(a.get("completed", False)):
                bad = VERIFY(path)
                if bad:  # "damaged: …", "written without checksums (…)"
                    return "stale", f"{path.name}: {bad}"
                moved = environment.differences(a)   # recorded, not part of the key: said, not rerun
                return "done", f"{path.name} is complete" + (f" (other environment: {'; '.join(moved)})" if moved else "")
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


def _absolute_spec(spec: str) -> str:
    """``path.toml[:variant]`` with the path made absolute (a library name stays as it is), so a
    target's spec names one file whatever the working directory of whoever reads it."""
    try:
        path, variant = resolve_path(spec)
    except (CaseError, OSError):  # a spec that does not resolve keeps its text for the error
        return spec
    if path == LIBRARY / f"{path.stem}.toml" and spec.split(":", 1)[0] == path.stem:
        return spec  # a library name
    return f"{path}:{variant}" if variant else str(path)


# ------------------------------------------------------------------ discovery
def discover(results_dir=None) -> list[Target]:
    """Targets found in a results folder (from the target attributes stamped in
    results, failure records and held locks), e.g. sweep points; unloadable ones skipped."""
    root = Path(results_dir or default_results())
    seen, out = set(), []
    result_name = re.compile(rf"^({'|'.join(map(re.escape, SOLVERS))})-[0-9a-f]{{16}}\.h5$")
    if not root.exists() or symlink_on_path(root):
        return out
    for p in sorted(root.rglob("*")):   # rglob does not descend into symlinked folders
        ident = None
        if p.is_symlink() or not p.is_file():   # nor is a symlinked file, a FIFO or a device read
            continue
        if result_name.match(p.name):
            a = read_attrs(p) or {}
            if a.get("target_spec"):
                ident = (a["target_spec"], a.get("target_solver", p.name.split("-", 1)[0]),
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
