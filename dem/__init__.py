"""granbench DEM solver: linear spring-dashpot spheres with Coulomb friction (numba).

Imports the contract of ``cases`` only (never mpm/, compare/ or the runner). Entry point:
:func:`dem.solver.make_model` (the model the run driver, cases/driver.py, steps).

Numba's on-disk cache (``cache=True``) is invalidated per function by its own
file's timestamp only: a jitted driver in one module keeps calling the old
machine code of a kernel edited in another module (numba issue #6845). So the
cache lives in a folder named by the hash of all dem/*.py sources —
``$GRANBENCH_NUMBA_CACHE`` (default ``~/.cache/granbench/numba``)/``<hash>`` —
set here, before any dem module is compiled: an edit anywhere in dem/ starts
a fresh cache.
"""

import os as _os
from pathlib import Path as _Path

from granbench.cases.results import package_source_hash as _package_source_hash

__version__ = "0.1.0"


def _source_hash() -> str:
    """Every dem/*.py, and cases/detmath.py, whose ``sin_cos`` the kernels compile inline (numba's
    cache would keep an edited callee's old machine code: the module docstring)."""
    import hashlib
    here = _Path(__file__).resolve().parent
    h = hashlib.sha256(_package_source_hash(here, 64).encode())
    h.update((here.parent / "cases" / "detmath.py").read_bytes())
    return h.hexdigest()[:16]


SOURCE_HASH = _source_hash()


def _configure_numba_cache() -> str:
    root = _Path(_os.environ.get("GRANBENCH_NUMBA_CACHE", _Path.home() / ".cache" / "granbench" / "numba"))
    folder = root / f"dem-{SOURCE_HASH}"
    import numba

    numba.config.CACHE_DIR = str(folder)
    return str(folder)


NUMBA_CACHE_DIR = _configure_numba_cache()


def _pin_threading_layer() -> str:
    """Choose numba's threading layer before anything parallel runs.

    numba's default order is TBB, OpenMP, workqueue: wherever libtbb is installed (it
    comes with Debian's paraview and yade, and with many conda stacks) it takes TBB,
    under which our many short parallel regions per step ran 100× slower (issue 16:
    ``impact_block:small`` at 94 vs 12 900 steps/s). OpenMP (GNU libgomp, shipped with
    the numba wheels' omppool) is as fast as TBB here when the machine is idle, and
    workqueue is the fallback. ``$NUMBA_THREADING_LAYER`` set by the user wins. With OpenMP
    the spin before a waiting thread sleeps is shortened (``GOMP_SPINCOUNT=1000``) unless the
    user set ``OMP_WAIT_POLICY`` or ``GOMP_SPINCOUNT``.
    Returns the layer asked for (numba reports the one in use after the first
    parallel call: ``numba.threading_layer()``).
    """
    import numba

    if _os.environ.get("NUMBA_THREADING_LAYER"):
        return numba.config.THREADING_LAYER
    spin = not (_os.environ.get("OMP_WAIT_POLICY") or _os.environ.get("GOMP_SPINCOUNT"))
    if spin:
        # A thread waiting at the end of a parallel region spins GOMP_SPINCOUNT times before it
        # sleeps (libgomp's default 300 000, about a millisecond: as long as one DEM step). When
        # another process holds a core, the spinning thread steals the time the descheduled one
        # needs: 0.24-0.30 x the idle throughput (benchmarks/README.md). 1 000 spins keep idle
        # throughput within the run-to-run spread and give 0.59 x with one core busy. libgomp
        # reads it when it is loaded, i.e. by the omppool import below: set it first.
        _os.environ["GOMP_SPINCOUNT"] = "1000"
    try:
        from numba.np.ufunc import omppool  # noqa: F401
        layer = "omp"
    except ImportError:
        layer = "workqueue"
        if spin:
            del _os.environ["GOMP_SPINCOUNT"]
    numba.config.THREADING_LAYER = layer
    return layer


THREADING_LAYER = _pin_threading_layer()

