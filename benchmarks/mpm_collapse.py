"""MPM benchmark: granular column collapse, particle-steps per second.

    python -m granbench.benchmarks.mpm_collapse --particles 40000 [--threads T] [--dim 2|3]
                                      [--steps S] [--warmup W] [--precision f64|f32] [--json]
    granbench bench mpm-collapse --particles N [--threads T] [--dim 2|3] [--json]

Workload: a column of aspect ratio 2 in geostatic stress (K0 = 1 - sin phi) (height = 2 x width; 3-D: square footprint of side
= width), phi = 30 deg, c = 0, psi = 0, E = 1 MPa, nu = 0.3, rho = 1500 kg/m^3, released
on a frictional base (mu = 0.4) against a smooth back wall; 2 points per cell per
direction (4 per cell in 2-D, 8 in 3-D); the Mohr-Coulomb return mapping on; APIC.
The cell size is 1 cm and the column size follows from N; the grid spans 4.5 column
widths (the runout of an a = 2 collapse) and 1.1 heights. The timed section is a fixed
number of steps after a warm-up (the warm-up's first step includes the kernel compile,
reported separately). dt is the CFL step at rest.
Peak memory: the process's peak resident set size (ru_maxrss). Also printed: particle-steps
per CPU-second of the process (all threads), a figure that other processes competing
for the cores do not change, and the 1-minute load average during the run.
"""
from __future__ import annotations

import argparse
import json
import math
import resource
import sys
import time

import numpy as np

from ._args import busy_count, point_count, repeat_count, step_count0, thread_count, window_seconds
from .harness import add_common_arguments, busy, load_avg, summarize, window


def setup(n_particles: int, dim: int):
    from granbench.mpm.sim import MpmSim, SimConfig, fill_box
    dx = 0.01
    ppc = 2
    per_cell = ppc ** dim
    if dim == 2:
        wc = max(2, int(round(math.sqrt(n_particles / per_cell / 2.0))))
        w, h = wc * dx, 2 * wc * dx
        lo, hi = (-dx, -dx), (4.5 * w, 1.1 * h)
        box = ((0.0, 0.0), (w, h))
        grav = (0.0, -9.81)
    else:
        wc = max(2, int(round((n_particles / per_cell / 2.0) ** (1.0 / 3.0))))
        w, h = wc * dx, 2 * wc * dx
        lo, hi = (-dx, -0.5 * w - dx, -dx), (4.5 * w, 0.5 * w + dx, 1.1 * h)
        box = ((0.0, -0.5 * w, 0.0), (w, 0.5 * w, h))
        grav = (0.0, 0.0, -9.81)
    E, nu, rho = 1e6, 0.3, 1500.0
    cfg = SimConfig(dim=dim, dx=dx, lo=lo, hi=hi, gravity=grav, density=rho, E=E, nu=nu,
                    phi=math.radians(30.0), psi=0.0, cohesion=0.0, plastic=True,
                    transfer="apic", mu_base=0.4, mu_back=0.0,
                    mu_lateral=0.0 if dim == 3 else None, lateral_half_width=0.5 * w)
    x, vol = fill_box(box[0], box[1], dx, ppc, dim=dim)
    sim = MpmSim(cfg, len(x))
    # geostatic initial stress, K0 = 1 - sin(phi)
    szz = -rho * 9.81 * (h - x[:, -1])
    sig = np.zeros((len(x), dim, dim))
    for d in range(dim - 1):
        sig[:, d, d] = (1.0 - math.sin(math.radians(30.0))) * szz
    sig[:, -1, -1] = szz
    sim.set_particles(x, vol, sig=sig, syy=(1.0 - math.sin(math.radians(30.0))) * szz)
    M = E * (1 - nu) / ((1 + nu) * (1 - 2 * nu))
    cp = math.sqrt(M / rho)
    sim.set_dt(0.4 * dx / cp)
    return sim, {"width_m": w, "height_m": h, "cells": sim.nn.tolist(), "dt_s": sim.dt}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="granbench bench mpm-collapse", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--particles", type=point_count, default=40000)
    ap.add_argument("--threads", type=thread_count, default=0, help="Taichi CPU threads (0 = all cores)")
    ap.add_argument("--dim", type=int, choices=(2, 3), default=2)
    ap.add_argument("--steps", type=step_count0, default=0,
                    help="steps of the first timed window, doubled until it lasts --seconds "
                         "(default: ~1e7 particle-steps, 50..400)")
    ap.add_argument("--warmup", type=step_count0, default=20)
    ap.add_argument("--precision", choices=("f64", "f32"), default="f64")
    ap.add_argument("--arch", choices=("cpu", "gpu"), default="cpu")
    ap.add_argument("--fast-math", action=argparse.BooleanOptionalAction, default=True,
                    help="Taichi's fast-math code generation (numerics.mpm.fast_math, default on); "
                         "--no-fast-math: IEEE arithmetic, the same bits on every x86-64 machine")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    add_common_arguments(ap, repeat_count, busy_count, window_seconds)
    a = ap.parse_args(argv)

    from granbench.mpm import runtime
    t0 = time.perf_counter()
    rt = runtime.init(a.arch, a.precision, a.threads or None, a.fast_math)
    t_init = time.perf_counter() - t0
    sim, info = setup(a.particles, a.dim)
    n = sim.n_particles
    t0 = time.perf_counter()
    sim.step(1)
    sim.read_stats()
    t_compile = time.perf_counter() - t0
    sim.step(max(0, a.warmup - 1))
    sim.read_stats()
    steps = a.steps or int(min(400, max(50, 1e7 / n)))

    def advance(k):  # the solver's own pattern: chunks of 64 steps, then a stats read
        done = 0
        while done < k:
            c = min(64, k - done)
            sim.step(c)
            sim.read_stats()
            done += c

    wins = []
    load0 = load_avg()
    with busy(a.busy):
        for _ in range(a.repeat):
            w = window(advance, n, a.seconds, calls=steps)
            wins.append(dict(w, rate=w["units"] / w["wall_s"], rate_cpu=w["units"] / max(w["cpu_s"], 1e-9)))
            steps = w["calls"]
    stat = summarize([w["rate"] for w in wins])
    last = wins[-1]
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    out = {
        "benchmark": "mpm-collapse", "particle_steps_per_s": stat["median"],
        "particle_steps_per_s_min": stat["min"], "particle_steps_per_s_max": stat["max"], "particles": n,
        "dim": a.dim, "steps": last["calls"], "threads": rt["threads"], "precision": a.precision,
        "fast_math": a.fast_math, "arch": a.arch, "seconds": last["wall_s"], "steps_per_s": last["calls"] / last["wall_s"],
        "cpu_s": last["cpu_s"], "particle_steps_per_cpu_s": summarize([w["rate_cpu"] for w in wins])["median"],
        "busy": a.busy, "windows": wins,
        "load_avg_1min": max(load0, load_avg()), "compile_s": t_compile, "init_s": t_init, "peak_rss_MB": peak_mb,
        "grid_nodes": info["cells"], "dt_s": info["dt_s"], "warmup_steps": a.warmup,
    }
    rate, elapsed, steps = stat["median"], last["wall_s"], last["calls"]
    if a.json:
        print(json.dumps(out))
    else:
        print(f"mpm-collapse dim={a.dim} particles={n} threads={rt['threads']} {a.precision}{' fast-math' if a.fast_math else ''} busy={a.busy}: "
              f"{rate:.3e} particle-steps/s median of {stat['n']} window(s) (min {stat['min']:.3e}, max "
              f"{stat['max']:.3e}; last: {steps} steps in {elapsed:.2f} s, "
              f"{steps / elapsed:.1f} steps/s); compile+first step {t_compile:.2f} s; "
              f"grid {info['cells']}; peak RSS {peak_mb:.0f} MB; "
              f"{out['particle_steps_per_cpu_s']:.3e} particle-steps per CPU-second; load {out['load_avg_1min']:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
