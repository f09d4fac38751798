"""DEM benchmark: LAMMPS's granular chute benchmark (bench/in.chute) run by our DEM (issue 26 item 4).

The workload is :mod:`benchmarks.peer.lammps_chute`'s: 32 000 monodisperse spheres (d = 1, m = 1),
912 of them a frozen rough base, 31 088 flowing, 40 × 20 periodic in x and y, Hookean with history
(kn = 2e5, kt = 2/7 kn, μ = 0.5, no tangential damping), gravity 1 at 26° (g = (sin 26°, 0,
−cos 26°), x down the slope), dt = 1e-4, skin 0.1 d; LAMMPS's lj units read as SI (d = 1 m, m = 1 kg,
g = 1 m/s², τ = 1 s). No walls: LAMMPS's z boundary is open (shrink-wrapped), the frozen layer is the
base. The law as close to gran/hooke/history as ours goes (benchmarks/peer/README.md): the normal
dashpot c_n = γn m_eff with m_eff = m/2 between flowing grains and m_eff = m against a base grain
(LAMMPS's freeze rule) — two grain materials, flowing 0 and base 1, with gn_pair on (0, 0) and
gn_base on (0, 1); base–base pairs are not listed (both fixed; LAMMPS's ``neigh_modify exclude``).

Start: the generator's flowing start (``--surface-velocity``, a Bagnold profile along +x, default
10.5: the 25 per flowing sphere of LAMMPS's data.chute), so the flow is dense from the first step;
``--startup`` steps are run (and timed, reported apart), then ``--repeat`` timed windows of
``--steps`` steps each (grown until a window lasts ``--seconds``). Printed: particle-steps/s (all
32 000 atoms × steps / wall s, as LAMMPS's "Loop time … with N atoms"), and the mean translational
KE per flowing sphere, ½ Σ m v² / 31 088 (LAMMPS's ``ke``/31 088, ``thermo_modify norm no``), sampled
every ``--thermo`` steps over the windows.

    granbench bench dem-lammps-chute [--startup 20000] [--steps 5000] [--repeat 3] [--threads 1] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from ._args import busy_count, repeat_count, step_count, step_count0, thread_count, window_seconds
from .harness import add_common_arguments, busy, load_avg, summarize, window

SURFACE_VELOCITY = 10.5


def contact_table(arr: dict) -> dict:
    """:func:`cases.derived.contact_parameters`' named (2, 2) arrays for material 0 (flowing) and 1
    (frozen base) from :func:`benchmarks.peer.lammps_chute.to_granbench_arrays`: k_n, k_s constant,
    gn = γn √(m_eff/k_n) with LAMMPS's m_eff (m/2 between flowing grains, m against the base)."""
    full = lambda v: np.full((2, 2), float(v))  # noqa: E731
    gn = np.array([[arr["gn_pair"], arr["gn_base"]], [arr["gn_base"], arr["gn_base"]]])
    return {"kn_c": full(arr["kn"]), "kn_m": full(0.0), "ks_c": full(arr["ks"]), "ks_m": full(0.0),
            "gn": gn, "gt": full(arr["gt"]), "mu": full(arr["mu"])}


def build(workload=None, surface_velocity=SURFACE_VELOCITY, seed=0, nchunk=None):
    """(System, workload): the chute as our DEM's :class:`dem.system.System` (periodic x and y, no
    walls, the base grains fixed and of material 1). ``workload``: a
    :class:`benchmarks.peer.lammps_chute.Workload` (default: the full-size one from ``seed`` with the
    Bagnold start of ``surface_velocity``)."""
    from granbench.dem.system import System

    from .peer import lammps_chute as lc
    w = workload if workload is not None else lc.generate(seed=seed, surface_velocity=surface_velocity)
    a = lc.to_granbench_arrays(w)
    s = System(a["pos"], a["radius"], density=lc.DENSITY, walls=[], gravity=a["gravity"], dt=a["dt"],
               skin=a["skin"], cpar=contact_table(a), mat=a["frozen"].astype(np.int64), vel=a["vel"],
               fixed=a["frozen"], periodic_x=(0.0, a["lx"]), periodic_y=(0.0, a["ly"]), nchunk=nchunk)
    return s, w


def ke_per_flowing_sphere(s) -> float:
    """½ Σ m v² over the movable grains / their number (LAMMPS's ke / 31 088)."""
    st = s.state
    a = st.active & (st.inv_mass > 0)
    return 0.5 * float(np.sum(st.mass[a] * np.einsum("ij,ij->i", st.vel[a], st.vel[a]))) / max(1, int(a.sum()))


def run_bench(startup=20000, steps=5000, threads=0, repeat=3, seconds=5.0, thermo=500, busy_k=0,
              surface_velocity=SURFACE_VELOCITY, seed=0, workload=None, json_out=False, log=print):
    """Start-up then ``repeat`` windows (harness.window: ``steps`` steps, grown to ``seconds``); returns
    the result dict: particle_steps_per_s (median window), the windows, the KE per flowing sphere
    series (every ``thermo`` steps from step 0) and its mean over the windows (``ke_sphere_window``)."""
    import numba
    if threads:
        numba.set_num_threads(int(threads))
    threads = numba.get_num_threads()
    t0 = time.perf_counter()
    s, w = build(workload, surface_velocity, seed)
    n = w.n
    series = [(0, ke_per_flowing_sphere(s))]

    def advance(k):
        """k steps in pieces of ``thermo``, the KE sampled after each (a return to Python per piece)."""
        while k > 0:
            m = min(k, thermo - s.steps % thermo)
            s.step(m)
            k -= m
            if s.steps % thermo == 0:
                series.append((int(s.steps), ke_per_flowing_sphere(s)))

    s.step(2)            # JIT or cache load of every kernel
    s_jit = time.perf_counter() - t0
    advance(thermo - s.steps % thermo)
    t1 = time.perf_counter()
    advance(max(0, int(startup) - s.steps))
    t_start = time.perf_counter() - t1
    start_rate = n * max(1, s.steps - thermo) / max(t_start, 1e-9)
    k_window0 = s.steps
    wins = []
    load0 = load_avg()
    with busy(busy_k):
        for _ in range(int(repeat)):
            r0, k0 = s.scalars["rebuilds"], s.steps
            win = window(advance, n, seconds, calls=steps)
            win.update(rate=win["units"] / win["wall_s"], rate_cpu=win["units"] / max(win["cpu_s"], 1e-9),
                       first_step=int(k0), last_step=int(s.steps),
                       rebuilds_per_1000_steps=1000.0 * (s.scalars["rebuilds"] - r0) / max(s.steps - k0, 1))
            wins.append(win)
    stat = summarize([x["rate"] for x in wins])
    ke_win = [v for k, v in series if k > k_window0]
    half = len(ke_win) // 2
    res = {
        "workload": "dem-lammps-chute", "n": int(n), "n_flow": int(w.n_flow), "threads": int(threads),
        "threading_layer": numba.threading_layer(), "busy": int(busy_k), "startup_steps": int(k_window0),
        "startup_particle_steps_per_s": start_rate, "jit_and_setup_s": s_jit,
        "particle_steps_per_s": stat["median"], "particle_steps_per_s_min": stat["min"],
        "particle_steps_per_s_max": stat["max"], "windows": wins,
        "ke_sphere_window": float(np.mean(ke_win)) if ke_win else float("nan"),
        "ke_sphere_halves": (float(np.mean(ke_win[:half])) if half else float("nan"),
                             float(np.mean(ke_win[half:])) if ke_win else float("nan")),
        "ke_window_steps": (int(k_window0), int(s.steps)), "ke_series": series,
        "contacts_per_particle": s.contacts_per_particle(), "load_avg_1min": max(load0, load_avg()),
        "surface_velocity": float(surface_velocity), "dt": s.dt,
    }
    if json_out:
        print(json.dumps(res))
    else:
        log(f"dem-lammps-chute n={n} ({w.n_flow} flowing) threads={threads} layer={res['threading_layer']} "
            f"busy={busy_k}: {stat['median']:.4g} particle-steps/s median of {stat['n']} window(s) of "
            f"{wins[-1]['calls']} steps ≥ {seconds:g} s (min {stat['min']:.4g}, max {stat['max']:.4g}; load "
            f"{res['load_avg_1min']:.1f}); start-up {k_window0} steps at {start_rate:.4g}; JIT/setup {s_jit:.1f} s")
        log(f"  KE per flowing sphere (½mv², lj) over steps {k_window0}–{s.steps}: {res['ke_sphere_window']:.5g} "
            f"(halves {res['ke_sphere_halves'][0]:.5g} → {res['ke_sphere_halves'][1]:.5g}); contacts/particle "
            f"{res['contacts_per_particle']:.2f}; rebuilds/1000 steps "
            f"{statistics.median(x['rebuilds_per_1000_steps'] for x in wins):.1f}")
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(prog="granbench bench dem-lammps-chute", description=__doc__.splitlines()[0])
    ap.add_argument("--startup", type=step_count0, default=20000, help="steps before the timed windows (default 20000)")
    ap.add_argument("--steps", type=step_count, default=5000,
                    help="steps of each timed window, grown until it lasts --seconds (default 5000)")
    ap.add_argument("--threads", type=thread_count, default=0, help="numba threads (0 = all cores)")
    ap.add_argument("--thermo", type=step_count, default=500, help="KE sampled every N steps (default 500)")
    ap.add_argument("--surface-velocity", type=float, default=SURFACE_VELOCITY,
                    help=f"Bagnold start's surface velocity (default {SURFACE_VELOCITY}; 0: from rest)")
    ap.add_argument("--seed", type=int, default=0, help="the generator's seed (default 0)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    add_common_arguments(ap, repeat_count, busy_count, window_seconds)
    ap.set_defaults(repeat=3)
    a = ap.parse_args(argv)
    run_bench(a.startup, a.steps, a.threads, a.repeat, a.seconds, a.thermo, a.busy, a.surface_velocity, a.seed,
              json_out=a.json)
    return 0
