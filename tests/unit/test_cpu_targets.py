"""DEM results are the same bits whatever the CPU: two CPU targets in one test run (issue 23, item 2).

A machine differs from another, for our arithmetic, in four places; each can be switched on one
machine, so the test runs the same DEM work twice in child processes — once as this CPU runs it,
once as an older x86-64 CPU would — and compares every dataset bit for bit:

* numba's code generation: ``NUMBA_CPU_NAME=generic`` (baseline x86-64 instead of this CPU's
  AVX2/AVX-512 target);
* glibc's libm, which picks FMA or SSE2 builds of sin, cos, exp, log, pow… by the CPU:
  ``GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA,-AVX,-FMA4`` (the child checks that its ``math.sin``
  then really differs from the parent's on some of 200 000 arguments, where the CPU has FMA);
* NumPy's SIMD dispatch: ``NPY_DISABLE_CPU_FEATURES`` (no AVX2/AVX-512 loops);
* OpenBLAS's kernels: ``OPENBLAS_CORETYPE=Prescott``.

The work: the 300-grain box of tests/verification/test_dem_rolling.py with its paddle turning
(rotating-body poses every step: cases.detmath.sin_cos), and through the command line a fresh
``chute_40:small`` packing (drawn sizes, placement, settling) with 0.3 s of flow and
``drum:small`` (a rotating drum, a lattice of drawn sizes) for 0.3 s. What is *not* covered: AVX-512
code paths (NumPy's SVML loops, AVX-512 code generation) cannot be switched on on a CPU without
them; the DEM uses none of NumPy's transcendental loops on its state (cases.detmath) and numba
compiles IEEE operations without contraction, which is why the targets agree.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np

from granbench.cases.results import physics_attrs

ROOT = Path(__file__).resolve().parents[2]
OLD_CPU = {
    "NUMBA_CPU_NAME": "generic",
    "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX,-FMA4",
    # NumPy ≥ 2.3 dispatches by groups (X86_V3 = AVX2 + FMA3 …, X86_V4 = AVX-512), older NumPy by single
    # features; each ignores the names it does not know
    "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR AVX AVX2 FMA3 F16C AVX512F AVX512CD "
                                "AVX512_SKX AVX512_CLX AVX512_CNL AVX512_KNL AVX512_KNM",
    "OPENBLAS_CORETYPE": "Prescott",
}

CHILD = r"""
import hashlib, json, math, sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from tests.verification.test_dem_rolling import _reference_system
rng = np.random.default_rng(0)
libm = hashlib.sha256(np.array([math.sin(x) for x in rng.uniform(-10, 10, 200000)]).tobytes()).hexdigest()
from numpy._core._multiarray_umath import __cpu_features__
import numba
s = _reference_system()
s.step(3000)
np.savez(sys.argv[2], **{k: getattr(s.state, k) for k in ("pos", "vel", "omega", "hist")})
v3 = __cpu_features__["X86_V3"] if "X86_V3" in __cpu_features__ else __cpu_features__.get("AVX2")
print(json.dumps({"libm": libm, "avx2_dispatch": bool(v3),
                  "numba_cpu": numba.config.CPU_NAME or "host"}))
"""


def _env(extra: dict) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in OLD_CPU}
    env.update(extra)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _datasets(path: Path) -> tuple[dict, dict]:
    out = {}
    with h5py.File(path, "r") as f:
        attrs = physics_attrs(f.attrs)
        f.visititems(lambda n, o: out.__setitem__(n, o[()]) if isinstance(o, h5py.Dataset) else None)
    return attrs, out


def test_dem_is_bitwise_the_same_on_an_emulated_older_cpu(tmp_path):
    runs = {}
    for name, extra in (("host", {}), ("old", OLD_CPU)):
        d = tmp_path / name
        d.mkdir()
        env = _env(extra)    # numba's cache keys its entries by the target CPU: the two never mix
        child = subprocess.Popen([sys.executable, "-c", CHILD, str(ROOT), str(d / "box.npz")], env=env, cwd=d,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        cli = subprocess.Popen([sys.executable, "-m", "granbench.cli", "run", "chute_40:small", "drum:small", "--solver",
                                "dem", "--set", "run.end_time_s=0.3", "--results", str(d / "results"), "-q", "-j", "1"],
                               env=env, cwd=d, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        runs[name] = (d, child, cli)
    info = {}
    for name, (d, child, cli) in runs.items():
        out, err = child.communicate(timeout=900)
        assert child.returncode == 0, f"{name}: {err[-3000:]}"
        info[name] = json.loads(out.strip().splitlines()[-1])
        out, err = cli.communicate(timeout=900)
        assert cli.returncode == 0, f"{name}: {out[-2000:]}\n{err[-3000:]}"
    # the switches took effect (else the comparison below would compare a machine with itself)
    assert info["old"]["numba_cpu"] == "generic" and info["host"]["numba_cpu"] == "host"
    assert not info["old"]["avx2_dispatch"]
    if "fma" in Path("/proc/cpuinfo").read_text().split():
        assert info["old"]["libm"] != info["host"]["libm"], "GLIBC_TUNABLES did not switch libm's variant"
    a, b = np.load(tmp_path / "host" / "box.npz"), np.load(tmp_path / "old" / "box.npz")
    for k in a.files:
        assert np.array_equal(a[k], b[k]), f"box: {k} differs"
    files = sorted(p.relative_to(tmp_path / "host" / "results") for p in (tmp_path / "host" / "results").rglob("dem-*.h5"))
    assert len(files) == 2, files
    for rel in files:
        (attrs_a, da), (attrs_b, db) = _datasets(tmp_path / "host" / "results" / rel), \
            _datasets(tmp_path / "old" / "results" / rel)
        assert attrs_a == attrs_b, rel
        assert da.keys() == db.keys() and len(da) > 20
        for k in da:
            assert np.array_equal(da[k], db[k], equal_nan=True), f"{rel}: {k} differs"
    digest = hashlib.sha256(b"".join(np.ascontiguousarray(a[k]).tobytes() for k in a.files)).hexdigest()[:16]
    print(f"box state {digest}; {len(files)} results bitwise equal across the two targets")
