"""MPM solver entry point: the MPM model of a case for the run driver (cases/driver.py).

``make_model(case, log) -> MpmModel`` (the driver's model protocol); ``run(case, out_path,
...)`` is the same through :func:`cases.driver.run`, for tests and scripts.

Orchestration (plain Python around the kernels of ``mpm.kernels``):

1. Grid and points: a regular grid of spacing ``numerics.mpm.cell_size_m`` over the chute
   (x in [0, chute_length], z from the base to twice the taller of sample and wall; in
   3-D y over the slice width); the sample box x in [0, gate_x], z in [0, H] (3-D: the
   whole slice width) filled with ``particles_per_cell`` points per cell per direction.
   2-D is plane strain in x-z with the out-of-plane thickness ``slice_width_m`` carried
   by the point volumes, so forces are those on a slice of that width.
2. Preparation in the untilted frame, gravity (0, 0, -g), gate closed:
   ``geostatic``: s_zz = -rho g (H - z), s_xx = s_yy = K0 s_zz, K0 = 1 - sin(phi) (Jaky; for mu_i phi = atan mu_s);
   ``settle``: zero initial stress, damped dynamics (grid viscous damping at twice the
   first-mode frequency of the sample column, i.e. critical for that mode) for five
   first-mode periods, then velocities zeroed.
3. Release at t = 0: gate removed, gravity tilted to g (sin th, 0, -cos th); for
   ``release = "velocity"`` every point gets the uniform +x velocity v0.
4. Advances to each output time with adaptive dt (see ``time_step`` and :class:`MpmModel`);
   the driver owns the loop, the schedule, checkpoints and the result file.

Walls: base (mu_b), retaining wall (mu_w,r; a plate 2 cells thick at wall_x up to
wall_height), the back wall of the sample box at x = 0 (mu_w,r, the only wall
coefficient the case gives for a rigid wall), in 3-D the lateral walls of the slice
(smooth or mu_w,l per ``lateral_boundary``). The 2-D slice has no lateral walls to
touch: its lateral force is the plane-strain out-of-plane stress, -sum(s_yy V)/w on each
side. Points leaving the domain (past the chute end, above the grid, through the base)
are removed and their mass recorded.

Bodies geometry (``geometry.kind = "bodies"``: the rotating drum; what it can run and the
sample are in :mod:`mpm.bodies`, everything else is refused by ``make_model`` with a
ValueError naming the body): 2-D plane strain in x-z, thickness w = slice_width_m or the
cylinder's length, gravity (0, 0, -g) throughout; grid over the case's domain box (x, z)
padded by 3 cells; the bed (the DEM sample's mass as a continuum segment at the bottom of
the drum) is prepared with the drum at rest (``settle``: the damped settling above with
H = the bed depth; ``geostatic``: s_zz = -rho g (z_top - z), K0 = 1 - sin(phi)); at t = 0
nothing is removed (the grains are released at rest) and the drum turns per its motion.
Contact: the grid nodes on or beyond the shell (|x - c| >= R) take Coulomb contact
relative to the wall velocity v_w = s(t) omega y_hat x (x - c) continued to the node
(``mpm.kernels._body_node_velocity``), fixed planes as half-planes. Per body the rows hold
the interval means of F = sum m (v - v')/dt over its nodes (N, by the material on the
body), T = sum (x - c) x F (N m, about the body's centre; T_y from the node sums, T_x and
T_z from the mid-plane arm, ``mpm.bodies.mid_plane_y``) and P = -sum F . v_w (W, given to
the material); the t = 0 row is instantaneous. The CFL velocity term is
max(|v|max estimate, |omega| R): a rotating wall can move faster than the material.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from granbench.cases import derived, driver
from granbench.cases.driver import BlowUp, Setup, TimeStep
from granbench.cases.results import body_column, solver_version

from granbench.cases.checkpoint import CheckpointError
from granbench.mpm import bodies as mb
from granbench.mpm import runtime
from granbench.mpm.model_setup import (_geometry, _mu, _vec, build, build_bodies,  # noqa: F401 (re-exported)
                                       material_config)
from granbench.mpm.state import check_model_extra, load_state, read_state, save_state  # noqa: F401  (the solver's API)
from granbench.mpm.boundary import BASE, LAT_LEFT, LAT_RIGHT, RETAINING

__all__ = ["make_model", "MpmModel", "run", "MpmBlowUp", "build", "time_step", "SOLVER_VERSION"]

SCHEME = {
    "update": "USL (stress updated with the new grid velocity gradient, after G2P)",
    "force": "MLS-MPM on quadratic B-splines (Hu et al. 2018)",
    "stress_rate": "Hughes-Winget rotation of the stress (objective)",
    "constitutive": "linear elastic - perfectly plastic Mohr-Coulomb, non-associated (psi), "
                    "principal-space return: plane / edge / apex",
    "contact": "grid-node Coulomb friction against rigid planes",
}


CONSTITUTIVE_MU_I = ("linear elastic - viscoplastic mu(I) rheology (Jop, Forterre & Pouliquen 2006): "
                     "tau = mu(I) p, I = gamma_dot d / sqrt(p / rho_s), radial return at constant p with the "
                     "plastic shear rate from a closed-form quadratic, no tension (zero stress at p <= 0)")


def scheme(case, base=None) -> dict:
    """The method description written into the result's numerics: ``SCHEME`` (or ``base``)
    with the constitutive line of the case's continuum model."""
    out = dict(SCHEME if base is None else base)
    if case.continuum.model == "mu_i":
        out["constitutive"] = CONSTITUTIVE_MU_I
    return out


class MpmBlowUp(BlowUp):
    """The run produced NaN or a point faster than numerics.mpm.max_speed_m_s."""


SOLVER_VERSION = solver_version(Path(__file__).resolve().parent)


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


SCHEME_BODIES = dict(SCHEME, contact="grid-node Coulomb friction relative to a rigid cylinder rotating about its "
                                      "axis (the nodes on or beyond the shell) and fixed rigid planes")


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
    if not g.is_chute:
        return prepare_bodies(sim, case, info)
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
    return damped_settle(sim, H, info["c_p"], n)


def prepare_bodies(sim, case, info):
    """Initial stress of a bodies case's bed with the drum at rest: ``geostatic`` (s_zz =
    -rho g (z_top - z), s_xx = s_yy = K0 s_zz, z_top the bed's flat top) or ``settle``
    (:func:`damped_settle` with H = the bed depth h)."""
    bed = info["bed"]
    if case.preparation.mpm_stress == "geostatic":
        K0 = derived.k0_jaky(case.continuum.friction_angle_rad)
        sig, syy = geostatic_stress(sim.x0[:, -1], bed.surface_z_m, info["rho"], K0, 2)
        s = sim.export_state()
        s["sig"], s["syy"] = sig, syy
        sim.import_state(s)
        return {"mpm_stress": "geostatic", "K0": K0}
    return damped_settle(sim, bed.depth_m, info["c_p"], case.numerics.mpm)


def damped_settle(sim, H, cp, n):
    """Damped settling of a sample of height H (m) from zero stress under the gravity set in
    ``sim``: grid viscous damping at 2 w1, w1 = 2 pi / T1, T1 = 4 H / c_p (critical for the
    first mode of the column), for 5 T1 at the CFL step of c_p; then velocities and C are
    zeroed and the time and step count reset to 0. Returns what was done."""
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
    if not case.geometry.is_chute:
        # the grains are released at rest; the drum turns per its motion from t = 0 on
        sim.set_params(gravity=_vec(case.geometry.gravity, dim), bodies_at_rest=False)
        return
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


class MpmModel:
    """The MPM model of a case, for :func:`cases.driver.run` (protocol in that module).

    dt is adaptive per advance unless ``numerics.mpm.dt_s`` is given: the span to the
    next output time is cut into equal steps no longer than the CFL bound for the
    largest point speed of the previous advance plus g·interval (see ``time_step``).
    Point velocities are checked for NaN and for ``numerics.mpm.max_speed_m_s`` every
    64 steps. Rows hold the wall impulses since the last row divided by their time
    (the t = 0 row: one probe step whose effect on the state is undone).
    """

    solver = "mpm"
    version = SOLVER_VERSION
    CHUNK = 64   # steps between health checks

    def __init__(self, case, log=None):
        n = case.numerics.mpm
        self.case, self.log = case, log or (lambda *a: None)
        self.bodies = not case.geometry.is_chute
        if self.bodies:
            mb.plan(case)   # refuse what the model cannot run (ValueError naming the body) before ti.init
        runtime.init(n.arch, n.precision, n.threads or None, n.fast_math)
        self.sim, self.info = build(case)
        self.dx, self.cp, self.width = n.cell_size_m, self.info["c_p"], self.info["width"]
        rel = case.preparation
        self.v0 = rel.initial_velocity_m_s if rel.release == "velocity" else 0.0
        self.wall_speed = self.info.get("wall_speed", 0.0)   # |omega| R of a rotating cylinder, m/s
        if self.bodies:
            dt, reason, bound = time_step(self.dx, self.cp, max(self.v0, self.wall_speed), n.cfl, n.dt_s)
            reason += (f"; |v|max includes the cylinder's wall speed |omega| R = {self.wall_speed:.4g} m/s "
                       f"(|v|max = max(material speed estimate, |omega| R))")
        else:
            dt, reason, bound = time_step(self.dx, self.cp, self.v0, n.cfl, n.dt_s)
        self.adaptive = n.dt_s is None
        if self.adaptive:
            reason = ("adaptive, per output interval: " + reason + "; |v|max = largest point "
                      "speed of the previous interval + g·interval, dt rounded down to divide the "
                      "time-series interval")
        self.time_step = TimeStep(dt, reason, bound)
        self._dt = dt
        self.prep = None
        self.dts = []
        self.vmax_prev = self.v0
        self._vmax_row = 0.0
        self._stats = None
        self._export = None
        self.nb = self.sim.cfg.pressure_bins
        self.ids = np.arange(self.sim.n_particles)

    # -- driver protocol: state
    @property
    def dt(self):
        return self._dt

    @property
    def time(self):
        return self.sim.time

    @property
    def steps(self):
        return self.sim.steps

    # -- preparation and release
    def prepare(self, progress, resuming):
        # resuming: stresses and velocities come from the checkpoint, the settling is not redone
        if not resuming:
            self.prep = prepare(self.sim, self.case, self.info)

    def release(self):
        release(self.sim, self.case)

    def setup(self):
        if self.bodies:
            return self._setup_bodies()
        g, n, sim = self.case.geometry, self.case.numerics.mpm, self.sim
        edges = np.linspace(0.0, g.wall_height_m, self.nb + 1) if self.nb else None
        numerics = dict(_asdict(n), scheme=scheme(self.case), points=self.info["n_points"], grid_nodes=self.info["grid_nodes"],
                        c_p_m_s=self.cp, bulk_density_kg_m3=self.info["rho"], preparation=self.prep,
                        retaining_wall_thickness_m=sim.cfg.retaining_thickness,
                        back_wall_friction=sim.cfg.mu_back)
        return Setup(numerics=numerics, channel_width_m=self.width, wall_pressure_edges_m=edges)

    def _setup_bodies(self):
        n, info, case = self.case.numerics.mpm, self.info, self.case
        p = info["plan"]
        bodies = {case.bodies[i].name: {"slot": k, "model": "cylinder" if i == p.cylinder else "plane"}
                  for i, k in info["slots"].items()}
        numerics = dict(_asdict(n), scheme=scheme(self.case, SCHEME_BODIES), points=info["n_points"], grid_nodes=info["grid_nodes"],
                        c_p_m_s=self.cp, bulk_density_kg_m3=info["rho"], preparation=self.prep,
                        plane_strain_thickness_m=self.width, slice_mid_plane_y_m=info["y_mid"],
                        bed=info["bed"].describe(), bodies=bodies, wall_speed_m_s=self.wall_speed,
                        cylinder_caps="ignored: plane strain has no y extent to close")
        return Setup(numerics=numerics, channel_width_m=self.width)

    # -- stepping
    def advance(self, t_target):
        sim, n = self.sim, self.case.numerics.mpm
        span = t_target - sim.time
        if self.adaptive:
            vest = self.vmax_prev + derived.G * self.case.output.timeseries_interval_s
            if self.wall_speed > 0.0:
                vest = max(vest, self.wall_speed)   # a rotating wall may outrun the material
            _, _, b = time_step(self.dx, self.cp, vest, n.cfl, None)
            nsteps = max(1, int(math.ceil(span / b - 1e-9)))
            self._dt = span / nsteps
        else:
            nsteps = max(1, int(round(span / self._dt)))
        sim.set_dt(self._dt)
        self.dts.append(self._dt)
        done = 0
        vmax_int = 0.0
        while done < nsteps:
            chunk = min(self.CHUNK, nsteps - done)
            sim.step(chunk)
            done += chunk
            self._stats = sim.read_stats()
            vmax_int = max(vmax_int, self._stats["vmax"])
            self.check_health()
        if self.adaptive:
            sim.time = t_target
        self._vmax_row = max(self._vmax_row, vmax_int)
        self.vmax_prev = vmax_int
        self._export = None

    def check_health(self):
        """NaN or a point faster than numerics.mpm.max_speed_m_s in the last 64 steps → MpmBlowUp."""
        st, sim = self._stats, self.sim
        if st is None:
            return
        if st["nan"] or not np.isfinite(st["vmax"]):
            raise MpmBlowUp(f"NaN in {st['nan']} point velocities at t = {sim.time:.5g} s "
                            f"(step {sim.steps}); dt = {self._dt:.3g} s")
        vlim = self.case.numerics.mpm.max_speed_m_s
        if st["vmax"] > vlim:
            raise MpmBlowUp(f"point speed {st['vmax']:.4g} m/s exceeds numerics.mpm."
                            f"max_speed_m_s = {vlim:g} at t = {sim.time:.5g} s "
                            f"(step {sim.steps}); dt = {self._dt:.3g} s")

    # -- outputs
    def _state(self):
        if self._export is None or self._export[0] != self.sim.steps:
            self._export = (self.sim.steps, self.sim.export_state())
        return self._export[1]

    def row(self, initial=False):
        if self.bodies:
            return self._row_bodies(initial)
        sim, g = self.sim, self.case.geometry
        if initial:
            sim.set_dt(self._dt)
            F, P = sim.probe_wall_forces()
            sim.read_stats()
            max_cfl = self._dt * self.cp / self.dx
            self._export = None
        else:
            F = sim.wall_impulse() / sim.imp_time
            P = sim.pressure_impulse() / sim.imp_time
            sim.reset_impulses()
            max_cfl = self._dt * (self.cp + self._vmax_row) / self.dx
            self._vmax_row = 0.0
        s = self._state()
        act = s["active"]
        if sim.dim == 2:
            fl, fr = _lateral_plane_strain(s, self.width)
        else:
            fl, fr = F[LAT_LEFT], F[LAT_RIGHT]
        vals = dict(time_s=sim.time, force_base_N=F[BASE], force_lateral_left_N=fl,
                    force_lateral_right_N=fr, force_retaining_N=F[RETAINING],
                    kinetic_energy_J=0.5 * float(np.sum(s["mass"][act] * np.sum(s["v"][act] ** 2, 1))),
                    front_x_m=float(s["x"][act, 0].max()) if act.any() else float("nan"),
                    mass_lost_kg=sim.mass_lost, max_cfl=max_cfl)
        if self.nb:
            vals["wall_pressure_Pa"] = P / ((g.wall_height_m / self.nb) * self.width)
        return vals

    def _row_bodies(self, initial):
        """A bodies case's row: the solver columns and per body force (N), torque about its
        centre (N m) and power (W), interval means (t = 0: one probe step, undone)."""
        sim = self.sim
        if initial:
            sim.set_dt(self._dt)
            B = sim.probe_body_forces()
            sim.read_stats()
            max_cfl = self._dt * self.cp / self.dx
            self._export = None
        else:
            B = sim.body_impulse() / sim.imp_time
            sim.reset_impulses()
            max_cfl = self._dt * (self.cp + self._vmax_row) / self.dx
            self._vmax_row = 0.0
        s = self._state()
        act = s["active"]
        vals = dict(time_s=sim.time,
                    kinetic_energy_J=0.5 * float(np.sum(s["mass"][act] * np.sum(s["v"][act] ** 2, 1))),
                    front_x_m=float(s["x"][act, 0].max()) if act.any() else float("nan"),
                    mass_lost_kg=sim.mass_lost, max_cfl=max_cfl)
        vals.update(body_values(self.case, B, self.info["slots"], self.info["y_mid"]))
        return vals

    def snapshot(self):
        s, sim = self._state(), self.sim
        act = s["active"]
        if self.bodies:   # the plane-strain points in the slice's mid-plane
            pos = sim.to3(s["x"][act])
            pos[:, 1] = self.info["y_mid"]
            return dict(position_m=pos, velocity_m_s=sim.to3(s["v"][act]), mass_kg=s["mass"][act],
                        volume_m3=s["vol"][act], stress_Pa=sim.stress3(s["sig"][act], s["syy"][act]),
                        id=self.ids[act])
        return dict(position_m=sim.to3(s["x"][act]), velocity_m_s=sim.to3(s["v"][act]),
                    mass_kg=s["mass"][act], volume_m3=s["vol"][act],
                    stress_Pa=sim.stress3(s["sig"][act], s["syy"][act]), id=self.ids[act])

    # -- checkpoints
    def save_state(self, path):
        save_state(self.sim, path, extra={"vmax_prev": self.vmax_prev, "vmax_row": self._vmax_row,
                                          "dts": self.dts})

    def check_state(self, path) -> float:
        """The simulated time (s) of a checkpoint's state, every check passed (mpm.state; before
        ``prepare``, which skips the settling for a resume); CheckpointError otherwise."""
        s, extra = read_state(self.sim, path)
        try:
            check_model_extra(extra)
        except ValueError as e:
            raise CheckpointError(f"{Path(path).name}: {e}") from None
        return float(s["time"])

    def load_state(self, path):
        extra = load_state(self.sim, path, check_extra=check_model_extra)
        self.vmax_prev, self._vmax_row = float(extra["vmax_prev"]), float(extra["vmax_row"])
        self.dts = [float(x) for x in extra["dts"]]
        self._dt = self.sim.dt
        self._export = None

    # -- completion
    def final_attrs(self, loop_wall_s):
        dts, dt = self.dts, self._dt
        return {"dt_min_s": float(min(dts)) if dts else dt, "dt_max_s": float(max(dts)) if dts else dt,
                "points": self.info["n_points"], "points_lost": self.sim.n_lost,
                "mass_lost_kg": self.sim.mass_lost,   # wall time: the writer's wall_seconds
                "taichi_threads": runtime.state()["threads"],
                "env_threads": str(runtime.state()["threads"]),
                "env_threading_layer": "taichi" + (" fast-math" if runtime.state()["fast_math"] else "")}

    def summary(self):
        dts = self.dts or [self._dt]
        return (f"done: {self.sim.steps} steps, {self.info['n_points']} points, dt {min(dts):.3g}–{max(dts):.3g} s, "
                f"mass lost {self.sim.mass_lost:.3g} kg")


def body_values(case, B, slots, y_mid) -> dict:
    """The body columns of a row from the per-slot rates ``B`` (BODY_SLOTS, 4): impulse x, z,
    moment about +y, work, each already divided by the time they were summed over.

    force_N = (F_x, 0, F_z) (N, by the material on the body); torque_Nm about the body's centre
    c: T_y from the node sums, and with the loads uniform along y about the slice's mid-plane
    y_m, T_x = (y_m − c_y) F_z, T_z = −(y_m − c_y) F_x (zero when c lies in that plane); power_W
    the body gives the material (W)."""
    out = {}
    for i, k in slots.items():
        b = case.bodies[i]
        fx, fz, ty, pw = (float(v) for v in B[k])
        ry = y_mid - float(b.centre[1])
        out[body_column(b.name, "force_N")] = np.array([fx, 0.0, fz])
        out[body_column(b.name, "torque_Nm")] = np.array([ry * fz, ty, -ry * fx])
        out[body_column(b.name, "power_W")] = pw
    return out


def make_model(case, log=None) -> MpmModel:
    """The MPM model of ``case`` (the solver entry point the worker calls)."""
    return MpmModel(case, log=log)


def run(case, out_path, progress=None, log=None, checkpoint_path=None, checkpoint_interval_s=None,
        resume=False) -> Path:
    """Run the MPM model of ``case`` through the driver (:func:`cases.driver.run_case`); returns
    the result path. A convenience for tests and scripts."""
    return driver.run_case(make_model, case, out_path, progress=progress, log=log, checkpoint_path=checkpoint_path,
                           checkpoint_interval_s=checkpoint_interval_s, resume=resume)


def _asdict(obj):
    import dataclasses
    return dataclasses.asdict(obj) if dataclasses.is_dataclass(obj) else dict(obj)
