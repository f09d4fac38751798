"""Worker process: run one solver on one case through the run driver, write one result file.

``python -m granbench.cases.runner.worker --case SPEC --solver NAME --out PATH [--key KEY] [--set k=v ...]
[--case-json -|FILE --solver-hash HASH] [--checkpoint CKPT --checkpoint-interval S] [--stamp-json JSON]``

The runner passes the case it validated and keyed as its canonical JSON on
stdin (``--case-json -``) with the solver hash it computed: the worker rebuilds
the Case from that JSON (:func:`cases.loader.case_from_json`, the same
validation) and refuses (exit 2) when its ``solver_hash`` is not the expected
one, so it simulates exactly what was validated and hashed, whatever its
working directory (``--case`` then only names the case in messages). Without
``--case-json`` it loads ``--case`` itself (manual use).

The solver module comes from the registry (:mod:`cases.runner.solvers`); its
``make_model(case, log)`` builds the model and :func:`cases.driver.run` runs it.
The driver writes ``<out stem>.partial.h5`` (through ``….partial.h5.tmp``); the
worker then stamps the target attributes into that file and renames it to
``--out``, so a file under the target's name always carries its key.

Prints ``progress phase=… sim_t=… end_t=… steps=… steps_per_s=… eta_s=…`` lines
for the runner (at most two a second). Exit status: 0 completed, 2 bad case,
3 the run stopped (a :class:`cases.driver.BlowUp`: NaN, overlap, speed limit), 1
any other error (traceback in the log); a signal shows as a negative status in
the runner.
"""

from __future__ import annotations

import argparse
import ctypes
import importlib
import json
import os
import signal
import sys
import time
from pathlib import Path

import h5py

from .. import driver
from ..checkpoint import Checkpoints
from ..loader import CaseError, case_from_json, load_case
from ..results import final_path, incomplete_path
from .solvers import solver_module_name


def partial_path(out) -> Path:
    """Where the driver writes before the worker stamps and renames: ``NAME.partial.h5``."""
    out = final_path(out)
    return out.with_name(out.stem + ".partial.h5")


def _progress_printer():
    """progress(sim_t, end_t, steps, steps_per_s, phase) → one line at most every 0.5 s;
    the ETA is measured per phase (preparation, run)."""
    state = {"last": 0.0, "t0": None, "sim0": 0.0, "phase": None}

    def progress(sim_t, end_t, steps, steps_per_s, phase="run"):
        now = time.time()
        if state["t0"] is None or phase != state["phase"] or sim_t < state["sim0"]:
            state["t0"], state["sim0"], state["phase"] = now, sim_t, phase
        if now - state["last"] < 0.5 and sim_t < end_t:
            return
        state["last"] = now
        rate = (sim_t - state["sim0"]) / max(now - state["t0"], 1e-9)
        eta = (end_t - sim_t) / rate if rate > 0 else float("inf")
        print(f"progress phase={phase} sim_t={sim_t:.6g} end_t={end_t:.6g} steps={int(steps)} "
              f"steps_per_s={float(steps_per_s or 0.0):.6g} eta_s={eta:.4g}", flush=True)

    return progress


def _die_with_parent():
    """Linux: get SIGTERM when the runner dies (no orphan keeps writing a target)."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _log(msg: str):
    print(msg, flush=True)


def _load(a):
    """The Case to simulate: the canonical JSON the runner hands over, else ``--case`` loaded here."""
    if a.case_json is None:
        return load_case(a.case, a.overrides)
    src = a.case if a.case_json == "-" else a.case_json
    text = sys.stdin.read() if a.case_json == "-" else Path(a.case_json).read_text()
    case = case_from_json(text, src, a.overrides)
    have = case.solver_hash(a.solver)
    if a.solver_hash and have != a.solver_hash:
        raise CaseError(src, "solver_hash", have, f"the runner keyed {a.solver_hash} ({a.solver}): refusing "
                        "to simulate a case other than the one it validated")
    return case


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m granbench.cases.runner.worker", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", required=True)
    ap.add_argument("--solver", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--key", default="")
    ap.add_argument("--set", action="append", default=[], dest="overrides")
    ap.add_argument("--case-json", default=None, metavar="-|FILE",
                    help="the canonical case JSON to simulate ('-': read it from stdin)")
    ap.add_argument("--solver-hash", default="", help="the case's expected solver hash (with --case-json)")
    ap.add_argument("--checkpoint", default=None, help="checkpoint file of this target")
    ap.add_argument("--checkpoint-interval", type=float, default=None, help="wall seconds between checkpoints")
    ap.add_argument("--stamp-json", default="{}", help="extra root attributes for the result (JSON object)")
    a = ap.parse_args(argv)
    _die_with_parent()
    try:
        case = _load(a)
    except CaseError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    os.environ["GRANBENCH_WORKER_SOLVER"] = a.solver
    modname = solver_module_name(a.solver)
    solver = importlib.import_module(modname)
    out = final_path(a.out)
    work = partial_path(out)
    ck = None
    resume = False
    if a.checkpoint:
        ck = Checkpoints(a.checkpoint, a.checkpoint_interval, a.key)
        resume = ck.exists()
        if resume:
            m = ck.meta()
            print(f"resuming from checkpoint {ck.path.name} (generation {m['generation']}, "
                  f"sim_t = {m.get('sim_t')})", flush=True)
        else:
            ck.remove()  # unusable leftovers (other format, other key, missing files)
    try:
        model = solver.make_model(case, log=_log)
        path = driver.run(model, case, work, progress=_progress_printer(), log=_log, checkpoints=ck,
                          resume=resume)
    except BaseException as e:
        # the driver kept what was written as <partial>.incomplete.h5: give it the target's name
        bad = incomplete_path(work)
        if bad.exists():
            os.replace(bad, incomplete_path(out))
        if isinstance(e, driver.BlowUp):
            print(f"error: the {a.solver} run stopped: {type(e).__name__}: {e}", file=sys.stderr, flush=True)
            return 3
        raise
    with h5py.File(path, "a") as f:
        if a.key:
            f.attrs["target_key"] = a.key
        for k, v in json.loads(a.stamp_json).items():
            f.attrs[k] = v if isinstance(v, (str, int, float, bool)) else json.dumps(v)
        f.attrs["target_module"] = modname
    os.replace(path, out)
    if ck is not None:
        ck.remove()
    print(f"wrote {out}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
