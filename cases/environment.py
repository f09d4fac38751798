"""What made a result: library versions, the CPU and its code-generation targets (DESIGN §4).

Every result file carries these as root attributes ``env_*`` (written by the run driver,
:func:`cases.driver.run`); ``granbench show-result FILE`` and the reports' provenance table show
them, and ``granbench status`` / ``report`` say when a result came from another environment than
the current one (:func:`differences`). They are *recorded, not compared*: the cache key does not
include them (docs/DECISIONS.md "Provenance of the environment"), and the determinism tests
compare physics datasets and attributes only (:func:`cases.results.is_physics_attr`).

Attributes (all strings):

* ``env_python``, ``env_numpy``, ``env_numba``, ``env_llvmlite``, ``env_taichi``, ``env_scipy``,
  ``env_h5py``: versions (``importlib.metadata``; "absent" if not installed);
* ``env_platform``, ``env_libc``: the OS and C library (glibc's libm is the platform's
  transcendental functions, cases.detmath);
* ``env_cpu_model``, ``env_cpu_flags``: /proc/cpuinfo's "model name" and "flags" (space-separated);
* ``env_numba_cpu``: the CPU numba compiles for (``$NUMBA_CPU_NAME`` or LLVM's host CPU name);
* ``env_numpy_simd``: the SIMD targets NumPy's dispatcher uses on this CPU (e.g. "X86_V3": AVX2;
  "X86_V4": AVX-512, where float64 power/sin/cos/exp run Intel's SVML);
* ``env_threading_layer``, ``env_threads``: written by the solver (the model's ``final_attrs``):
  numba's threading layer (DEM) or "taichi", and the number of threads the run used.
"""

from __future__ import annotations

import functools
import os
import platform
import sys
from importlib import metadata

LIBRARIES = ("numpy", "numba", "llvmlite", "taichi", "scipy", "h5py")
"""The numerical libraries whose versions every result records."""

COMPARED = ("env_python", *(f"env_{k}" for k in LIBRARIES), "env_cpu_model", "env_numba_cpu", "env_libc")
"""The attributes :func:`differences` compares: a change of any of them can change a result's bits
(a change of thread count cannot: results are bitwise the same for any count)."""


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "absent"


def _cpuinfo() -> tuple[str, str]:
    model, flags = platform.processor() or "unknown", ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                key, _, value = line.partition(":")
                key = key.strip()
                if key == "model name" and model in ("unknown", "", platform.machine()):
                    model = value.strip()
                elif key == "flags" and not flags:
                    flags = value.strip()
                if flags and model not in ("unknown", ""):
                    break
    except OSError:
        pass
    return model, flags


def _numba_cpu() -> str:
    name = os.environ.get("NUMBA_CPU_NAME")
    if name:
        return name
    try:
        import llvmlite.binding as llvm
        return llvm.get_host_cpu_name()
    except Exception:  # noqa: BLE001 — provenance is best effort, never a reason to fail a run
        return "unknown"


def _numpy_simd() -> str:
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:
        try:
            from numpy.core._multiarray_umath import __cpu_dispatch__, __cpu_features__
        except ImportError:
            return "unknown"
    used = [t for t in __cpu_dispatch__ if __cpu_features__.get(t)]
    return " ".join(used) if used else "baseline"


@functools.lru_cache(maxsize=1)
def describe() -> dict[str, str]:
    """The ``env_*`` attributes of this process (module docstring), without the solver's two."""
    model, flags = _cpuinfo()
    libc = " ".join(x for x in platform.libc_ver() if x) or "unknown"
    out = {"env_python": platform.python_version()}
    out.update({f"env_{k}": _version(k) for k in LIBRARIES})
    out.update(env_platform=platform.platform(), env_libc=libc, env_cpu_model=model, env_cpu_flags=flags,
               env_numba_cpu=_numba_cpu(), env_numpy_simd=_numpy_simd())
    return out


def _text(v) -> str:
    return v.decode("utf-8", "replace") if isinstance(v, bytes) else str(v)


def differences(attrs, now: dict | None = None) -> list[str]:
    """How the environment recorded in a result's root ``attrs`` differs from ``now`` (default: this
    process's): ``["numba 0.61.0 → 0.68.1", "CPU Intel Xeon … → AMD EPYC"]``, in :data:`COMPARED`
    order; empty when they agree. A result written before these attributes existed gives
    ``["environment not recorded"]``."""
    now = describe() if now is None else now
    if not any(k in attrs for k in COMPARED):
        return ["environment not recorded"]
    out = []
    for k in COMPARED:
        then = _text(attrs.get(k, "not recorded"))
        if then != now.get(k, "unknown"):
            label = {"env_cpu_model": "CPU", "env_numba_cpu": "numba CPU target", "env_libc": "C library",
                     "env_python": "Python"}.get(k, k[4:])
            out.append(f"{label} {then} → {now.get(k, 'unknown')}")
    return out


def summary(attrs) -> str:
    """One line of the environment recorded in ``attrs``: Python, library versions, CPU, numba target,
    threads and threading layer (the reports' provenance row)."""
    g = lambda k: _text(attrs.get(k, "?"))  # noqa: E731
    libs = ", ".join(f"{k} {g('env_' + k)}" for k in LIBRARIES)
    return (f"Python {g('env_python')}; {libs}; CPU {g('env_cpu_model')} (numba target {g('env_numba_cpu')}, "
            f"NumPy SIMD {g('env_numpy_simd')}); {g('env_libc')}; {g('env_threads')} thread(s), "
            f"{g('env_threading_layer')}")


if __name__ == "__main__":   # pragma: no cover — a quick look: python -m granbench.cases.environment
    for k, v in describe().items():
        print(f"{k:<18} {v[:100]}{'…' if len(v) > 100 else ''}", file=sys.stdout)
