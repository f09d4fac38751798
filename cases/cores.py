"""A fair share of this machine's cores for each granbench run, whoever started it.

The runner gives each of its ``-j N`` workers C // N threads (cases/runner/execute.py), but a
run started by hand beside it (a second ``granbench run`` in another terminal, a script through
``granbench.run`` or ``cases.driver.run``) knew nothing of the others and took every core, so
two OpenMP runs on two cores each waited at every barrier on a descheduled thread (the collapse
of issue 16). Every solver run now registers in one folder per user, ``$GRANBENCH_RUNS_DIR`` or
``<tempdir>/granbench-runs-<uid>``: a file named ``<pid>`` holding the case and solver. A run
whose thread count nothing fixes (``numerics.*.threads = 0`` and no ``NUMBA_NUM_THREADS`` /
``GRANBENCH_MPM_THREADS`` set for it) takes ``max(1, C // live runs)`` threads, C the cores this
process may use. DEM looks again every few seconds of wall time and follows the share as runs
come and go (its result is bitwise the same for any thread count); Taichi fixes its threads at
start, so MPM takes the share it finds then.

Entries of processes that are gone (killed runs) are removed by whoever reads the folder. Only
granbench runs count: another program's load is not seen (the benchmarks' ``--busy`` measures
that case).
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

RECHECK_S = 5.0     # wall seconds between two looks at the registry during a DEM run


def registry_dir() -> Path:
    """The folder of the live runs' entries (created on first use)."""
    base = os.environ.get("GRANBENCH_RUNS_DIR") or os.path.join(tempfile.gettempdir(),
                                                                f"granbench-runs-{os.getuid()}")
    return Path(base)


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity where the OS tells it)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:     # someone else's process: alive
        return True
    return True


def live_runs(folder: Path | None = None) -> list[int]:
    """PIDs of the registered runs that are alive; the entries of dead ones are removed."""
    folder = folder or registry_dir()
    out = []
    try:
        entries = list(folder.iterdir())
    except OSError:
        return out
    for p in entries:
        if not p.name.isdigit() or p.is_symlink():
            continue
        pid = int(p.name)
        if _alive(pid):
            out.append(pid)
        else:
            try:
                p.unlink()
            except OSError:
                pass
    return sorted(out)


def share(cores: int | None = None, folder: Path | None = None) -> int:
    """Threads for one run now: ``max(1, cores // live runs)``, this process counted once
    whether it is registered or not."""
    cores = cores or usable_cores()
    live = set(live_runs(folder)) | {os.getpid()}
    return max(1, cores // len(live))


class RunSlot:
    """This process's entry in the registry while a run lasts (a context manager)."""

    def __init__(self, label: str = "", folder: Path | None = None):
        self.folder = folder or registry_dir()
        self.path = self.folder / str(os.getpid())
        self.label = label
        self.registered = False
        self._next = 0.0

    def __enter__(self):
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            self.path.write_text(self.label + "\n")
            self.registered = True
        except OSError:          # an unwritable temp folder: the run goes on with its own count
            self.registered = False
        return self

    def __exit__(self, *exc):
        if self.registered:
            try:
                self.path.unlink()
            except OSError:
                pass
        return False

    def due(self) -> bool:
        """True at most every :data:`RECHECK_S` wall seconds (the first call included)."""
        now = time.monotonic()
        if now >= self._next:
            self._next = now + RECHECK_S
            return True
        return False

    def threads(self, cap: int) -> int:
        """The share now, at most ``cap`` (the threads the process was started with)."""
        return max(1, min(int(cap), share(folder=self.folder)))
