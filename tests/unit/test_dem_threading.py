"""The DEM pins numba's threading layer (dem/__init__.py): wherever libtbb is installed
numba's default is TBB, under which our DEM ran ~100× slower (issue 16), so importing
dem must select OpenMP (or workqueue) before the first parallel region, unless the
user set NUMBA_THREADING_LAYER."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PROBE = """
import numpy as np
{pre}
import numba
from numba import njit, prange

@njit(parallel=True)
def f(a):
    s = 0.0
    for i in prange(a.size):
        s += a[i]
    return s

f(np.ones(64))
print(numba.threading_layer())
"""


def _layer(pre: str, **env) -> str:
    e = {k: v for k, v in os.environ.items() if k != "NUMBA_THREADING_LAYER"}
    e.update(env)
    # a pip-installed TBB lives in the environment's lib folder: let the loader see it, as a
    # system libtbb would be seen (so that numba's default really would pick TBB here)
    e["LD_LIBRARY_PATH"] = os.pathsep.join(filter(None, [str(Path(sys.prefix) / "lib"), e.get("LD_LIBRARY_PATH")]))
    out = subprocess.run([sys.executable, "-c", PROBE.format(pre=pre)], capture_output=True, text=True, env=e,
                         cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip().splitlines()[-1]


def test_importing_dem_pins_a_layer_that_is_not_tbb():
    from granbench import dem
    got = _layer("import granbench.dem")
    assert got == dem.THREADING_LAYER and got in ("omp", "workqueue"), got


def test_the_user_choice_wins():
    assert _layer("import granbench.dem", NUMBA_THREADING_LAYER="workqueue") == "workqueue"
