"""Worker process: run one solver on one case and write one result file.

``python -m cases.worker --case SPEC --solver dem|mpm --out PATH [--key KEY] [--set k=v ...]``

Prints ``progress …`` lines (simulated time, steps/s, ETA) for the runner.
Exit status: 0 completed, 2 bad case, 3 solver stopped (blow-up), 1 other error.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time

import h5py

from .loader import CaseError, load_case


def _progress_printer():
    last = [0.0]

    def progress(sim_t, end_t, steps, steps_per_s):
        now = time.time()
        if now - last[0] < 0.5 and sim_t < end_t:
            return
        last[0] = now
        rate = sim_t / max(now - t0, 1e-9)
        eta = (end_t - sim_t) / rate if rate > 0 else float("inf")
        print(f"progress t = {sim_t:.4f} / {end_t:.4f} s, steps {steps}, {steps_per_s:,.0f} steps/s, "
              f"ETA {eta:.0f} s", flush=True)

    t0 = time.time()
    return progress


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cases.worker", description=__doc__)
    ap.add_argument("--case", required=True)
    ap.add_argument("--solver", required=True, choices=("dem", "mpm"))
    ap.add_argument("--out", required=True)
    ap.add_argument("--key", default="")
    ap.add_argument("--set", action="append", default=[], dest="overrides")
    a = ap.parse_args(argv)
    try:
        case = load_case(a.case, a.overrides)
    except CaseError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    solver = importlib.import_module(f"{a.solver}.solver")
    try:
        path = solver.run(case, a.out, progress=_progress_printer())
    except Exception as e:  # noqa: BLE001 — a blow-up is reported, anything else re-raised
        if type(e).__name__.endswith("BlowUp"):
            print(f"error: the {a.solver} run stopped: {e}", file=sys.stderr)
            return 3
        raise
    if a.key:
        with h5py.File(path, "a") as f:
            f.attrs["target_key"] = a.key
    print(f"wrote {path}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
