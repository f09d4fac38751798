"""DEM benchmark: stepping a settled bed of N polydisperse spheres (issue 7).

N spheres, d uniform in [9.4, 18.8] mm, ρs 2650 kg/m³, kn 400 kN/m, ks 100 kN/m,
μ = tan 53°, β = 0.3 (no numerical damping), in a box with a square base of side
0.005·√N m (walls: base μ 0.466, sides μ 0.268 — the chute's values). dt =
0.05 × the smallest damped contact duration (the case default), skin 0.2 d_max.

Bed: up to 5 000 grains are poured from a loose jittered lattice and settled
under gravity (KE/m < 1e-4 J/kg). Larger N that are k²·n0 (n0 ≤ 5 000) are built
by tiling k×k copies of the settled n0 bed (its box side 0.005√n0 is exactly
1/k of the large box side; tiles touch at their walls, no overlap) and relaxing
them until KE/m < 1e-4 J/kg again; other N are settled directly. Settled beds are cached in
``.cache/dem_packings``. Then S steps are timed — stepping only; the JIT
compile (a warm-up of a few steps) is timed separately.

    python -m granbench.benchmarks.dem_bed --n 5000 --steps 200 [--threads T] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import sys
import time

import numpy as np

from ._args import busy_count, grain_count, repeat_count, step_count, thread_count, window_seconds
from .harness import add_common_arguments

D_MIN, D_MAX, RHO = 0.0094, 0.0188, 2650.0
KN, KS, BETA, MU = 400e3, 100e3, 0.3, math.tan(math.radians(53.0))
MU_BASE, MU_SIDE = 0.466, 0.268
G = 9.81
N_TILE_MAX = 5000


def _dt():
    from granbench.cases.derived import contact_duration
    m_min = RHO * math.pi * D_MIN ** 3 / 6
    return 0.05 * contact_duration(KN, m_min / 2, BETA)


def _system(pos, rad, side, vel=None, omega=None):
    from granbench.dem.system import System, box_walls
    return System(pos, rad, density=RHO, kn=KN, ks=KS, beta=BETA, mu=MU,
                  walls=box_walls((0, 0, 0), (side, side, 10.0), MU_BASE, MU_SIDE),
                  gravity=(0.0, 0.0, -G), dt=_dt(), skin=0.2 * D_MAX, vel=vel, omega=omega)


def settled_bed(n, seed=0, log=print):
    """(pos, radius, vel, omega, side) of a settled bed of n grains (cached)."""
    from granbench.dem import packing
    side = 0.005 * math.sqrt(n)
    key = packing.cache_key({"bench": "dem_bed", "n": n, "seed": seed, "dt": _dt(), "bed_version": 2})
    hit = packing.load_cached(key)
    if hit is not None:
        return hit["pos"], hit["radius"], hit["vel"], hit["omega"], side
    t0 = time.perf_counter()
    k = 1
    while n // (k * k) > N_TILE_MAX:
        k += 1
    if k > 1 and n % (k * k) == 0:
        n0 = n // (k * k)
        p0, r0, _, _, s0 = settled_bed(n0, seed, log)
        pos = np.concatenate([p0 + np.array([a * s0, b * s0, 0.0]) for a in range(k) for b in range(k)])
        rad = np.tile(r0, k * k)
        sysm = _system(pos, rad, side)
        packing.settle(sysm, 1e-4, min_time=0.02, max_time=0.5)
        how = f"tiled {k}x{k} from n={n0}, re-settled {sysm.time:.3f} s"
    else:
        rng = np.random.default_rng(seed)
        rad = rng.uniform(D_MIN, D_MAX, n) / 2
        a = 1.02 * D_MAX
        pos = packing.jittered_lattice(rng, rad, (0, 0, 0), (side, side, 0), a, 0.01 * D_MAX)
        sysm = _system(pos, rad, side)
        h0 = float(pos[:, 2].max())
        packing.settle(sysm, 1e-4, min_time=math.sqrt(2 * h0 / G), max_time=3.0)
        how = f"poured from a jittered lattice, settled {sysm.time:.3f} s"
    st = sysm.state
    log(f"bed n={n}: {how} in {time.perf_counter() - t0:.1f} s wall")
    packing.save_cached(key, {"n": n, "how": how}, pos=st.pos, radius=st.radius,
                        vel=st.vel, omega=st.omega)
    return st.pos.copy(), st.radius.copy(), st.vel.copy(), st.omega.copy(), side


def run_bench(n, steps, threads=0, json_out=False, log=print, driver="compiled", seconds=5.0, repeat=1, busy=0):
    """Time windows of at least ``seconds`` of a settled bed of ``n`` grains (each window
    starts at ``steps`` steps and doubles until it lasts ``seconds``); ``repeat`` windows,
    with ``busy`` competing processes holding a core each. Returns the result dict
    (``particle_steps_per_s`` is the median window; ``windows`` lists them all).

    ``driver``: "compiled" (dem.stepper, what the solver uses) or "python" (the
    earlier kernel-by-kernel loop, System.step_python, kept as the before figure)."""
    import numba

    from granbench.dem import THREADING_LAYER

    from .harness import busy as busy_load
    from .harness import load_avg, summarize, window
    if threads:
        numba.set_num_threads(int(threads))
    threads = numba.get_num_threads()
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    pos, rad, vel, om, side = settled_bed(n, log=(lambda *a: None) if json_out else log)
    t0 = time.perf_counter()
    s = _system(pos, rad, side, vel=vel, omega=om)
    stepf = s.step if driver == "compiled" else s.step_python
    s.step(3)                                   # JIT (or cache load) of every kernel
    stepf(3)
    t_jit = time.perf_counter() - t0
    wins = []
    load0 = load_avg()
    with busy_load(busy):
        for _ in range(int(repeat)):
            r0, k0 = s.scalars["rebuilds"], s.steps
            w = window(stepf, n, seconds, calls=steps)
            w.update(rate=w["units"] / w["wall_s"], rate_cpu=w["units"] / max(w["cpu_s"], 1e-9),
                     rebuilds_per_1000_steps=1000.0 * (s.scalars["rebuilds"] - r0) / max(s.steps - k0, 1))
            wins.append(w)
            steps = w["calls"]
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    stat = summarize([w["rate"] for w in wins])
    res = {
        "workload": "dem-bed", "n": int(n), "steps_per_window": int(wins[-1]["calls"]), "threads": int(threads),
        "threading_layer": numba.threading_layer(), "layer_requested": THREADING_LAYER, "driver": driver,
        "busy": int(busy), "particle_steps_per_s": stat["median"], "particle_steps_per_s_min": stat["min"],
        "particle_steps_per_s_max": stat["max"], "windows": wins,
        "particle_steps_per_cpu_s": summarize([w["rate_cpu"] for w in wins])["median"],
        "load_avg_1min": max(load0, load_avg()), "jit_and_setup_s": t_jit,
        "contacts_per_particle": s.contacts_per_particle(),
        "pairs_per_particle": s.state.pair_i.shape[0] / n,
        "rebuilds_per_1000_steps": summarize([w["rebuilds_per_1000_steps"] for w in wins])["median"],
        "state_bytes_per_particle": s.nbytes() / n,
        "peak_rss_MiB": rss1 / 1024.0,
        "peak_rss_growth_bytes_per_particle": (rss1 - rss0) * 1024.0 / n,
        "dt_s": s.dt,
    }
    if json_out:
        print(json.dumps(res))
    else:
        log(f"dem-bed n={n} threads={threads} layer={res['threading_layer']} busy={busy} driver={driver}: "
            f"{stat['median']:.3e} particle-steps/s median of {stat['n']} window(s) of "
            f"{wins[-1]['calls']} steps ≥ {seconds:g} s (min {stat['min']:.3e}, max {stat['max']:.3e}; "
            f"{res['particle_steps_per_cpu_s']:.3e} per CPU-s, load {res['load_avg_1min']:.1f}), "
            f"JIT/setup {t_jit:.2f} s, contacts/particle {res['contacts_per_particle']:.2f}, "
            f"rebuilds/1000 steps {res['rebuilds_per_1000_steps']:.2f}, "
            f"state {res['state_bytes_per_particle']:.0f} B/particle, peak RSS {res['peak_rss_MiB']:.0f} MiB")
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(prog="granbench bench dem-bed", description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=grain_count, default=20000, help="grains (default 20000)")
    ap.add_argument("--steps", type=step_count, default=200,
                    help="steps of the first timed window, doubled until it lasts --seconds (default 200)")
    ap.add_argument("--threads", type=thread_count, default=0, help="numba threads (0 = all cores)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--driver", choices=("compiled", "python"), default="compiled",
                    help="step loop: compiled driver (default) or the kernel-by-kernel Python loop")
    add_common_arguments(ap, repeat_count, busy_count, window_seconds)
    a = ap.parse_args(argv)
    run_bench(a.n, a.steps, a.threads, a.json, driver=a.driver, seconds=a.seconds, repeat=a.repeat, busy=a.busy)
    return 0


if __name__ == "__main__":
    sys.exit(main())
