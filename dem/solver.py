"""DEM solver entry point: case → prepared sample → release → result file.

``run(case, out_path, progress=None)`` builds the walls of the chute frame
(DESIGN.md §2), prepares the sample (random placement + settling, cached; or a
single sphere for the bounce case), releases it at t = 0 (gate removed and
gravity tilted, or a uniform initial velocity), steps the system with velocity
Verlet and writes one result file through :class:`cases.results.ResultWriter`.

Output conventions: wall forces are the force BY the grains ON each wall, as the
impulse over each output interval divided by its length (the row at t = 0 holds
the instantaneous force); the retaining-wall pressure per height bin likewise
(normal force impulse / interval / bin area). The contact convention (normal
force clamped at zero, restitution ``cases.derived.restitution_clamped``) is
written into the result file's attributes.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path

import numpy as np

from cases.derived import G, bulk_density, dem_time_step
from cases.results import OutputSchedule, ResultWriter

from . import __version__, packing
from .system import DemBlowUp, Health, System, Wall  # noqa: F401  (DemBlowUp is part of the API)

CONTACT_CONVENTION = ("linear spring-dashpot, normal force clamped at zero (contact ends when it returns to "
                      "zero; e = cases.derived.restitution_clamped(beta)); tangential incremental spring with "
                      "history rotated into the tangent plane, dashpot, Coulomb cap (spring rescaled to the cap); "
                      "walls: same law with m_eff = m; no rolling resistance")

WALL_NAMES = ("base", "lateral_left", "lateral_right", "retaining", "gate", "back")


# ------------------------------------------------------------------ set-up
def time_step(case):
    """(dt, reason, stability bound) from cases.derived.dem_time_step."""
    nd = case.numerics.dem
    return dem_time_step(case.material, case.contact, nd.dt_safety, nd.dt_s)


def chute_walls(case, gate=True):
    """Walls of the chute frame; the retaining wall is a panel y ∈ ±W/2, z ∈ [0, h]."""
    g, m = case.geometry, case.material
    W = g.chute_width_m
    walls = [
        Wall("base", (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), m.friction_base),
        Wall("lateral_left", (0.0, -W / 2, 0.0), (0.0, 1.0, 0.0), m.friction_lateral),
        Wall("lateral_right", (0.0, W / 2, 0.0), (0.0, -1.0, 0.0), m.friction_lateral),
    ]
    if g.retaining_wall:
        walls.append(Wall("retaining", (g.wall_x_m, 0.0, 0.0), (-1.0, 0.0, 0.0), m.friction_wall,
                          u=(0.0, 1.0, 0.0), v=(0.0, 0.0, 1.0), umin=-W / 2, umax=W / 2,
                          vmin=0.0, vmax=g.wall_height_m))
    walls.append(Wall("gate", (g.gate_x_m, 0.0, 0.0), (-1.0, 0.0, 0.0), 0.0, active=gate))
    walls.append(Wall("back", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 0.0))
    return walls


def domain_bounds(case):
    """Particles outside leave the domain (mass counted lost): past the chute end,
    outside the lateral walls, below the base or far above it."""
    g, m = case.geometry, case.material
    W, d = g.chute_width_m, m.d_max_m
    lo = np.array([-d, -W / 2 - d, -d])
    hi = np.array([g.chute_length_m, W / 2 + d, max(2.0, 10.0 * g.sample_height_m)])
    return lo, hi


def _system(case, pos, radius, walls, gravity, dt, vel=None, omega=None, fixed=None, history=None):
    c, m = case.contact, case.material
    nd = case.numerics.dem
    pw = [w.name for w in walls].index("retaining") if case.geometry.retaining_wall else None
    return System(pos, radius, density=m.grain_density_kg_m3, kn=c.kn_N_m, ks=c.ks_N_m, beta=c.damping_ratio,
                  mu=c.friction, walls=walls, gravity=gravity, dt=dt, skin=nd.skin_fraction * m.d_max_m,
                  vel=vel, omega=omega, pressure_wall=pw, nbins=case.output.wall_pressure_bins if pw is not None else 0,
                  bounds=domain_bounds(case), health=Health(nd.max_overlap_fraction, 100.0),
                  rolling_friction=c.rolling_friction, fixed=fixed, history=history)


# ------------------------------------------------------------------ preparation
def prepare_random_settle(case, dt, log=print, progress=None):
    """Settled packing behind the gate (cached). Returns (pos, radius, vel, omega, history, info);
    ``history`` carries the settled contact springs over to the released system."""
    g, m, c, p = case.geometry, case.material, case.contact, case.preparation
    nd = case.numerics.dem
    inputs = dict(gate_x=g.gate_x_m, W=g.chute_width_m, H=g.sample_height_m, material=dataclasses.asdict(m),
                  contact=dataclasses.asdict(c), ke=p.settle_ke_per_mass_J_kg, tmax=p.settle_max_time_s,
                  seed=case.run.seed, dt=dt, skin=nd.skin_fraction, G=G)
    key = packing.cache_key(inputs)
    hit = packing.load_cached(key)
    if hit is not None:
        info = dict(hit["meta"], cached=True, cache_key=key)
        log(f"packing: cached {key} ({info['n']} grains, height {info['height_m']:.4f} m, "
            f"porosity {info['porosity']:.3f})")
        hist = (hit["pstart"], hit["pair_j"], hit["hist"], hit["whist"])
        return hit["pos"], hit["radius"], hit["vel"], hit["omega"], hist, info
    t0 = time.perf_counter()
    rng = np.random.default_rng(case.run.seed)
    W, L, H = g.chute_width_m, g.gate_x_m, g.sample_height_m
    target = bulk_density(m.grain_density_kg_m3, m.porosity) * L * W * H
    d = packing.draw_diameters(rng, target, m.d_min_m, m.d_max_m, m.size_distribution, m.grain_density_kg_m3)
    v_solid = float(np.sum(math.pi * d ** 3 / 6))
    # loose random placement: a box extended upwards to a solid fraction of 0.25
    h_place = max(H, v_solid / (0.25 * L * W))
    pos, rad = packing.place_random(rng, d / 2, (0.0, -W / 2, 0.0), (L, W / 2, h_place))
    sysm = _system(case, pos, rad, chute_walls(case, gate=True), (0.0, 0.0, -G), dt)
    t_fall = math.sqrt(2 * h_place / G)
    t_settle = packing.settle(sysm, p.settle_ke_per_mass_J_kg, min_time=t_fall, max_time=p.settle_max_time_s,
                              progress=progress)
    st = sysm.state
    if sysm.scalars["lost_count"]:
        raise RuntimeError(f"{sysm.scalars['lost_count']} grains left the sample box while settling")
    h = packing.surface_height(st["pos"], st["radius"], (0.0, -W / 2), (L, W / 2), m.d_max_m)
    porosity = 1.0 - v_solid / (L * W * h)
    info = dict(n=int(len(rad)), height_m=h, top_m=float((st["pos"][:, 2] + st["radius"]).max()),
                porosity=porosity, target_mass_kg=target, mass_kg=v_solid * m.grain_density_kg_m3,
                settle_time_s=t_settle, settle_steps=int(sysm.steps), placement_height_m=h_place,
                settle_wall_s=time.perf_counter() - t0, packing_version=packing.PACKING_VERSION)
    hist = sysm.history()
    packing.save_cached(key, info, pos=st["pos"], radius=st["radius"], vel=st["vel"], omega=st["omega"],
                        pstart=hist[0], pair_j=hist[1], hist=hist[2], whist=hist[3])
    log(f"packing: {info['n']} grains settled in {t_settle:.3f} s ({info['settle_wall_s']:.1f} s wall), "
        f"height {h:.4f} m (box {H} m), porosity {porosity:.3f} (target {m.porosity})")
    return (st["pos"].copy(), st["radius"].copy(), st["vel"].copy(), st["omega"].copy(), hist,
            dict(info, cached=False, cache_key=key))


def prepare_single_sphere(case):
    """One d50 sphere above the base plane (or above a fixed sphere of the same size)."""
    g, m, p = case.geometry, case.material, case.preparation
    r = m.d50_m / 2
    x0 = g.gate_x_m / 2
    if p.bounce_target == "sphere":
        pos = np.array([[x0, 0.0, r], [x0, 0.0, 3 * r + p.drop_height_m]])
        fixed = np.array([True, False])
    else:
        pos = np.array([[x0, 0.0, r + p.drop_height_m]])
        fixed = None
    return pos, np.full(len(pos), r), fixed


# ------------------------------------------------------------------ run
def run(case, out_path, progress=None, log=None, checkpoint_path=None, checkpoint_interval_s=None,
        resume=False):
    """Run the DEM model of ``case`` and write the result file; returns its path.

    ``progress(sim_time_s, end_time_s, steps, steps_per_s)`` is called about every
    0.5 s of wall time. Raises :class:`DemBlowUp` (file closed as incomplete) on
    NaN, an overlap beyond ``numerics.dem.max_overlap_fraction`` or an absurd speed.
    Checkpoints follow the protocol of :mod:`cases.runner` (``cases.worker.Checkpoints``):
    the full loop state (:func:`save_state`) plus the output schedule and the running peak.
    """
    import numba

    log = log or (lambda *a: None)
    c, g, m, p, o = case.contact, case.geometry, case.material, case.preparation, case.output
    nd = case.numerics.dem
    if c.rolling_friction:
        raise NotImplementedError("DEM: rolling resistance is not implemented (contact.rolling_friction must be 0)")
    numba.set_num_threads(nd.threads or numba.config.NUMBA_NUM_THREADS)
    threads = numba.get_num_threads()
    dt, dt_reason, dt_bound = time_step(case)
    log(f"dt = {dt:.4g} s ({dt_reason}; stability bound {dt_bound:.4g} s), {threads} threads")
    wall_t0 = time.perf_counter()

    fixed = hist = None
    if p.dem == "random_settle":
        pos, rad, vel, om, hist, pack = prepare_random_settle(case, dt, log=log, progress=progress)
    elif p.dem == "single_sphere":
        pos, rad, fixed = prepare_single_sphere(case)
        vel, om = np.zeros_like(pos), np.zeros_like(pos)
        pack = dict(n=len(pos), single_sphere=True, target=p.bounce_target)
    else:
        raise ValueError(f"DEM: unknown preparation.dem {p.dem!r}")

    # ---- release at t = 0
    gate = p.dem == "random_settle" and p.release == "gate"
    walls = chute_walls(case, gate=False)
    if p.release == "velocity":
        vel = np.zeros_like(pos)
        vel[:, 0] = p.initial_velocity_m_s
        om = np.zeros_like(pos)
    sysm = _system(case, pos, rad, walls, g.gravity, dt, vel=vel, omega=om, fixed=fixed, history=hist)
    true_mass = m.grain_density_kg_m3 * 4.0 / 3.0 * math.pi * rad ** 3
    volume = 4.0 / 3.0 * math.pi * rad ** 3
    ids = np.arange(len(rad))
    W = g.chute_width_m
    nb = o.wall_pressure_bins if g.retaining_wall else 0
    edges = np.linspace(0.0, g.wall_height_m, nb + 1) if nb else None
    bin_area = W * g.wall_height_m / nb if nb else 1.0
    widx = {w.name: k for k, w in enumerate(walls)}
    numerics = dict(dataclasses.asdict(nd), threads_used=threads, dt_s=dt, dt_stability_bound_s=dt_bound,
                    skin_m=sysm.skin, integrator="velocity Verlet (dashpots at half-step velocities)",
                    neighbour_search="cell list + Verlet pair list, rebuilt at half-skin displacement",
                    nchunk=sysm.nchunk)
    sched = OutputSchedule(o.timeseries_interval_s, o.snapshot_interval_s, case.run.end_time_s)
    end = case.run.end_time_s

    def row(writer, instantaneous=False):
        imp, pimp, t_acc, ovl = sysm.take_wall_impulse()
        div = 1.0 if instantaneous else t_acc
        f = imp / div
        zero = np.zeros(3)
        kt, kr = sysm.kinetic_energy()
        st = sysm.state
        a = st["active"] & (st["inv_mass"] > 0)
        r = dict(time_s=sysm.time,
                 force_base_N=f[widx["base"]], force_lateral_left_N=f[widx["lateral_left"]],
                 force_lateral_right_N=f[widx["lateral_right"]],
                 force_retaining_N=f[widx["retaining"]] if "retaining" in widx else zero,
                 kinetic_energy_J=kt, kinetic_energy_rot_J=kr,
                 front_x_m=float((st["pos"][a, 0] + st["radius"][a]).max()) if a.any() else float("nan"),
                 mass_lost_kg=sysm.scalars["lost_mass"], max_overlap_ratio=ovl,
                 neighbour_rebuilds=sysm.scalars["rebuilds"], contacts=sysm.contacts_per_particle() * a.sum() / 2)
        if nb:
            r["wall_pressure_Pa"] = pimp / div / bin_area
        writer.append_timeseries(**r)
        return r

    def snapshot(writer):
        st = sysm.state
        a = st["active"]
        writer.write_snapshot(sysm.time, position_m=st["pos"][a], velocity_m_s=st["vel"][a],
                              mass_kg=true_mass[a], volume_m3=volume[a], radius_m=st["radius"][a],
                              angular_velocity_rad_s=st["omega"][a], id=ids[a])

    peak = (0.0, 0.0)
    ck = None
    writer = None
    if checkpoint_path:
        from cases.worker import Checkpoints
        ck = Checkpoints(checkpoint_path, checkpoint_interval_s)
        got = ck.resume(out_path) if resume else None
        if got:
            state_file, writer = got
            extra = load_state(sysm, state_file)
            sched.restore(extra["schedule"])
            peak = tuple(extra["peak"])
            log(f"resumed at t = {sysm.time:.6g} s (step {sysm.steps})")
    if writer is None:
        writer = ResultWriter(out_path, case=case, solver="dem", solver_version=__version__, numerics=numerics,
                              dt=dt, dt_reason=dt_reason, channel_width_m=W, wall_pressure_edges_m=edges,
                              extra=dict(packing=pack, contact_convention=CONTACT_CONVENTION,
                                         gate_removed_at_release=gate))
        # t = 0: instantaneous forces of the released state
        sysm.take_wall_impulse()
        sysm.compute_forces(dt_hist=0.0, acc_weight=1.0)
        sched.due(0.0)
        row(writer, instantaneous=True)
        snapshot(writer)
    with writer as w:
        t_last = time.perf_counter()
        s_last = 0
        loop_t0 = time.perf_counter()
        while sysm.time < end - 1e-9 * dt:
            t_next = min(sched.k_ts * sched.dt_ts, sched.k_snap * sched.dt_snap, end)
            nsteps = max(1, int(math.ceil((t_next - sysm.time) / dt - 1e-6)))
            sysm.step(nsteps)
            sysm.remove_outside()
            sysm.check_health()
            due_row, due_snap = sched.due(sysm.time)
            if due_row or sysm.time >= end - 1e-9 * dt:
                r = row(w)
                fr = float(r["force_retaining_N"][0])
                if fr > peak[0]:
                    peak = (fr, sysm.time)
            if due_snap:
                snapshot(w)
            w.set_steps(sysm.steps)
            if ck is not None:
                ck.maybe_save(w, lambda path: save_state(sysm, path, extra={"schedule": sched.state(),
                                                                           "peak": list(peak)}), sysm.time)
            now = time.perf_counter()
            if progress is not None and now - t_last > 0.5:
                progress(sysm.time, end, sysm.steps, (sysm.steps - s_last) / (now - t_last))
                t_last, s_last = now, sysm.steps
        loop_wall = time.perf_counter() - loop_t0
        attrs = dict(dem_particles=int(len(rad)), dem_threads=threads, dem_contact_convention=CONTACT_CONVENTION,
                     dem_packing=json.dumps(pack, default=float), dem_loop_wall_s=loop_wall,
                     dem_total_wall_s=time.perf_counter() - wall_t0,
                     dem_particle_steps_per_s=len(rad) * sysm.steps / max(loop_wall, 1e-9),
                     dem_mass_lost_kg=sysm.scalars["lost_mass"],
                     dem_peak_retaining_normal_force_N=peak[0], dem_peak_retaining_time_s=peak[1])
        path = w.close(completed=True, steps=sysm.steps, attrs=attrs)
    log(f"done: {sysm.steps} steps in {loop_wall:.1f} s ({attrs['dem_particle_steps_per_s']:.3g} particle-steps/s), "
        f"peak retaining-wall normal force {peak[0]:.3f} N at t = {peak[1]:.3f} s")
    return Path(path)


# ------------------------------------------------------------------ checkpoints
def save_state(system, path, extra=None):
    """Dump the loop state (arrays + scalars + walls' active flags) to ``path`` (.npz)."""
    st = system.state
    np.savez(path, scalars=json.dumps(dict(system.scalars, **(extra or {}))), **st)


def load_state(system, path):
    """Restore a state written by :func:`save_state` into a System built with the same
    case (same particles and walls); returns the extra scalars."""
    with np.load(path, allow_pickle=False) as z:
        for k in z.files:
            if k != "scalars":
                system.state[k] = z[k].copy()
        sc = json.loads(str(z["scalars"]))
    for k in list(system.scalars):
        system.scalars[k] = sc.pop(k)
    system.rebuild_gather()
    return sc
