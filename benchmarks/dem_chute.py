"""DEM benchmark: the flowing chute — what a chute run costs, neighbour rebuilds included.

The workload is the flow phase of a library chute case (default ``chute_40``, full
size: 5 005 grains): the case's own settled packing (cached by the solver in
``.cache/dem_packings``; the first call settles it, about a minute), released at
t = 0 exactly as ``granbench run`` does (gate removed, gravity tilted), then a fixed
number of steps after release (default 40 000 steps = 0.25 s of flow at the case's
dt) timed as one window. Every repeat starts again from the released packing, so
the windows do the same work. Printed: particle-steps per second (median, min,
max over the repeats), per CPU-second, neighbour rebuilds per 1 000 steps and
contacts per particle at the end of the window.

    granbench bench dem-chute [--case chute_40] [--steps 40000] [--threads 2] [--repeat 3] [--busy 1] [--json]
"""

from __future__ import annotations

import argparse
import json
import resource
import time

from ._args import busy_count, repeat_count, step_count, step_count0, thread_count, window_seconds
from .harness import add_common_arguments, busy, load_avg, summarize


def _released_model(case):
    from granbench.dem.solver import make_model
    m = make_model(case)
    m.prepare(None, False)
    m.release()
    return m


def run_bench(case_spec="chute_40", steps=40000, threads=0, repeat=1, busy_k=0, json_out=False, log=print):
    import numba

    from granbench.cases.loader import load_case
    ov = [f"numerics.dem.threads={int(threads)}"] if threads else []
    case = load_case(case_spec, ov)
    t0 = time.perf_counter()
    m = _released_model(case)                     # settles (or loads the cached packing), compiles
    m.sysm.step(3)
    t_setup = time.perf_counter() - t0
    n = len(m.rad)
    wins = []
    load0 = load_avg()
    with busy(busy_k):
        for _ in range(int(repeat)):
            m = _released_model(case)
            s = m.sysm
            r0 = s.scalars["rebuilds"]
            c0, w0 = time.process_time(), time.perf_counter()
            s.step(int(steps))
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            wins.append({"wall_s": wall, "cpu_s": cpu, "rate": n * steps / wall, "rate_cpu": n * steps / max(cpu, 1e-9),
                         "rebuilds_per_1000_steps": 1000.0 * (s.scalars["rebuilds"] - r0) / steps,
                         "contacts_per_particle": s.contacts_per_particle()})
    stat = summarize([w["rate"] for w in wins])
    res = {"workload": "dem-chute", "case": case.label, "n": int(n), "steps": int(steps),
           "simulated_s": steps * m.dt, "dt_s": m.dt, "threads": int(numba.get_num_threads()),
           "threading_layer": numba.threading_layer(), "busy": int(busy_k),
           "particle_steps_per_s": stat["median"], "particle_steps_per_s_min": stat["min"],
           "particle_steps_per_s_max": stat["max"],
           "particle_steps_per_cpu_s": summarize([w["rate_cpu"] for w in wins])["median"],
           "rebuilds_per_1000_steps": summarize([w["rebuilds_per_1000_steps"] for w in wins])["median"],
           "contacts_per_particle": wins[-1]["contacts_per_particle"], "windows": wins,
           "setup_s": t_setup, "load_avg_1min": max(load0, load_avg()),
           "peak_rss_MiB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}
    if json_out:
        print(json.dumps(res))
    else:
        log(f"dem-chute {case.label} n={n} steps={steps} ({res['simulated_s']:.3g} s of flow) threads={res['threads']} "
            f"layer={res['threading_layer']} busy={busy_k}: {stat['median']:.3e} particle-steps/s median of "
            f"{stat['n']} (min {stat['min']:.3e}, max {stat['max']:.3e}; {res['particle_steps_per_cpu_s']:.3e} per "
            f"CPU-s; {wins[-1]['wall_s']:.1f} s a window, load {res['load_avg_1min']:.1f}), rebuilds/1000 steps "
            f"{res['rebuilds_per_1000_steps']:.2f}, contacts/particle {res['contacts_per_particle']:.2f}, "
            f"setup {t_setup:.1f} s, peak RSS {res['peak_rss_MiB']:.0f} MiB")
    return res


PHASES = ("kick + drift", "neighbour rebuild", "pair forces", "walls, gravity, gather", "kick")


def phase_profile(system, steps: int) -> dict:
    """Where a DEM step's time goes: ``steps`` steps driven kernel by kernel
    (:meth:`dem.system.System.step_python`, the same compiled kernels as the fused driver, one
    call each), each kernel timed with ``time.perf_counter``. Returns phase → seconds per step
    (:data:`PHASES`) plus "total". The fused driver (:func:`dem.stepper.advance`) does the kick
    inside the gather pass, so "kick" is what that fusion saves; Python's call overhead (a few µs
    per call) is inside each phase."""
    from granbench.dem import accumulate, integrate, pairs
    acc = dict.fromkeys(PHASES, 0.0)

    def timed(name, f):
        def g(*a, **k):
            t0 = time.perf_counter()
            out = f(*a, **k)
            acc[name] += time.perf_counter() - t0
            return out
        return g

    saved = [(integrate, "kick_drift"), (integrate, "kick"), (pairs, "pair_forces"), (accumulate, "gather")]
    orig = {(mod, name): getattr(mod, name) for mod, name in saved}
    rebuild = system.rebuild
    try:
        integrate.kick_drift = timed("kick + drift", orig[(integrate, "kick_drift")])
        integrate.kick = timed("kick", orig[(integrate, "kick")])
        pairs.pair_forces = timed("pair forces", orig[(pairs, "pair_forces")])
        accumulate.gather = timed("walls, gravity, gather", orig[(accumulate, "gather")])
        system.rebuild = timed("neighbour rebuild", rebuild)
        t0 = time.perf_counter()
        system.step_python(int(steps))
        total = time.perf_counter() - t0
    finally:
        for (mod, name), f in orig.items():
            setattr(mod, name, f)
        del system.rebuild
    out = {k: v / steps for k, v in acc.items()}
    out["total"] = total / steps
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(prog="granbench bench dem-chute", description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="chute_40", help="library chute case or .toml (default chute_40, full size)")
    ap.add_argument("--steps", type=step_count, default=40000, help="steps after release timed (default 40000)")
    ap.add_argument("--threads", type=thread_count, default=0, help="numba threads (0 = all cores)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--profile", type=step_count0, default=0, metavar="STEPS",
                    help="instead of the timed windows: drive STEPS steps after release kernel by kernel and print "
                         "the time per step of each phase (kick+drift, rebuild, pair forces, walls+gather, kick)")
    add_common_arguments(ap, repeat_count, busy_count, window_seconds, seconds=False)
    a = ap.parse_args(argv)
    if a.profile:
        import numba

        from granbench.cases.loader import load_case
        case = load_case(a.case, [f"numerics.dem.threads={a.threads}"] if a.threads else [])
        m = _released_model(case)
        m.sysm.step_python(3)                       # compile the kernels outside the timing
        m = _released_model(case)
        prof = phase_profile(m.sysm, a.profile)
        if a.json:
            print(json.dumps({"workload": "dem-chute-profile", "case": case.label, "steps": a.profile,
                              "threads": int(numba.get_num_threads()), "s_per_step": prof}))
        else:
            tot = prof["total"]
            print(f"dem-chute profile {case.label} n={len(m.rad)} steps={a.profile} threads="
                  f"{numba.get_num_threads()}: {tot * 1e3:.3f} ms/step kernel by kernel "
                  f"({len(m.rad) / tot:.3e} particle-steps/s)")
            for k in PHASES:
                print(f"  {k:<24s} {prof[k] * 1e3:8.4f} ms/step  {100 * prof[k] / tot:5.1f} %")
            rest = tot - sum(prof[k] for k in PHASES)
            print(f"  {'other (Python, checks)':<24s} {rest * 1e3:8.4f} ms/step  {100 * rest / tot:5.1f} %")
        return 0
    run_bench(a.case, a.steps, a.threads, a.repeat, a.busy, a.json)
    return 0
