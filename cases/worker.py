"""Worker process: run one solver on one case and write one result file.

``python -m cases.worker --case SPEC --solver dem|mpm --out PATH [--key KEY] [--set k=v ...]
[--checkpoint CKPT --checkpoint-interval S] [--stamp-json JSON]``

Prints ``progress sim_t=… end_t=… steps=… steps_per_s=… eta_s=…`` lines for the
runner (at most two a second). Exit status: 0 completed, 2 bad case, 3 solver
stopped (blow-up: an exception whose class name ends in ``BlowUp``), 1 any other
error (traceback in the log); a signal shows as a negative status in the runner.

The solver module is ``<solver>.solver`` unless ``$GRANBENCH_SOLVER_MODULE_DEM`` /
``$GRANBENCH_SOLVER_MODULE_MPM`` names another one (the test seam: the runner
tests use ``tests.fakes.fake_solver``). The solver writes to
``<out stem>.partial.h5`` (its ResultWriter makes ``….partial.h5.tmp`` and renames
it when complete); the worker then stamps the target attributes into that file
and renames it to ``--out``, so a file under the target's name always carries
its key. The checkpoint protocol (:class:`Checkpoints`) is documented in
:mod:`cases.runner`.
"""

from __future__ import annotations

import argparse
import ctypes
import importlib
import inspect
import json
import os
import pickle
import shutil
import signal
import sys
import time
from pathlib import Path

import h5py

from .loader import CaseError, load_case
from .results import ResultWriter, final_path, incomplete_path, tmp_path

SOLVER_MODULE_ENV = "GRANBENCH_SOLVER_MODULE_{}"
CHECKPOINT_FORMAT = 1


def solver_module_name(solver: str) -> str:
    """The module the worker imports for ``solver`` (``dem.solver`` unless overridden by env)."""
    return os.environ.get(SOLVER_MODULE_ENV.format(solver.upper())) or f"{solver}.solver"


def partial_path(out) -> Path:
    """Where the solver writes before the worker stamps and renames: ``NAME.partial.h5``."""
    out = final_path(out)
    return out.with_name(out.stem + ".partial.h5")


# ---------------------------------------------------------------- checkpoints
class Checkpoints:
    """Restartable checkpoints of one target (see the protocol in :mod:`cases.runner`).

    A checkpoint is two files beside the result: ``PATH`` (a pickle: format,
    target key, generation, simulated time, wall seconds so far, the solver's
    state dict) and ``PATH.<gen>.h5`` (a copy of the result's ``.tmp`` file at the
    same instant, flushed). The copy is written first and the pickle renamed
    into place last, so a kill at any moment leaves the previous consistent
    generation. On resume the copy replaces the ``.tmp`` file and the writer is
    reopened on it (rows and snapshots written after the checkpoint are thereby
    dropped, and rewritten identically by the resumed run).
    """

    def __init__(self, path, interval_s: float | None = None, key: str = ""):
        self.path = Path(path)
        self.interval_s = float(interval_s) if interval_s else None
        self.key = key or os.environ.get("GRANBENCH_TARGET_KEY", "")
        self._last = time.monotonic()
        self._meta = None

    # -- state on disk
    def _h5(self, gen: int) -> Path:
        return self.path.with_name(f"{self.path.name}.{gen}.h5")

    def meta(self) -> dict | None:
        """The last checkpoint's pickle (state included), or None if there is none usable."""
        if self._meta is not None:
            return self._meta
        try:
            with open(self.path, "rb") as f:
                m = pickle.load(f)
        except (OSError, EOFError, pickle.UnpicklingError, AttributeError, ValueError):
            return None
        if not isinstance(m, dict) or m.get("format") != CHECKPOINT_FORMAT:
            return None
        if self.key and m.get("key") and m["key"] != self.key:
            return None
        if not self._h5(m["generation"]).exists():
            return None
        if "state_file" in m and not self.path.with_name(m["state_file"]).exists():
            return None
        self._meta = m
        return m

    def exists(self) -> bool:
        return self.meta() is not None

    def remove(self):
        for p in self.path.parent.glob(self.path.name + "*"):
            p.unlink(missing_ok=True)
        self._meta = None

    # -- saving
    def due(self) -> bool:
        return self.interval_s is not None and time.monotonic() - self._last >= self.interval_s

    def _state_file(self, gen: int) -> Path:
        return self.path.with_name(f"{self.path.name}.{gen}.state.npz")

    def save(self, writer: ResultWriter, state, sim_t: float | None = None):
        """Write a checkpoint now: the solver's full state + the result file so far.

        ``state`` is either a picklable dict, or a function ``f(path)`` that writes the
        solver's own state file at ``path`` (a name ending in ``.npz``; e.g. the solvers'
        ``save_state(sim, path, extra)``)."""
        writer.flush()
        old = self.meta() if self.path.exists() else None
        gen = (old["generation"] + 1) if old else 0
        meta = {"format": CHECKPOINT_FORMAT, "key": self.key, "generation": gen, "sim_t": sim_t,
                "wall_s": writer.wall_seconds, "saved_at": time.time()}
        if callable(state):
            sf = self._state_file(gen)
            state(str(sf))
            if not sf.exists():
                raise FileNotFoundError(f"the checkpoint state function wrote nothing at {sf}")
            meta["state_file"] = sf.name
        else:
            meta["state"] = state
        h5 = self._h5(gen)
        part = h5.with_name(h5.name + ".part")
        shutil.copyfile(writer.tmp, part)
        os.replace(part, h5)
        ppart = self.path.with_name(self.path.name + ".part")
        with open(ppart, "wb") as f:
            pickle.dump(meta, f, protocol=pickle.HIGHEST_PROTOCOL)
            f.flush()
            os.fsync(f.fileno())
        os.replace(ppart, self.path)
        self._meta = meta
        keep = f"{self.path.name}.{gen}."
        for p in self.path.parent.glob(self.path.name + ".*"):
            if not p.name.startswith(keep) and p != self.path:
                p.unlink(missing_ok=True)
        self._last = time.monotonic()

    def maybe_save(self, writer: ResultWriter, state_fn, sim_t: float | None = None) -> bool:
        """Save if the interval has passed. ``state_fn()`` → state dict, or ``state_fn(path)`` writes
        the solver's state file; either is only called then."""
        if not self.due():
            return False
        try:
            nargs = len(inspect.signature(state_fn).parameters)
        except (TypeError, ValueError):
            nargs = 0
        self.save(writer, state_fn if nargs >= 1 else state_fn(), sim_t)
        return True

    # -- resuming
    def resume(self, out_path) -> tuple[dict | Path, ResultWriter] | None:
        """(solver state, writer reopened on the checkpointed file) or None if there is no checkpoint.
        The state is the dict that was saved, or the Path of the state file the solver wrote."""
        m = self.meta()
        if m is None:
            return None
        out = final_path(out_path)
        tmp = tmp_path(out)
        incomplete_path(out).unlink(missing_ok=True)
        shutil.copyfile(self._h5(m["generation"]), tmp)
        self._last = time.monotonic()
        state = self.path.with_name(m["state_file"]) if "state_file" in m else m["state"]
        return state, _reopen_writer(out, tmp, m.get("wall_s", 0.0))


def _reopen_writer(out: Path, tmp: Path, wall_s: float) -> ResultWriter:
    """A ResultWriter continuing an existing ``.tmp`` file."""
    return ResultWriter.reopen(out, tmp, wall_s)


# ---------------------------------------------------------------- running
def _progress_printer():
    state = {"last": 0.0, "t0": None, "sim0": 0.0}

    def progress(sim_t, end_t, steps, steps_per_s):
        now = time.time()
        if state["t0"] is None or sim_t < state["sim0"]:  # first call, or preparation → run phase
            state["t0"], state["sim0"] = now, sim_t
        if now - state["last"] < 0.5 and sim_t < end_t:
            return
        state["last"] = now
        rate = (sim_t - state["sim0"]) / max(now - state["t0"], 1e-9)
        eta = (end_t - sim_t) / rate if rate > 0 else float("inf")
        print(f"progress sim_t={sim_t:.6g} end_t={end_t:.6g} steps={int(steps)} "
              f"steps_per_s={float(steps_per_s or 0.0):.6g} eta_s={eta:.4g}", flush=True)

    return progress


def _die_with_parent():
    """Linux: get SIGTERM when the runner dies (no orphan keeps writing a target)."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _accepts(fn, name: str) -> bool:
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False
    return name in params or any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cases.worker", description=__doc__)
    ap.add_argument("--case", required=True)
    ap.add_argument("--solver", required=True, choices=("dem", "mpm"))
    ap.add_argument("--out", required=True)
    ap.add_argument("--key", default="")
    ap.add_argument("--set", action="append", default=[], dest="overrides")
    ap.add_argument("--checkpoint", default=None, help="checkpoint file of this target")
    ap.add_argument("--checkpoint-interval", type=float, default=None, help="wall seconds between checkpoints")
    ap.add_argument("--stamp-json", default="{}", help="extra root attributes for the result (JSON object)")
    a = ap.parse_args(argv)
    _die_with_parent()
    try:
        case = load_case(a.case, a.overrides)
    except CaseError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    os.environ["GRANBENCH_WORKER_SOLVER"] = a.solver
    os.environ["GRANBENCH_TARGET_KEY"] = a.key
    modname = solver_module_name(a.solver)
    solver = importlib.import_module(modname)
    out = final_path(a.out)
    work = partial_path(out)
    kwargs = {"progress": _progress_printer()}
    ck = None
    if a.checkpoint:
        if _accepts(solver.run, "checkpoint_path") and _accepts(solver.run, "checkpoint_interval_s"):
            ck = Checkpoints(a.checkpoint, a.checkpoint_interval, a.key)
            resume = ck.exists()
            if not resume:
                ck.remove()  # unusable leftovers (other format, other key, missing copy)
            kwargs.update(checkpoint_path=str(ck.path), checkpoint_interval_s=a.checkpoint_interval)
            if _accepts(solver.run, "resume"):
                kwargs["resume"] = resume
            if resume:
                m = ck.meta()
                print(f"resuming from checkpoint {ck.path.name} (generation {m['generation']}, "
                      f"sim_t = {m.get('sim_t')})", flush=True)
        else:
            print(f"note: {modname}.run does not take checkpoint_path/checkpoint_interval_s; "
                  "this run cannot be resumed", flush=True)
    try:
        path = solver.run(case, str(work), **kwargs)
    except Exception as e:  # noqa: BLE001 — a blow-up is reported, anything else re-raised
        if type(e).__name__.endswith("BlowUp"):
            print(f"error: the {a.solver} run stopped: {type(e).__name__}: {e}", file=sys.stderr, flush=True)
            bad = incomplete_path(work)
            if bad.exists():
                os.replace(bad, incomplete_path(out))
            return 3
        raise
    path = final_path(path) if path else work
    with h5py.File(path, "a") as f:
        if not bool(f.attrs.get("completed", False)):
            print(f"error: {modname}.run returned an incomplete result ({f.attrs.get('failure', '')})",
                  file=sys.stderr, flush=True)
            completed = False
        else:
            completed = True
            if a.key:
                f.attrs["target_key"] = a.key
            for k, v in json.loads(a.stamp_json).items():
                f.attrs[k] = v if isinstance(v, (str, int, float, bool)) else json.dumps(v)
            f.attrs["target_module"] = modname
    if not completed:
        os.replace(path, incomplete_path(out))
        return 1
    os.replace(path, out)
    if ck is not None:
        ck.remove()
    print(f"wrote {out}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
