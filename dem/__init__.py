"""granbench DEM solver: linear spring-dashpot spheres with Coulomb friction (numba).

Imports ``cases`` only (never mpm/ or compare/). Entry point: :func:`dem.solver.run`.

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

from cases.results import package_source_hash as _package_source_hash

__version__ = "0.1.0"


SOURCE_HASH = _package_source_hash(_Path(__file__).resolve().parent, 16)  # every dem/*.py


def _configure_numba_cache() -> str:
    root = _Path(_os.environ.get("GRANBENCH_NUMBA_CACHE", _Path.home() / ".cache" / "granbench" / "numba"))
    folder = root / f"dem-{SOURCE_HASH}"
    import numba

    numba.config.CACHE_DIR = str(folder)
    return str(folder)


NUMBA_CACHE_DIR = _configure_numba_cache()
