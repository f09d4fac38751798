"""The solver source version that enters a target key: a hash of the files a run executes.

Those are the solver's package (every ``.py`` file; or the package/file of the
module ``$GRANBENCH_SOLVER_MODULE_<SOLVER>`` names), the contract modules
(``cases/*.py``: schema, loader, derived, results, walls, driver, checkpoint) and
the worker (``cases/runner/worker.py``, the process that runs the driver). The
other runner modules and the command line orchestrate runs and never execute
inside one, so their edits do not stale any target.
"""

from __future__ import annotations

import hashlib
import os
import sys
import threading
from pathlib import Path

from .solvers import solver_module_name, solver_names

ROOT = Path(__file__).resolve().parents[2]
SOLVERS = solver_names()
RUN_MODULES = ("cases/runner/worker.py",)   # runner modules that execute inside a run


def contract_files() -> list[Path]:
    """The contract modules (``cases/*.py``) and :data:`RUN_MODULES`: what every run executes."""
    return sorted([*(ROOT / "cases").glob("*.py"), *(ROOT / m for m in RUN_MODULES if (ROOT / m).is_file())])


def find_module_file(module: str) -> Path | None:
    """The file of ``module`` without importing anything: searched in the repository,
    ``$PYTHONPATH`` and ``sys.path`` (the places a worker process imports from)."""
    parts = module.split(".")
    if parts[0] == "granbench" and len(parts) > 1 and (ROOT / parts[1]).is_dir():
        parts = parts[1:]      # granbench.<folder>…: the repository's folder (pyproject's package-dir)
    roots = [ROOT, *(Path(p) for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p),
             *(Path(p) for p in sys.path if p)]
    for r in roots:
        base = r.joinpath(*parts)
        for cand in (base.with_suffix(".py"), base / "__init__.py"):
            if cand.is_file():
                return cand
    return None


def solver_source_files(solver: str) -> list[Path]:
    """The files whose content is the solver's source version (see the module docstring)."""
    module = solver_module_name(solver)
    f = find_module_file(module)
    if f is None:
        env = "GRANBENCH_SOLVER_MODULE_" + solver.upper()
        raise ModuleNotFoundError(f"solver module {module!r} (the registry's, or ${env}) not found")
    pkg = f.parent
    files = sorted(pkg.rglob("*.py")) if (pkg / "__init__.py").exists() else [f]
    files += contract_files()
    return files


class SourceHasher:
    """SHA-256 (12 hex) of a list of files, cached on their (path, mtime, size).

    A key is computed for every target state query, so hashing is cached; the
    cache is keyed on the files' stat signature, so an edit (new mtime or size)
    is always rehashed. One instance per process (:data:`HASHER`) is the cache;
    it is thread-safe (the pool queries states from several threads)."""

    def __init__(self):
        self._cache: dict[tuple, str] = {}
        self._lock = threading.Lock()

    def __call__(self, files, base: Path = ROOT) -> str:
        sig = tuple((str(p), *(lambda s: (s.st_mtime_ns, s.st_size))(p.stat())) for p in files)
        with self._lock:
            hit = self._cache.get(sig)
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
        out = h.hexdigest()[:12]
        with self._lock:
            self._cache[sig] = out
        return out

    def clear(self):
        with self._lock:
            self._cache.clear()


HASHER = SourceHasher()


def source_version(package: str) -> str:
    """SHA-256 (12 hex) of a solver's sources (its package, or its $GRANBENCH_SOLVER_MODULE_* override)
    and the modules a run executes; for another name, that package's and those modules' sources."""
    if package in SOLVERS:
        files = solver_source_files(package)
    else:
        files = sorted(set([*(ROOT / package).rglob("*.py"), *contract_files()]))
    return HASHER(files, ROOT)
