"""MPM solver entry point: a case in, one result file out.

``run(case, out_path, progress=None, checkpoint_path=None, checkpoint_interval_s=None,
resume=False) -> Path`` (checkpoint protocol of cases/runner.py)

Orchestration (plain Python around the kernels of ``mpm.kernels``):

1. Grid and points: a regular grid of spacing ``numerics.mpm.cell_size_m`` over the chute
   (x in [0, chute_length], z from the base to twice the taller of sample and wall; in
   3-D y over the slice width); the sample box x in [0, gate_x], z in [0, H] (3-D: the
   whole slice width) filled with ``particles_per_cell`` points per cell per direction.
   2-D is plane strain in x-z with the out-of-plane thickness ``slice_width_m`` carried
   by the point volumes, so forces are those on a slice of that width.
2. Preparation in the untilted frame, gravity (0, 0, -g), gate closed:
   ``geostatic``: s_zz = -rho g (H - z), s_xx = s_yy = K0 s_zz, K0 = 1 - sin(phi) (Jaky);
   ``settle``: zero initial stress, damped dynamics (grid viscous damping at twice the
   first-mode frequency of the sample column, i.e. critical for that mode) for five
   first-mode periods, then velocities zeroed.
3. Release at t = 0: gate removed, gravity tilted to g (sin th, 0, -cos th); for
   ``release = "velocity"`` every point gets the uniform +x velocity v0.
4. Time loop with adaptive dt (see ``time_step``), outputs through the shared
   ``cases.results.ResultWriter``.

Walls: base (mu_b), retaining wall (mu_w,r; a plate 2 cells thick at wall_x up to
wall_height), the back wall of the sample box at x = 0 (mu_w,r, the only wall
coefficient the case gives for a rigid wall), in 3-D the lateral walls of the slice
(smooth or mu_w,l per ``lateral_boundary``). The 2-D slice has no lateral walls to
touch: its lateral force is the plane-strain out-of-plane stress, -sum(s_yy V)/w on each
side. Points leaving the domain (past the chute end, above the grid, through the base)
are removed and their mass recorded.
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from cases import derived
from cases.results import OutputSchedule, ResultWriter, package_source_hash
from cases.worker import Checkpoints

from mpm import runtime
from mpm.boundary import BASE, LAT_LEFT, LAT_RIGHT, RETAINING

__all__ = ["run", "MpmBlowUp", "build", "time_step", "SOLVER_VERSION"]

SCHEME = {
    "update": "USL (stress updated with the new grid velocity gradient, after G2P)",
    "force": "MLS-MPM on quadratic B-splines (Hu et al. 2018)",
    "stress_rate": "Hughes-Winget rotation of the stress (objective)",
    "constitutive": "linear elastic - perfectly plastic Mohr-Coulomb, non-associated (psi), "
                    "principal-space return: plane / edge / apex",
    "contact": "grid-node Coulomb friction against rigid planes",
}


class MpmBlowUp(RuntimeError):
    """The run produced NaN or a point faster than numerics.mpm.max_speed_m_s."""


SOLVER_VERSION = f"0.1+{package_source_hash(Path(__file__).resolve().parent, 12)}"


def time_step(dx: float, c_p: float, v_max: float, cfl: float, dt_explicit: float | None = None):
    """(dt, reason, bound). bound = cfl dx / (c_p + v_max); an explicit dt above it is an
    error, never silently reduced."""
    bound = derived.mpm_cfl_dt(dx, c_p, v_max, cfl)
    if dt_explicit is not None:
        if dt_explicit > bound:
            raise ValueError(
                f"numerics.mpm.dt_s = {dt_explicit:.4g} s exceeds the CFL bound "
                f"cfl·dx/(c_p + |v|max) = {cfl:g}·{dx:g}/({c_p:.4g} + {v_max:.4g}) = {bound:.4g} s")
        return dt_explicit, "explicit numerics.mpm.dt_s (checked against the CFL bound)", bound
    which = "P-wave speed" if c_p >= v_max else "particle speed"
    return bound, (f"CFL: {cfl:g}·dx/(c_p + |v|max), c_p = {c_p:.4g} m/s, |v|max = {v_max:.4g} m/s "
                   f"({which} dominates)"), bound


def _geometry(case):
    g, n = case.geometry, case.numerics.mpm
    dim, dx = n.dim, n.cell_size_m
    width = n.slice_width_m or g.chute_width_m
    H = g.sample_height_m
    z_top = 2.0 * max(H, g.wall_height_m or 0.0)
    if dim == 2:
        lo = (-dx, -dx)
        hi = (g.chute_length_m, z_top)
        box = ((0.0, 0.0), (g.gate_x_m, H))
    else:
        lo = (-dx, -0.5 * width - dx, -dx)
        hi = (g.chute_length_m, 0.5 * width + dx, z_top)
        box = ((0.0, -0.5 * width, 0.0), (g.gate_x_m, 0.5 * width, H))
    return dim, dx, width, lo, hi, box


def _vec(v3, dim):
    v3 = np.asarray(v3, float)
    return tuple(v3[[0, 2]]) if dim == 2 else tuple(v3)


def build(case):
    """SimConfig, points and initial state for a case (before preparation)."""
    from mpm.sim import MpmSim, SimConfig, fill_box

    g, m, c, n = case.geometry, case.material, case.continuum, case.numerics.mpm
    dim, dx, width, lo, hi, box = _geometry(case)
    rho = derived.bulk_density(m.grain_density_kg_m3, m.porosity)
    if n.shape != "quadratic_bspline":
        raise ValueError(f"numerics.mpm.shape {n.shape!r} is not implemented")
    lateral_mu = None
    if dim == 3:
        lateral_mu = 0.0 if n.lateral_boundary == "smooth" else m.friction_lateral
    elif n.lateral_boundary != "smooth":
        raise ValueError("numerics.mpm.lateral_boundary = 'frictional' needs dim = 3 "
                         "(a plane-strain slice has no lateral walls to rub against)")
    cfg = SimConfig(
        dim=dim, dx=dx, lo=lo, hi=hi, pad=3, gravity=_vec((0.0, 0.0, -derived.G), dim),
        density=rho, E=c.youngs_modulus_Pa, nu=c.poisson_ratio, phi=c.friction_angle_rad,
        psi=c.dilatancy_angle_rad, cohesion=c.cohesion_Pa, plastic=True,
        transfer=n.transfer, flip_blend=n.flip_blend,
        mu_base=m.friction_base, mu_back=m.friction_wall,
        mu_retaining=m.friction_wall if g.retaining_wall else None,
        retaining_x=g.wall_x_m or 0.0, retaining_h=g.wall_height_m or 0.0,
        retaining_thickness=2.0 * dx,
        mu_gate=0.0, gate_x=g.gate_x_m,
        mu_lateral=lateral_mu, lateral_half_width=0.5 * width,
        pressure_bins=case.output.wall_pressure_bins if g.retaining_wall else 0,
        thickness=width if dim == 2 else 1.0,
    )
    x, vol = fill_box(box[0], box[1], dx, n.particles_per_cell, thickness=width, dim=dim)
    sim = MpmSim(cfg, len(x))
    sim.set_particles(x, vol)
    M = derived.constrained_modulus(c.youngs_modulus_Pa, c.poisson_ratio)
    cp = derived.p_wave_speed(M, rho)
    info = {"rho": rho, "c_p": cp, "width": width, "n_points": len(x), "grid_nodes": sim.nn.tolist()}
    return sim, info


def geostatic_stress(z, H, rho, K0, dim):
    """s_zz = -rho g (H - z), s_xx = s_yy = K0 s_zz (untilted frame). Returns (sig, syy)."""
    szz = -rho * derived.G * np.clip(H - z, 0.0, None)
    sig = np.zeros((len(z), dim, dim))
    for d in range(dim - 1):
        sig[:, d, d] = K0 * szz
    sig[:, dim - 1, dim - 1] = szz
    return sig, K0 * szz


def prepare(sim, case, info):
    """Initial stress (geostatic or damped settling) in the untilted frame. Returns a dict
    describing what was done."""
    g, n = case.geometry, case.numerics.mpm
    H = g.sample_height_m
    dim = sim.dim
    if case.preparation.mpm_stress == "geostatic":
        K0 = derived.k0_jaky(case.continuum.friction_angle_rad)
        sig, syy = geostatic_stress(sim.x0[:, -1], H, info["rho"], K0, dim)
        s = sim.export_state()
        s["sig"], s["syy"] = sig, syy
        sim.import_state(s)
        return {"mpm_stress": "geostatic", "K0": K0}
    # damped settling with the gate closed
    cp = info["c_p"]
    T1 = 4.0 * H / cp
    w1 = 2.0 * math.pi / T1
    dt, _, _ = time_step(n.cell_size_m, cp, 0.0, n.cfl, None)
    nsteps = int(math.ceil(5.0 * T1 / dt))
    sim.set_params(damping=2.0 * w1)
    sim.set_dt(dt)
    sim.step(nsteps)
    st = sim.read_stats()
    if st["nan"]:
        raise MpmBlowUp("NaN during the settling of the sample")
    s = sim.export_state()
    s["v"][:] = 0.0
    s["C"][:] = 0.0
    s["time"], s["steps"] = 0.0, 0
    sim.import_state(s)
    sim.set_params(damping=0.0)
    return {"mpm_stress": "settle", "settle_time_s": nsteps * dt, "settle_steps": nsteps,
            "damping_1_s": 2.0 * w1}


def release(sim, case):
    dim = sim.dim
    sim.set_params(gravity=_vec(case.geometry.gravity, dim), mu_gate=None)
    if case.preparation.release == "velocity":
        s = sim.export_state()
        s["v"][:] = 0.0
        s["v"][:, 0] = case.preparation.initial_velocity_m_s
        sim.import_state(s)


def _lateral_plane_strain(s, width):
    """2-D: force by the slice on its lateral walls from s_yy, N (left, right)."""
    act = s["active"]
    f = float(np.sum(s["syy"][act] * s["vol"][act])) / width
    return np.array([0.0, f, 0.0]), np.array([0.0, -f, 0.0])


def run(case, out_path, progress=None, checkpoint_path=None, checkpoint_interval_s=None,
        resume=False) -> Path:
    """Run the MPM solver on a case; write the result file; return its path.

    Checkpoints follow the runner's protocol (cases/runner.py, ``cases.worker.Checkpoints``):
    with ``checkpoint_path`` the full state (``save_state``: points, accumulators, time,
    steps, dt; plus the loop's interval counter, speed estimate, dt history and output
    schedule) is saved after an output row at most every ``checkpoint_interval_s`` wall
    seconds; ``resume=True`` continues from the last one, skipping preparation, and
    writes a result whose datasets are bitwise equal to an uninterrupted run's."""
    n = case.numerics.mpm
    runtime.init(n.arch, n.precision, n.threads or None)
    sim, info = build(case)
    dim, dx, cp, width = sim.dim, n.cell_size_m, info["c_p"], info["width"]
    ck = Checkpoints(checkpoint_path, checkpoint_interval_s) if checkpoint_path else None
    got = ck.resume(out_path) if (ck is not None and resume) else None
    # resumed: the state (stresses, velocities) comes from the checkpoint, so the
    # (possibly long) settling is not redone; release() only sets the released params
    prep = prepare(sim, case, info) if got is None else None
    release(sim, case)
    v0 = case.preparation.initial_velocity_m_s if case.preparation.release == "velocity" else 0.0
    dt, dt_reason, bound = time_step(dx, cp, v0, n.cfl, n.dt_s)
    interval = case.output.timeseries_interval_s
    adaptive = n.dt_s is None
    if adaptive:
        dt_reason = ("adaptive, per output interval: " + dt_reason + "; |v|max = largest point "
                     "speed of the previous interval + g·interval, dt rounded down to divide the "
                     "time-series interval")
    g = case.geometry
    nb = sim.cfg.pressure_bins
    edges = np.linspace(0.0, g.wall_height_m, nb + 1) if nb else None
    numerics = dict(_asdict(n), scheme=SCHEME, points=info["n_points"], grid_nodes=info["grid_nodes"],
                    c_p_m_s=cp, bulk_density_kg_m3=info["rho"], preparation=prep,
                    retaining_wall_thickness_m=sim.cfg.retaining_thickness,
                    back_wall_friction=sim.cfg.mu_back)
    end = case.run.end_time_s
    sched = OutputSchedule(interval, case.output.snapshot_interval_s, end)
    ids = np.arange(sim.n_particles)
    if got is not None:
        state_file, writer = got
        extra = load_state(sim, state_file)
        sched.restore(extra["schedule"])
        k, vmax_prev, dts = int(extra["k"]), float(extra["vmax_prev"]), [float(x) for x in extra["dts"]]
        dt = sim.dt
    else:
        writer = ResultWriter(out_path, case=case, solver="mpm", solver_version=SOLVER_VERSION,
                              numerics=numerics, dt=dt, dt_reason=dt_reason, channel_width_m=width,
                              wall_pressure_edges_m=edges)
        dts = []
    with writer as w:
        def row(t, F, P, max_cfl):
            s = sim.export_state()
            act = s["active"]
            if dim == 2:
                fl, fr = _lateral_plane_strain(s, width)
            else:
                fl, fr = F[LAT_LEFT], F[LAT_RIGHT]
            vals = dict(time_s=t, force_base_N=F[BASE], force_lateral_left_N=fl,
                        force_lateral_right_N=fr, force_retaining_N=F[RETAINING],
                        kinetic_energy_J=0.5 * float(np.sum(s["mass"][act] * np.sum(s["v"][act] ** 2, 1))),
                        front_x_m=float(s["x"][act, 0].max()) if act.any() else float("nan"),
                        mass_lost_kg=sim.mass_lost, max_cfl=max_cfl)
            if nb:
                vals["wall_pressure_Pa"] = P / ((g.wall_height_m / nb) * width)
            w.append_timeseries(**vals)
            return s

        def snapshot(t, s):
            act = s["active"]
            w.write_snapshot(t, position_m=sim.to3(s["x"][act]), velocity_m_s=sim.to3(s["v"][act]),
                             mass_kg=s["mass"][act], volume_m3=s["vol"][act],
                             stress_Pa=sim.stress3(s["sig"][act], s["syy"][act]), id=ids[act])

        if got is None:
            # t = 0: instantaneous wall forces from one probe step (state restored after it)
            sim.set_dt(dt)
            F0, P0 = sim.probe_wall_forces()
            sim.read_stats()
            s0 = row(0.0, F0, P0, dt * cp / dx)
            sched.due(0.0)
            snapshot(0.0, s0)
            vmax_prev = v0
            k = 0
        last_prog = time.time()
        t_loop = time.time()
        while sim.time < end - 1e-9 * interval:
            k += 1
            t_next = min(k * interval, end)
            span = t_next - sim.time
            if adaptive:
                vest = vmax_prev + derived.G * interval
                _, _, b = time_step(dx, cp, vest, n.cfl, None)
                nsteps = max(1, int(math.ceil(span / b - 1e-9)))
                dt = span / nsteps
            else:
                nsteps = max(1, int(round(span / dt)))
            sim.set_dt(dt)
            dts.append(dt)
            done = 0
            vmax_int = 0.0
            while done < nsteps:
                chunk = min(64, nsteps - done)
                sim.step(chunk)
                done += chunk
                st = sim.read_stats()
                vmax_int = max(vmax_int, st["vmax"])
                if st["nan"] or not np.isfinite(st["vmax"]):
                    raise MpmBlowUp(f"NaN in {st['nan']} point velocities at t = {sim.time:.5g} s "
                                    f"(step {sim.steps}); dt = {dt:.3g} s")
                if st["vmax"] > n.max_speed_m_s:
                    raise MpmBlowUp(f"point speed {st['vmax']:.4g} m/s exceeds numerics.mpm."
                                    f"max_speed_m_s = {n.max_speed_m_s:g} at t = {sim.time:.5g} s "
                                    f"(step {sim.steps}); dt = {dt:.3g} s")
                if progress is not None and time.time() - last_prog > 0.5:
                    last_prog = time.time()
                    progress(sim.time, end, sim.steps, sim.steps / max(time.time() - t_loop, 1e-9))
            sim.time = t_next if adaptive else sim.time
            F = sim.wall_impulse() / sim.imp_time
            P = sim.pressure_impulse() / sim.imp_time
            sim.reset_impulses()
            max_cfl = dt * (cp + vmax_int) / dx
            s = row(sim.time, F, P, max_cfl)
            vmax_prev = vmax_int
            _, snap_due = sched.due(sim.time)
            if snap_due:
                snapshot(sim.time, s)
            w.set_steps(sim.steps)
            if ck is not None:
                # after the interval's row and snapshot: impulses and stats just reset
                ck.maybe_save(w, lambda path: save_state(sim, path, extra={
                    "schedule": sched.state(), "k": k, "vmax_prev": vmax_prev, "dts": dts}), sim.time)
        if progress is not None:
            progress(sim.time, end, sim.steps, sim.steps / max(time.time() - t_loop, 1e-9))
        attrs = {"dt_min_s": float(min(dts)) if dts else dt, "dt_max_s": float(max(dts)) if dts else dt,
                 "points": info["n_points"], "points_lost": sim.n_lost,
                 "mass_lost_kg": sim.mass_lost,   # wall time: the writer's wall_seconds
                 "taichi_threads": runtime.state()["threads"]}
        path = w.close(completed=True, steps=sim.steps, attrs=attrs)
    return path


def _asdict(obj):
    import dataclasses
    return dataclasses.asdict(obj) if dataclasses.is_dataclass(obj) else dict(obj)


def save_state(sim, path, extra: dict | None = None):
    """Checkpoint the simulation state (NumPy .npz)."""
    s = sim.export_state()
    s = {k: (np.asarray(v) if v is not None else np.array([])) for k, v in s.items()}
    s["extra_json"] = np.array(__import__("json").dumps(extra or {}))
    np.savez(path, **s)


def load_state(sim, path) -> dict:
    """Restore a checkpoint written by save_state into a sim built for the same case."""
    import json
    d = dict(np.load(path, allow_pickle=False))
    s = {k: d[k] for k in d if k != "extra_json"}
    for k in ("time", "mass_lost", "dt", "imp_time"):
        s[k] = float(s[k])
    for k in ("steps", "n_lost"):
        s[k] = int(s[k])
    if s["x0"].size == 0:
        s["x0"] = None
    sim.import_state(s)
    return json.loads(str(d["extra_json"]))
