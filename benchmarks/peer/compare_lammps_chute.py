"""LAMMPS and our DEM on the same granular chute, side by side: rates, their ratio, and the KE check.

One command (issue 26 item 4): the workload of :mod:`benchmarks.peer.lammps_chute` (32 000 spheres,
the flowing Bagnold start by default) is run by LAMMPS (when ``lmp`` is on PATH; Debian's ``lammps``)
for ``--startup`` steps then ``--repeat`` segments of ``--steps`` steps, each segment a timed window
("Loop time"), and by ``granbench bench dem-lammps-chute`` over the same steps (start-up, then
windows of the same length). Printed: each code's particle-steps/s (median of the windows), ours /
LAMMPS's, and the mean translational KE per flowing sphere over the windows (LAMMPS's thermo ``ke``
/ 31 088, ours ½ Σ m v² / 31 088, both sampled every ``--thermo`` steps) with their relative
difference (the physics check: within 5 %). LAMMPS runs with ``limit_damping`` by default (its
normal force clamped at zero, as ours: benchmarks/peer/README.md item 1); ``--no-limit-damping`` runs
bench/in.chute's law as published. The 1-min load average before and after is printed: on a shared
machine the rates are not comparable unless it is below the core count.

    python -m granbench.benchmarks.peer.compare_lammps_chute [--threads 1 --ranks 1] [--startup 20000]
        [--steps 5000] [--repeat 3] [--folder F] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path

from . import lammps_chute as lc


def lammps_part(workload, folder, startup, steps, repeat, thermo=500, ranks=1, limit_damping=True, log=print):
    """LAMMPS on ``workload``: {"rates", "rate", "ke_sphere_window", "ke_halves", "version", "log"}, or
    {"skipped": reason} when no LAMMPS executable is on PATH."""
    lmp = lc.find_lmp()
    if lmp is None:
        return {"skipped": "no LAMMPS executable on PATH (lmp, lmp_serial, lmp_mpi); Debian: apt-get install lammps"}
    segs = [int(startup)] + [int(steps)] * int(repeat)
    lc.write_lammps(workload, folder, segs, thermo, limit_damping=limit_damping)
    res = lc.run_lammps(folder, ranks=ranks, lmp=lmp, log_name=f"log.{ranks}r.lammps")
    rates = [r["particle_steps_per_s"] for r in res["runs"][1:]]
    ke = lc.steady_ke(res["thermo"], int(startup) + 1)
    out = {"rates": rates, "rate": statistics.median(rates), "startup_rate": res["runs"][0]["particle_steps_per_s"],
           "ke_sphere_window": ke["mean"], "ke_halves": (ke["first_half"], ke["second_half"]),
           "ke_series": list(zip(res["thermo"]["step"].astype(int).tolist(), res["thermo"]["ke_sphere"].tolist())),
           "version": res["version"], "command": res["command"], "log": res["log"], "ranks": int(ranks),
           "limit_damping": bool(limit_damping)}
    log(f"LAMMPS ({res['version']}, {ranks} rank(s), limit_damping {limit_damping}): windows "
        + ", ".join(f"{r:.4g}" for r in rates) + f" particle-steps/s, median {out['rate']:.4g} (start-up "
        f"{out['startup_rate']:.4g}); KE/sphere steps {startup}–{startup + repeat * steps}: {ke['mean']:.5g} "
        f"(halves {ke['first_half']:.5g} → {ke['second_half']:.5g})")
    return out


def compare(startup=20000, steps=5000, repeat=3, threads=1, ranks=1, thermo=500, seconds=5.0, folder=None,
            surface_velocity=10.5, seed=0, limit_damping=True, workload=None, log=print) -> dict:
    """Run both (LAMMPS first) and return {"lammps", "granbench", "ratio", "ke_rel_diff", "load"}."""
    from ..dem_lammps_chute import run_bench
    w = workload if workload is not None else lc.generate(seed=seed, surface_velocity=surface_velocity)
    load = [os.getloadavg()[0]]
    folder = Path(folder or tempfile.mkdtemp(prefix="lammps_chute_"))
    lmp = lammps_part(w, folder, startup, steps, repeat, thermo, ranks, limit_damping, log=log)
    if "skipped" in lmp:
        log(f"LAMMPS part skipped: {lmp['skipped']}")
    load.append(os.getloadavg()[0])
    ours = run_bench(startup, steps, threads, repeat, seconds, thermo, workload=w, log=log)
    load.append(os.getloadavg()[0])
    out = {"lammps": lmp, "granbench": {k: v for k, v in ours.items() if k != "windows"}, "load_avg_1min": load,
           "granbench_window_rates": [x["rate"] for x in ours["windows"]],
           "cpus": os.cpu_count()}
    want = (int(startup), int(startup) + int(repeat) * int(steps))
    if tuple(ours["ke_window_steps"]) != want:        # a window shorter than --seconds was grown (harness.window)
        log(f"note: our windows ran steps {ours['ke_window_steps'][0]}–{ours['ke_window_steps'][1]}, LAMMPS's "
            f"{want[0]}–{want[1]}: the KE windows differ (raise --steps or lower --seconds)")
    if "skipped" not in lmp:
        out["ratio"] = ours["particle_steps_per_s"] / lmp["rate"]
        out["ke_rel_diff"] = ours["ke_sphere_window"] / lmp["ke_sphere_window"] - 1.0
        log(f"rate: granbench {ours['particle_steps_per_s']:.4g} ({threads} thread(s)) / LAMMPS {lmp['rate']:.4g} "
            f"({ranks} rank(s)) = {out['ratio']:.3f}")
        log(f"KE per flowing sphere, steps {startup}–{startup + repeat * steps}: granbench "
            f"{ours['ke_sphere_window']:.5g}, LAMMPS {lmp['ke_sphere_window']:.5g}: {100 * out['ke_rel_diff']:+.2f} % "
            f"({'within' if abs(out['ke_rel_diff']) <= 0.05 else 'outside'} 5 %)")
    log(f"1-min load average before / between / after: {', '.join(f'{x:.2f}' for x in load)} on {os.cpu_count()} CPUs")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m granbench.benchmarks.peer.compare_lammps_chute",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--startup", type=int, default=20000, help="steps before the windows (default 20000)")
    ap.add_argument("--steps", type=int, default=5000, help="steps per timed window (default 5000)")
    ap.add_argument("--repeat", type=int, default=3, help="timed windows (default 3)")
    ap.add_argument("--threads", type=int, default=1, help="our numba threads (default 1)")
    ap.add_argument("--ranks", type=int, default=1, help="LAMMPS MPI ranks (default 1)")
    ap.add_argument("--thermo", type=int, default=500, help="KE sampled every N steps (default 500)")
    ap.add_argument("--seconds", type=float, default=5.0, help="our windows grown to at least this long (default 5)")
    ap.add_argument("--surface-velocity", type=float, default=10.5, help="Bagnold start (default 10.5; 0: rest)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--folder", default=None, help="LAMMPS's files and log (default: a new temporary folder)")
    ap.add_argument("--no-limit-damping", action="store_true", help="LAMMPS without limit_damping (bench/in.chute as published)")
    ap.add_argument("--tiny", action="store_true", help="the tiny test workload (192 spheres)")
    ap.add_argument("--json", action="store_true", help="also print the result as JSON")
    a = ap.parse_args(argv)
    w = lc.tiny(a.seed, a.surface_velocity) if a.tiny else None
    res = compare(a.startup, a.steps, a.repeat, a.threads, a.ranks, a.thermo, a.seconds, a.folder,
                  a.surface_velocity, a.seed, not a.no_limit_damping, workload=w)
    if a.json:
        print(json.dumps(res, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
