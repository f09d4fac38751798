"""DEM solver entry point: the DEM model of a case for the run driver (cases/driver.py).

``make_model(case, log)`` builds a :class:`DemModel`: it builds the walls of the
chute frame (DESIGN.md §2, names/normals/friction from cases/walls.py), prepares
the sample (random placement + settling, cached; or a single sphere for the
bounce case), releases it at t = 0 (gate removed and gravity tilted, or a
uniform initial velocity) and steps the system with velocity Verlet; the driver
owns the loop, the output schedule, checkpoints and the result file.
``run(case, out_path, ...)`` is the same through :func:`cases.driver.run`.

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
import os
import time
from pathlib import Path

import numpy as np

from granbench.cases import bodies as case_bodies
from granbench.cases import driver
from granbench.cases.derived import G, bulk_density, contact_parameters, dem_time_step
from granbench.cases.results import body_column, solver_version
from granbench.cases.driver import Setup, TimeStep
from granbench.cases.walls import wall as _wall

from . import packing
from .conventions import (CONTACT_CONVENTION, CONTACT_CONVENTION_HM, CONTACT_CONVENTION_VE,  # noqa: F401 (re-exported)
                          contact_convention)
from .state import SAME_AS_BUILT, check_model_extra, check_packing, load_state, save_state  # noqa: F401
from .system import DemBlowUp, Health, System, Wall  # noqa: F401  (DemBlowUp is part of the API)


# ------------------------------------------------------------------ set-up
def time_step(case):
    """(dt, reason, stability bound) from cases.derived.dem_time_step."""
    nd = case.numerics.dem
    return dem_time_step(case.material, case.contact, nd.dt_safety, nd.dt_s, case.grain_materials)


def body_walls(case):
    """The contact primitives of a bodies case (cases.bodies), each named ``<body>`` or
    ``<body>.<k>`` and carrying its body's index, friction and motion."""
    walls = []
    for prim in case_bodies.primitives(case):
        b = case.bodies[prim.body]
        k = sum(1 for w in walls if w.body == prim.body)
        axis = tuple(b.axis) if b.axis is not None else (0.0, 0.0, 1.0)
        lim = prim.lim
        walls.append(Wall(f"{b.name}.{k}", tuple(prim.point), tuple(prim.normal), float(b.friction),
                          u=tuple(prim.u), v=tuple(prim.v), umin=lim[0], umax=lim[1], vmin=lim[2], vmax=lim[3],
                          shape=prim.shape, two_sided=prim.two_sided, radius=prim.radius, body=prim.body,
                          # a body that does not rotate (translate) declares no angular velocity
                          # (velocity): its rate is zero, not a value silently assumed
                          motion=b.motion, axis=axis, omega=float(_given(b.angular_velocity_rad_s, 0.0)),
                          velocity=tuple(_given(b.velocity_m_s, (0.0, 0.0, 0.0))), centre=b.centre,
                          start=b.start_time_s, ramp=b.ramp_time_s))
    return walls


def _given(value, absent):
    """``value``, or ``absent`` where the case leaves the key out (None): the declared meaning of an
    optional key that a body's motion does not use (cases.schema.Body)."""
    return absent if value is None else value


def _inward(name):
    """The registry's wall normal turned into the domain (DEM's Wall convention); 0.0 - x keeps +0.0."""
    return tuple(0.0 - c for c in _wall(name).normal_out)


def chute_walls(case, gate=True):
    """Walls of the chute frame (cases.walls: names, normals, which friction each uses);
    the retaining wall is a panel y ∈ ±W/2, z ∈ [0, h]."""
    g, m = case.geometry, case.material
    W = g.chute_width_m

    def mu(name):
        return _wall(name).friction_of(m, "dem")

    walls = [
        Wall("base", (0.0, 0.0, 0.0), _inward("base"), mu("base")),
        Wall("lateral_left", (0.0, -W / 2, 0.0), _inward("lateral_left"), mu("lateral_left")),
        Wall("lateral_right", (0.0, W / 2, 0.0), _inward("lateral_right"), mu("lateral_right")),
    ]
    if g.retaining_wall:
        walls.append(Wall("retaining", (g.wall_x_m, 0.0, 0.0), _inward("retaining"), mu("retaining"),
                          u=(0.0, 1.0, 0.0), v=(0.0, 0.0, 1.0), umin=-W / 2, umax=W / 2,
                          vmin=0.0, vmax=g.wall_height_m))
    walls.append(Wall("gate", (g.gate_x_m, 0.0, 0.0), _inward("gate"), mu("gate"), active=gate))
    walls.append(Wall("back", (0.0, 0.0, 0.0), _inward("back"), mu("back")))
    return walls


def domain_bounds(case):
    """Particles outside leave the domain (mass counted lost): past the chute end,
    outside the lateral walls, below the base or far above it; a bodies case's domain box."""
    g, m = case.geometry, case.material
    if not g.is_chute:
        return np.asarray(g.domain_lo_m, float), np.asarray(g.domain_hi_m, float)
    W, d = g.chute_width_m, m.d_max_m
    lo = np.array([-d, -W / 2 - d, -d])
    hi = np.array([g.chute_length_m, W / 2 + d, max(2.0, 10.0 * g.sample_height_m)])
    return lo, hi


def _system(case, pos, radius, walls, gravity, dt, vel=None, omega=None, fixed=None, history=None, mat=None):
    c, m = case.contact, case.material
    nd = case.numerics.dem
    pw = [w.name for w in walls].index("retaining") if case.geometry.retaining_wall else None
    return System(pos, radius, density=m.grain_density_kg_m3, cpar=_cpar(case), mat=mat,
                  walls=walls, gravity=gravity, dt=dt, skin=nd.skin_fraction * m.d_max_m,
                  vel=vel, omega=omega, pressure_wall=pw, nbins=case.output.wall_pressure_bins if pw is not None else 0,
                  bounds=domain_bounds(case), health=Health(nd.max_overlap_fraction, nd.max_speed_m_s),
                  rolling_friction=c.rolling_friction, rolling_model=c.rolling_model,
                  # the rolling dashpot exists only in the elastic_plastic model (the schema requires it there)
                  rolling_damping=c.rolling_damping if c.rolling_model == "elastic_plastic" else 0.0,
                  contact_model=c.model,
                  fixed=fixed, history=history, periodic_x=periodic_x(case), periodic_y=periodic_x(case, 1))


def periodic_x(case, axis=0):
    """(x0, L) of a bodies case periodic along x (geometry.periodic_x), else None; ``axis`` 1: along y
    (geometry.periodic_y)."""
    g = case.geometry
    if g.is_chute or not (g.periodic_x, g.periodic_y)[axis]:
        return None
    return float(g.domain_lo_m[axis]), float(g.domain_hi_m[axis] - g.domain_lo_m[axis])


def _cpar(case):
    """The contact parameters per pair of grain materials by name ((M, M) arrays,
    cases.derived.contact_parameters), for dem.records.law_from."""
    return contact_parameters(case.contact, case.grain_materials)


# ------------------------------------------------------------------ preparation
def prepare_random_settle(case, dt, log=print, progress=None, cache=None):
    """Settled packing behind the gate, cached in the folder ``cache`` (a run's
    ``<results>/<case>/.packings``; None: the benchmarks' cache, dem.packing.bench_cache_dir); an entry
    is checked before use (dem.packing.load_cached, dem.state.check_packing) and settled again when
    it fails. Returns (pos, radius, vel, omega, history, info); ``history`` carries the settled
    contact springs over to the released system."""
    g, m, c, p = case.geometry, case.material, case.contact, case.preparation
    nd = case.numerics.dem
    inputs = dict(gate_x=g.gate_x_m, W=g.chute_width_m, H=g.sample_height_m, material=dataclasses.asdict(m),
                  contact=dataclasses.asdict(c), ke=p.settle_ke_per_mass_J_kg, tmax=p.settle_max_time_s,
                  seed=case.run.seed, dt=dt, skin=nd.skin_fraction, G=G)
    key = packing.cache_key(inputs)
    n_walls = len(chute_walls(case, gate=True))
    spring = c.rolling_model == "elastic_plastic"
    hit = packing.load_cached(key, cache, inputs, log=log, check=lambda d: check_packing(
        d, n_walls, spring, (m.d_min_m / 2, m.d_max_m / 2)))
    if hit is not None:
        info = dict(hit["meta"], cached=True, cache_key=key)
        log(f"packing: cached {key} ({info['n']} grains, height {info['height_m']:.4f} m, "
            f"porosity {info['porosity']:.3f})")
        hist = (hit["pstart"], hit["pair_j"], hit["hist"], hit["whist"])
        if "rhist" in hit:      # type-C rolling springs of the settled packing
            hist += (hit["rhist"], hit["whist_roll"])
        return hit["pos"], hit["radius"], hit["vel"], hit["omega"], hist, info
    t0 = time.perf_counter()
    rng = np.random.default_rng(case.run.seed)
    W, L, H = g.chute_width_m, g.gate_x_m, g.sample_height_m
    target = bulk_density(m.grain_density_kg_m3, m.porosity) * L * W * H
    d = packing.draw_diameters(rng, target, m.d_min_m, m.d_max_m, m.size_distribution, m.grain_density_kg_m3)
    v_solid = float(np.sum(math.pi * (d * d * d) / 6))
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
    h = packing.surface_height(st.pos, st.radius, (0.0, -W / 2), (L, W / 2), m.d_max_m)
    porosity = 1.0 - v_solid / (L * W * h)
    info = dict(n=int(len(rad)), height_m=h, top_m=float((st.pos[:, 2] + st.radius).max()),
                porosity=porosity, target_mass_kg=target, mass_kg=v_solid * m.grain_density_kg_m3,
                settle_time_s=t_settle, settle_steps=int(sysm.steps), placement_height_m=h_place,
                settle_wall_s=time.perf_counter() - t0, packing_version=packing.PACKING_VERSION)
    hist = sysm.history()
    roll = dict(rhist=hist[4], whist_roll=hist[5]) if len(hist) == 6 else {}
    packing.save_cached(key, info, cache, inputs, pos=st.pos, radius=st.radius, vel=st.vel,
                        omega=st.omega, pstart=hist[0], pair_j=hist[1], hist=hist[2], whist=hist[3], **roll)
    log(f"packing: {info['n']} grains settled in {t_settle:.3f} s ({info['settle_wall_s']:.1f} s wall), "
        f"height {h:.4f} m (box {H} m), porosity {porosity:.3f} (target {m.porosity})")
    return (st.pos.copy(), st.radius.copy(), st.vel.copy(), st.omega.copy(), hist,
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


# ------------------------------------------------------------------ the model
class DemModel:
    """The DEM model of a case, for :func:`cases.driver.run` (protocol in that module).

    Rows hold the force BY the grains ON each wall as the impulse over the output
    interval divided by its length; the t = 0 row holds the instantaneous force of
    the released state. The retaining-wall pressure per height bin likewise (normal
    impulse / interval / bin area). The running peak of the retaining-wall normal
    force (x component) is kept for the closing attributes.
    """

    solver = "dem"
    version = solver_version(Path(__file__).resolve().parent)   # same form as MPM: release+source hash

    def __init__(self, case, log=None):
        import numba

        if case.preparation.dem not in ("random_settle", "single_sphere", "sphere_pairs", "lattice"):
            raise ValueError(f"DEM: unknown preparation.dem {case.preparation.dem!r}")
        self.case = case
        self.log = log or (lambda *a: None)
        nd = case.numerics.dem
        # numba starts at most NUMBA_NUM_THREADS (the runner's cores // N under -j N): a case asking for
        # more gets what this process can start, said in the log (the result does not depend on it)
        want = nd.threads or numba.config.NUMBA_NUM_THREADS
        if want > numba.config.NUMBA_NUM_THREADS:
            self_log = log or (lambda *a: None)
            self_log(f"threads: numerics.dem.threads = {want}, but this process can start "
                     f"{numba.config.NUMBA_NUM_THREADS} (NUMBA_NUM_THREADS): using {numba.config.NUMBA_NUM_THREADS}")
            want = numba.config.NUMBA_NUM_THREADS
        numba.set_num_threads(want)
        self.threads = numba.get_num_threads()
        # threads fixed by the case or by NUMBA_NUM_THREADS (the user's, or the runner's C // N for
        # -j N) stay; otherwise the run follows its share of the cores (share_cores)
        self.threads_fixed = bool(nd.threads) or "NUMBA_NUM_THREADS" in os.environ
        self.threads_seen = set()        # the counts share_cores set (none: self.threads throughout)
        self.time_step = TimeStep(*time_step(case))
        self.wall_t0 = time.perf_counter()
        self.sysm = None
        self.peak = (0.0, 0.0)
        self.cache_folder = None    # the driver's <results>/<case>/.packings (cases.driver.cache_folder)

    # -- driver protocol: state
    @property
    def dt(self):
        return self.time_step.dt

    @property
    def time(self):
        return self.sysm.time

    @property
    def steps(self):
        return self.sysm.steps

    # -- preparation and release
    def prepare(self, progress, resuming):
        case, p = self.case, self.case.preparation
        self.fixed = self.hist = self.mat = None
        self.colour = None
        if not case.geometry.is_chute:
            smp = case_bodies.sample(case)
            self.pos, self.rad, self.mat = smp.pos, smp.radius, smp.material
            self.fixed = smp.fixed if smp.fixed.any() else None
            self.colour = smp.colour if (smp.colour >= 0).any() else None
            self.vel, self.om = np.zeros_like(self.pos), np.zeros_like(self.pos)
            self.pack = dict(n=len(self.pos), preparation=p.dem, fixed=int(smp.fixed.sum()),
                             materials=int(smp.material.max()) + 1 if len(smp.material) else 0)
        elif p.dem == "random_settle":
            self.pos, self.rad, self.vel, self.om, self.hist, self.pack = prepare_random_settle(
                case, self.dt, log=self.log, progress=progress, cache=self.cache_folder)
        else:
            self.pos, self.rad, self.fixed = prepare_single_sphere(case)
            self.vel, self.om = np.zeros_like(self.pos), np.zeros_like(self.pos)
            self.pack = dict(n=len(self.pos), single_sphere=True, target=p.bounce_target)

    def release(self):
        case, g, m, p, o = self.case, self.case.geometry, self.case.material, self.case.preparation, self.case.output
        self.gate = p.dem == "random_settle" and p.release == "gate"
        walls = chute_walls(case, gate=False) if g.is_chute else body_walls(case)
        vel, om = self.vel, self.om
        if p.release == "velocity":
            vel = np.zeros_like(self.pos)
            vel[:, 0] = p.initial_velocity_m_s
            om = np.zeros_like(self.pos)
        rad = self.rad
        self.sysm = _system(case, self.pos, rad, walls, g.gravity, self.dt, vel=vel, omega=om, fixed=self.fixed,
                            history=self.hist, mat=self.mat)
        self.tracked = np.flatnonzero(~self.fixed) if (self.fixed is not None and p.dem == "sphere_pairs") else None
        # rows per body: (name, indices of its primitives)
        self.body_prims = [(b.name, [k for k, w in enumerate(walls) if w.body == i])
                           for i, b in enumerate(case.bodies)]
        self.true_mass = m.grain_density_kg_m3 * 4.0 / 3.0 * math.pi * (rad * rad * rad)
        self.volume = 4.0 / 3.0 * math.pi * (rad * rad * rad)
        self.ids = np.arange(len(rad))
        self.nb = o.wall_pressure_bins if g.retaining_wall else 0
        self.bin_area = g.chute_width_m * g.wall_height_m / self.nb if self.nb else 1.0
        self.width = g.chute_width_m if g.is_chute else _bodies_width(case)
        self.widx = {w.name: k for k, w in enumerate(walls)}

    def setup(self):
        nd, g, sysm = self.case.numerics.dem, self.case.geometry, self.sysm
        ts = self.time_step
        numerics = dict(dataclasses.asdict(nd), threads_used=self.threads, dt_s=ts.dt,
                        dt_stability_bound_s=ts.bound, skin_m=sysm.skin,
                        integrator="velocity Verlet (dashpots at half-step velocities)",
                        neighbour_search="cell list + Verlet pair list, rebuilt at half-skin displacement",
                        nchunk=sysm.nchunk)
        edges = np.linspace(0.0, g.wall_height_m, self.nb + 1) if self.nb else None
        return Setup(numerics=numerics, channel_width_m=self.width, wall_pressure_edges_m=edges,
                     extra=dict(packing=self.pack, contact_convention=self.convention,
                                gate_removed_at_release=self.gate,
                                walls=[dict(name=w.name, shape=w.shape, body=w.body, motion=w.motion)
                                       for w in self.sysm.walls]))

    @property
    def convention(self):
        return contact_convention(self.case.contact)

    # -- stepping
    def advance(self, t_target):
        sysm, dt = self.sysm, self.dt
        nsteps = max(1, int(math.ceil((t_target - sysm.time) / dt - 1e-6)))
        sysm.step(nsteps)

    def check_health(self):
        self.sysm.remove_outside()
        self.sysm.check_health()

    # -- outputs
    def row(self, initial=False):
        sysm, widx = self.sysm, self.widx
        if initial:  # instantaneous forces of the released state
            sysm.take_wall_impulse()
            sysm.compute_forces(dt_hist=0.0, acc_weight=1.0)
        imp, pimp, t_acc, ovl, timp, work = sysm.take_wall_impulse(moments=True)
        div = 1.0 if initial else t_acc
        f = imp / div
        zero = np.zeros(3)
        kt, kr = sysm.kinetic_energy()
        st = sysm.state
        a = st.active & (st.inv_mass > 0)
        if self.case.geometry.is_chute:
            r = dict(force_base_N=f[widx["base"]], force_lateral_left_N=f[widx["lateral_left"]],
                     force_lateral_right_N=f[widx["lateral_right"]],
                     force_retaining_N=f[widx["retaining"]] if "retaining" in widx else zero)
        else:
            r = {}
            for name, ks in self.body_prims:
                r[body_column(name, "force_N")] = f[ks].sum(axis=0) if ks else zero
                r[body_column(name, "torque_Nm")] = timp[ks].sum(axis=0) / div if ks else zero
                r[body_column(name, "power_W")] = float(work[ks].sum()) / div if ks else 0.0
            if self.tracked is not None:
                r["tracked_position_m"] = st.pos[self.tracked].copy()
                r["tracked_velocity_m_s"] = st.vel[self.tracked].copy()
        r.update(time_s=sysm.time,
                 kinetic_energy_J=kt, kinetic_energy_rot_J=kr,
                 front_x_m=float((st.pos[a, 0] + st.radius[a]).max()) if a.any() else float("nan"),
                 mass_lost_kg=sysm.scalars["lost_mass"], max_overlap_ratio=ovl,
                 neighbour_rebuilds=sysm.scalars["rebuilds"], contacts=sysm.contacts_per_particle() * a.sum() / 2)
        if self.nb:
            r["wall_pressure_Pa"] = pimp / div / self.bin_area
        if not initial and "force_retaining_N" in r:
            fr = float(r["force_retaining_N"][0])
            if fr > self.peak[0]:
                self.peak = (fr, sysm.time)
        return r

    def snapshot(self):
        st = self.sysm.state
        a = st.active
        out = dict(position_m=st.pos[a], velocity_m_s=st.vel[a], mass_kg=self.true_mass[a],
                   volume_m3=self.volume[a], radius_m=st.radius[a], angular_velocity_rad_s=st.omega[a],
                   id=self.ids[a])
        if self.colour is not None:
            out["colour"] = self.colour[a]
        return out

    # -- checkpoints
    def save_state(self, path):
        save_state(self.sysm, path, extra={"peak": list(self.peak)})

    def load_state(self, path):
        """Restore a checkpoint; CheckpointError, with nothing changed, when it does not fit this
        case's system and packing (dem.state)."""
        extra = load_state(self.sysm, path, same=SAME_AS_BUILT, check_extra=check_model_extra)
        self.peak = tuple(extra["peak"])

    def share_cores(self, slot):
        """Take this run's fair share of the cores now (cases/cores.py), unless the case or the
        environment fixes the thread count; the result is bitwise the same for any count."""
        if self.threads_fixed:
            return
        import numba
        n = slot.threads(numba.config.NUMBA_NUM_THREADS)
        if n != numba.get_num_threads():
            numba.set_num_threads(n)
            self.log(f"threads: {n} (share of the cores among the granbench runs on this machine)")
        self.threads = n
        self.threads_seen.add(n)

    # -- completion
    def final_attrs(self, loop_wall_s):
        sysm, n = self.sysm, len(self.rad)
        seen = self.threads_seen or {self.threads}
        return dict(env_threads=str(self.threads if min(seen) == max(seen) else f"{min(seen)}-{max(seen)}"),
                    env_threading_layer=f"numba {_threading_layer()}",
                    dem_particles=int(n), dem_threads=self.threads, dem_threads_min=min(seen),
                    dem_threads_max=max(seen), dem_contact_convention=self.convention,
                    dem_packing=json.dumps(self.pack, default=float), dem_loop_wall_s=loop_wall_s,
                    dem_total_wall_s=time.perf_counter() - self.wall_t0,
                    dem_particle_steps_per_s=n * sysm.steps / max(loop_wall_s, 1e-9),
                    dem_mass_lost_kg=sysm.scalars["lost_mass"],
                    dem_peak_retaining_normal_force_N=self.peak[0], dem_peak_retaining_time_s=self.peak[1])

    def summary(self):
        head = f"done: {self.sysm.steps} steps, {len(self.rad)} grains, {self.threads} threads"
        if not self.case.geometry.retaining_wall:
            return head
        return f"{head}; peak retaining-wall normal force {self.peak[0]:.3f} N at t = {self.peak[1]:.3f} s"


def _threading_layer() -> str:
    """The threading layer numba runs this process's parallel loops on (pinned in dem/__init__.py)."""
    import numba
    try:
        return numba.threading_layer()
    except ValueError:   # no parallel region has run yet
        from . import THREADING_LAYER
        return f"{THREADING_LAYER} (asked)"


def _bodies_width(case) -> float:
    """The width forces are divided by in a bodies case: the first cylinder's length (a drum's
    length), else 1 m (forces per unit width are not a measure there)."""
    for b in case.bodies:
        if b.kind == "cylinder":
            return float(b.length_m)
    return 1.0


def make_model(case, log=None) -> DemModel:
    """The DEM model of ``case`` (the solver entry point the worker calls)."""
    return DemModel(case, log=log)


def run(case, out_path, progress=None, log=None, checkpoint_path=None, checkpoint_interval_s=None,
        resume=False) -> Path:
    """Run the DEM model of ``case`` through the driver (:func:`cases.driver.run_case`); returns
    the result path. A convenience for tests and scripts."""
    return driver.run_case(make_model, case, out_path, progress=progress, log=log, checkpoint_path=checkpoint_path,
                           checkpoint_interval_s=checkpoint_interval_s, resume=resume)
