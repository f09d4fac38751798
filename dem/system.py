"""A DEM system: the time-loop state (:class:`dem.records.State`, arrays by name, + scalars) and
the plain-Python step loop around the numba kernels.

Used by the solver (dem.solver), the packing preparation, the benchmark and the tests. Everything
the loop needs to continue lives in ``System.state`` (arrays) and ``System.scalars``, so that a
checkpoint is a dump of both (:func:`dem.state.save_state`). The kernels take the typed records of
:mod:`dem.records`, built over those arrays by :meth:`System.records`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from granbench.cases import detmath
from granbench.cases.bodies import MOTION_CODES, plane_axes
from granbench.cases.driver import BlowUp

from . import accumulate, bodies, integrate, neighbours, pairs, stepper
from .records import (CONTACT_LAWS, ROLLING_MODELS, SHAPES, Motion, Pairs, State, Step, Sums, Walls,  # noqa: F401
                      law_from)


@dataclass
class Wall:
    """A contact primitive: a plane or rectangular panel, the inside of a cylinder shell, or the
    outside of a sphere (``shape = "sphere"``: centre ``point``, radius ``radius``).

    Panel (``shape = "panel"``): ``normal`` points into the domain (the side the grains are on;
    both sides with ``two_sided``); ``u``/``v`` are in-plane axes, with the panel limits along
    them (±inf: unbounded). Cylinder (``shape = "cylinder"``): ``point`` is the start of the
    axis, ``normal`` the unit axis, ``radius`` R, the span 0 ≤ s ≤ ``umax`` along the axis.
    Motion (:mod:`cases.bodies`): ``motion`` "fixed" | "rotation" (``omega`` rad/s about
    ``axis`` through ``centre``) | "translation" (``velocity`` m/s), with ``start``/``ramp`` (s).
    ``body``: index of the case body it belongs to (−1: a chute wall); torque and power are summed
    for the primitives of bodies and for moving walls (the chute's fixed walls report forces only).
    """

    name: str
    point: tuple
    normal: tuple
    friction: float
    u: tuple | None = None
    v: tuple | None = None
    umin: float = -math.inf
    umax: float = math.inf
    vmin: float = -math.inf
    vmax: float = math.inf
    active: bool = True
    shape: str = "panel"
    two_sided: bool = False
    radius: float = 0.0
    body: int = -1
    motion: str = "fixed"
    axis: tuple = (0.0, 0.0, 1.0)
    omega: float = 0.0
    velocity: tuple = (0.0, 0.0, 0.0)
    centre: tuple | None = None
    start: float = 0.0
    ramp: float = 0.0

    def axes(self):
        """(unit normal, u, v): the given in-plane axes, else those of :func:`cases.bodies.plane_axes`."""
        if self.u is not None and self.v is not None:
            n = np.asarray(self.normal, float)
            return n / detmath.norm3(n), np.asarray(self.u, float), np.asarray(self.v, float)
        return plane_axes(self.normal)


def box_walls(lo, hi, friction_base, friction_side, top=False):
    """Base z = lo[2] and four side walls of an axis-aligned box (planes)."""
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    w = [Wall("base", (0, 0, lo[2]), (0, 0, 1), friction_base),
         Wall("x-", (lo[0], 0, 0), (1, 0, 0), friction_side),
         Wall("x+", (hi[0], 0, 0), (-1, 0, 0), friction_side),
         Wall("y-", (0, lo[1], 0), (0, 1, 0), friction_side),
         Wall("y+", (0, hi[1], 0), (0, -1, 0), friction_side)]
    if top:
        w.append(Wall("top", (0, 0, hi[2]), (0, 0, -1), friction_side))
    return w


class DemBlowUp(BlowUp):
    """The integration produced NaN, an overlap beyond the bound or an absurd speed."""


@dataclass
class Health:
    max_overlap_fraction: float = 0.2
    max_speed: float = 100.0


class System:
    """Spheres + walls + contact parameters, stepped with velocity Verlet."""

    def __init__(self, pos, radius, *, density, walls, gravity, dt, skin, kn=None, ks=None, beta=None, mu=None,
                 cpar=None, mat=None, vel=None, omega=None, lock_rotation=False, pressure_wall=None, nbins=0,
                 bounds=None, nchunk=None, health=None, rolling_friction=0.0, fixed=None, history=None,
                 periodic_x=None, rolling_model="none", rolling_damping=0.0, contact_model="linear", periodic_y=None):
        """Contact parameters: either ``kn, ks, beta, mu`` (one stiffness-form material) or
        ``cpar``: :func:`cases.derived.contact_parameters`' named (M, M) arrays (kn_c, kn_m, ks_c,
        ks_m, gn, gt, mu) per pair of grain materials, or the same stacked in that order into one
        (7, M, M) table (:func:`dem.records.law_from`), with ``mat`` (N,) each grain's material.
        ``periodic_x = (x0, L)``: periodic along x over [x0, x0 + L): a grain leaving one side
        re-enters the other (wrapped at each neighbour rebuild; between rebuilds it may lie up to
        skin/2 outside), pairs act across the seam by minimum image, and contacts keep their
        springs (pairs are keyed by grain index, not position). Walls must be invariant along x
        (n·x̂ = 0: the caller's check); ``bounds`` then limit y and z only. ``periodic_y = (y0, L)``: the same
        along y. Pairs of two ``fixed`` grains are not listed (their force acts on nothing).

        ``contact_model``: "linear" or "hertz_mindlin" (then ``cpar`` rows 0 and 2 hold (4/3) E* and
        8 G*, Pa, and rows 4, 5 the Tsuji dashpot factors: :func:`cases.derived.contact_parameters`).
        Rolling resistance (dem.law.rolling_torque): ``rolling_model`` "none" | "constant_torque"
        | "elastic_plastic" with μ_r = ``rolling_friction`` (a non-zero μ_r with "none" is refused)
        and, for "elastic_plastic", η_r = ``rolling_damping`` (0 ≤ η_r < 1). The type-C rolling
        springs live in ``state.rhist`` (pairs) and ``state.whist_roll`` (walls), carried like
        the tangential springs; with the other models those arrays are empty."""
        if contact_model not in CONTACT_LAWS:
            raise ValueError(f"contact_model must be one of {', '.join(CONTACT_LAWS)}, got {contact_model!r}")
        if rolling_model not in ROLLING_MODELS:
            raise ValueError(f"rolling_model must be one of {', '.join(ROLLING_MODELS)}, got {rolling_model!r}")
        if rolling_model == "none" and rolling_friction:
            raise ValueError(f"rolling_friction = {rolling_friction!r} with rolling_model = 'none': choose a rolling "
                             "model or set rolling_friction to 0")
        if not rolling_friction >= 0.0:
            raise ValueError(f"rolling_friction must be ≥ 0, got {rolling_friction!r}")
        if not 0.0 <= rolling_damping < 1.0:
            raise ValueError(f"rolling_damping must lie in [0, 1), got {rolling_damping!r}")
        if rolling_damping and rolling_model != "elastic_plastic":
            raise ValueError(f"rolling_damping = {rolling_damping!r} needs rolling_model = 'elastic_plastic'")
        self.law_code = CONTACT_LAWS.index(contact_model)
        self.rmodel = ROLLING_MODELS.index(rolling_model)
        self.mu_r = float(rolling_friction)
        self.eta_r = float(rolling_damping)
        pos = np.ascontiguousarray(pos, dtype=np.float64)
        n = pos.shape[0]
        radius = np.ascontiguousarray(radius, dtype=np.float64)
        # r·r·r, not r ** 3: NumPy's array power runs SVML on AVX-512 CPUs and libm elsewhere, which
        # differ in the last bit for some radii (cases.detmath); products are the same everywhere
        mass = density * 4.0 / 3.0 * math.pi * (radius * radius * radius)
        inertia = 0.4 * mass * (radius * radius)
        inv_mass = 1.0 / mass
        inv_inertia = np.zeros(n) if lock_rotation else 1.0 / inertia
        if fixed is not None:
            # immovable grains: infinite mass in the contact law (m_eff = m of the other)
            fixed = np.asarray(fixed, bool)
            mass = np.where(fixed, 1e250, mass)
            inv_mass = np.where(fixed, 0.0, inv_mass)
            inv_inertia = np.where(fixed, 0.0, inv_inertia)
        if cpar is None:
            cpar = np.array([kn, 0.0, ks, 0.0, 2.0 * beta, 2.0 * beta, mu], float).reshape(7, 1, 1)
        self.law = law_from(cpar, self.law_code, self.rmodel, self.mu_r, self.eta_r)
        nmat = self.law.kn_c.shape[0]
        mat = np.zeros(n, np.int64) if mat is None else np.ascontiguousarray(mat, dtype=np.int64)
        if mat.shape != (n,) or (n and (mat.min() < 0 or mat.max() >= nmat)):
            raise ValueError(f"grain materials must be {n} indices below {nmat}")
        self.walls = list(walls)
        nw = len(self.walls)
        spring = self.rmodel == 2          # type C keeps a rolling spring per contact
        nchunk = int(nchunk or max(1, min(256, n // 64)))
        self.nchunk = nchunk
        self.state = State(
            pos=pos,
            vel=np.zeros((n, 3)) if vel is None else np.ascontiguousarray(vel, dtype=np.float64).copy(),
            omega=np.zeros((n, 3)) if omega is None else np.ascontiguousarray(omega, dtype=np.float64).copy(),
            force=np.zeros((n, 3)),
            torque=np.zeros((n, 3)),
            radius=radius,
            mass=mass,
            mat=mat,
            inv_mass=inv_mass,
            inv_inertia=inv_inertia,
            active=np.ones(n, np.bool_),
            pos_build=pos.copy(),
            whist=np.zeros((n, nw, 3)),
            whist_roll=np.zeros((n if spring else 0, nw, 3)),
            # pair list + history (key: (pair_i, pair_j))
            pstart=np.zeros(n + 1, np.int64),
            pair_i=np.zeros(0, np.int32),
            pair_j=np.zeros(0, np.int32),
            hist=np.zeros((0, 3)),
            rhist=np.zeros((0, 3)),
            gravity=np.asarray(gravity, float).copy(),
            w_active=np.array([w.active for w in self.walls], np.bool_),
            wall_acc=np.zeros((nchunk, nw, 3)),
            wall_tacc=np.zeros((nchunk, nw, 3)),
            wall_pacc=np.zeros((nchunk, nw)),
            p_acc=np.zeros((nchunk, max(1, nbins))),
        )
        self.scalars = dict(time=0.0, steps=0, rebuilds=0, acc_time=0.0, max_overlap=0.0,
                            lost_mass=0.0, lost_count=0)
        self.dt = float(dt)
        self.skin = float(skin)
        self.density = float(density)
        self.nbins = int(nbins)
        self.pwall = -1 if pressure_wall is None else int(pressure_wall)
        self.bounds = bounds
        self.period, self.period_y_of = ((None if p is None else (float(p[0]), float(p[1]))) for p in (periodic_x, periodic_y))
        self.period_x, self.period_y = (0.0 if p is None else p[1] for p in (self.period, self.period_y_of))
        if any(p is not None and not p[1] > 0 for p in (self.period, self.period_y_of)):
            raise ValueError(f"periodic lengths must be > 0, got periodic_x={periodic_x!r}, periodic_y={periodic_y!r}")
        self._exclude = None if fixed is None or not fixed.any() else fixed
        self.health = health or Health()
        self._set_wall_arrays()
        self._pforce = np.zeros((0, 3))
        self._ptorque = np.zeros((0, 3))
        self._prtorque = np.zeros((0, 3))
        self._gstart = np.zeros(n + 1, np.int64)
        self._gidx = np.zeros(0, np.int32)
        self._chunk_disp = np.zeros(nchunk)
        self._chunk_ovl = np.zeros(nchunk)
        self._wall_ovl = np.zeros(nchunk)
        self.rebuild()
        if history is not None:
            # contact springs of a previous system with the same particles and walls (and the rolling
            # springs when both are type C)
            h_pstart, h_pair_j, h_hist, h_whist = history[:4]
            st = self.state
            neighbours.carry_history(np.asarray(h_pstart, np.int64), np.asarray(h_pair_j, np.int32),
                                     np.asarray(h_hist, float), st.pstart, st.pair_j, st.hist)
            st.whist[:] = h_whist
            if spring and len(history) == 6 and len(history[4]):
                neighbours.carry_history(np.asarray(h_pstart, np.int64), np.asarray(h_pair_j, np.int32),
                                         np.asarray(history[4], float), st.pstart, st.pair_j, st.rhist)
                st.whist_roll[:] = history[5]
        self.compute_forces(dt_hist=0.0, acc_weight=0.0)

    def history(self):
        """(pstart, pair_j, hist, whist): the contact springs, to hand to a new System; with the
        type-C rolling model also (rhist, whist_roll), the rolling springs."""
        s = self.state
        out = (s.pstart.copy(), s.pair_j.copy(), s.hist.copy(), s.whist.copy())
        if self.rmodel == 2:
            out += (s.rhist.copy(), s.whist_roll.copy())
        return out

    def rebuild_gather(self):
        """Recreate the per-particle gather lists from the stored pair list (after a restore)."""
        s = self.state
        self._gstart, self._gidx = neighbours._gather_csr(self.n, s.pstart, s.pair_i, s.pair_j)
        npair = s.pair_i.shape[0]
        self._pforce = np.zeros((npair, 3))
        self._ptorque = np.zeros((npair, 3))
        self._prtorque = np.zeros((npair if self.rmodel else 0, 3))

    # ------------------------------------------------------------ records
    def records(self):
        """(grains, pairs, primitives, sums, step): the :mod:`dem.records` views over the current
        arrays, for the kernels (rebuilt after each neighbour rebuild, which replaces the pair arrays)."""
        s = self.state
        pr = Pairs(s.pair_i, s.pair_j, s.hist, s.rhist, self._pforce, self._ptorque, self._prtorque,
                   self._gstart, self._gidx)
        prim = self.primitives._replace(active=s.w_active, hist=s.whist, rhist=s.whist_roll)
        sums = Sums(s.wall_acc, s.wall_tacc, s.wall_pacc, s.p_acc, self.pwall, self.nbins, self._chunk_disp,
                    self._chunk_ovl, self._wall_ovl)
        step = Step(self.dt, 0.5 * self.skin, float(self.health.max_overlap_fraction), self.period_x,
                    self.period_y, self.any_moving, s.gravity)
        return s.grains(), pr, prim, sums, step

    # ------------------------------------------------------------ set-up
    def _set_wall_arrays(self):
        """The primitives' record (:class:`dem.records.Walls`, current pose) and their motion
        (:class:`dem.records.Motion`, t = 0 pose) from :attr:`walls`."""
        nw = len(self.walls)
        v3 = lambda: np.zeros((nw, 3))  # noqa: E731
        v1 = lambda: np.zeros(nw)  # noqa: E731
        i1 = lambda: np.zeros(nw, np.int64)  # noqa: E731
        pr = Walls(point=v3(), normal=v3(), u=v3(), v=v3(), umin=v1(), umax=v1(), vmin=v1(), vmax=v1(),
                   radius=v1(), mu=v1(), shape=i1(), two_sided=i1(), moving=i1(), moments=i1(),
                   active=self.state.w_active, lin_vel=v3(), ang_vel=v3(), centre=v3(),
                   hist=self.state.whist, rhist=self.state.whist_roll)
        mo = Motion(code=i1(), axis=v3(), omega=v1(), velocity=v3(), start=v1(), ramp=v1(), ref_point=v3(),
                    ref_normal=v3(), ref_u=v3(), ref_v=v3(), ref_centre=v3())
        for k, w in enumerate(self.walls):
            n, u, v = w.axes()
            pr.point[k] = w.point
            pr.normal[k] = n
            pr.u[k] = u
            pr.v[k] = v
            pr.umin[k], pr.umax[k], pr.vmin[k], pr.vmax[k] = w.umin, w.umax, w.vmin, w.vmax
            pr.mu[k] = w.friction
            code = MOTION_CODES[w.motion]
            if w.shape not in SHAPES:
                raise ValueError(f"wall {w.name!r}: shape {w.shape!r} is not one of {', '.join(SHAPES)}")
            pr.shape[k] = SHAPES.index(w.shape)
            pr.two_sided[k] = int(w.two_sided)
            pr.moving[k] = int(code != 0)
            pr.moments[k] = int(w.body >= 0 or code != 0)
            pr.radius[k] = w.radius
            centre = np.asarray(w.centre if w.centre is not None else w.point, float)
            pr.centre[k] = centre
            mo.ref_point[k], mo.ref_normal[k], mo.ref_u[k], mo.ref_v[k], mo.ref_centre[k] = pr.point[k], n, u, v, centre
            ax = np.asarray(w.axis, float)
            mo.code[k] = code
            mo.axis[k] = ax / detmath.norm3(ax)
            mo.omega[k] = w.omega
            mo.velocity[k] = np.asarray(w.velocity, float)
            mo.start[k] = w.start
            mo.ramp[k] = w.ramp
        self.primitives = pr
        self.motion = mo
        self.any_moving = bool(pr.moving.any()) if nw else False

    def update_poses(self, t=None):
        """Moving primitives to their pose at ``t`` (default: the system time)."""
        if self.any_moving:
            bodies.update_poses(self.time if t is None else float(t), self.motion, self.primitives)

    def wall_index(self, name):
        return [w.name for w in self.walls].index(name)

    # ------------------------------------------------------------ views
    @property
    def n(self):
        return self.state.pos.shape[0]

    @property
    def time(self):
        return self.scalars["time"]

    @property
    def steps(self):
        return self.scalars["steps"]

    def kinetic_energy(self):
        s = self.state
        a = s.active & (s.inv_mass > 0)
        kt = 0.5 * float(np.sum(s.mass[a] * np.einsum("ij,ij->i", s.vel[a], s.vel[a])))
        with np.errstate(divide="ignore"):
            inertia = np.where(s.inv_inertia > 0, 1.0 / np.where(s.inv_inertia > 0, s.inv_inertia, 1.0), 0.0)
        kr = 0.5 * float(np.sum(inertia[a] * np.einsum("ij,ij->i", s.omega[a], s.omega[a])))
        return kt, kr

    def active_mass(self):
        """Mass of the active, movable grains, kg."""
        return float(self.state.mass[self.state.active & (self.state.inv_mass > 0)].sum())

    def contacts_per_particle(self):
        """Mean number of particle-particle contacts per active particle (2 × contacts / N; minimum image
        along periodic axes)."""
        s = self.state
        i, j = s.pair_i, s.pair_j
        d = s.pos[j] - s.pos[i]
        for k, L in ((0, self.period_x), (1, self.period_y)):
            if L:
                d[:, k] -= L * np.floor(d[:, k] / L + 0.5)
        touching = np.einsum("ij,ij->i", d, d) < (s.radius[i] + s.radius[j]) ** 2
        return 2.0 * float(touching.sum()) / max(1, int(s.active.sum()))

    def nbytes(self):
        """Bytes held by the loop state (arrays), for the memory-per-particle figure."""
        arrays = list(self.state.arrays().values()) + [self._pforce, self._ptorque, self._prtorque, self._gstart,
                                                        self._gidx]
        return int(sum(a.nbytes for a in arrays if isinstance(a, np.ndarray)))

    # ------------------------------------------------------------ neighbours
    def remove_outside(self):
        """Deactivate particles outside ``bounds = (lo, hi)``; their mass is counted lost."""
        if self.bounds is None:
            return 0
        s = self.state
        (lo, hi), p = self.bounds, s.pos
        ax = [k for k, per in ((0, self.period), (1, self.period_y_of), (2, None)) if per is None]  # none along periodic axes
        out = s.active & (np.any(p[:, ax] < np.asarray(lo)[ax], axis=1) | np.any(p[:, ax] > np.asarray(hi)[ax], axis=1)
                          | ~np.isfinite(p).all(axis=1))
        k = int(out.sum())
        if k:
            self.scalars["lost_mass"] += float(s.mass[out].sum())
            self.scalars["lost_count"] += k
            s.active[out] = False
            s.vel[out] = 0.0
            s.omega[out] = 0.0
            s.force[out] = 0.0
            s.torque[out] = 0.0
            s.whist[out] = 0.0
            if self.rmodel == 2:
                s.whist_roll[out] = 0.0
        return k

    def rebuild(self):
        s = self.state
        self.remove_outside()
        if not np.isfinite(s.pos[s.active]).all():
            raise DemBlowUp(f"non-finite particle position at t = {self.time:.6g} s (step {self.steps})")
        for k, per in ((0, self.period), (1, self.period_y_of)):   # back into [x0, x0 + L): same grain, pairs, springs
            if per is not None:
                s.pos[:, k] = per[0] + np.mod(s.pos[:, k] - per[0], per[1])
        pstart, pair_i, pair_j, gstart, gidx = neighbours.build_pairs(s.pos, s.radius, s.active, self.skin,
                                                                      period=self.period, period_y=self.period_y_of,
                                                                      exclude=self._exclude)
        hist = np.zeros((pair_i.shape[0], 3))
        if s.hist.shape[0]:
            neighbours.carry_history(s.pstart, s.pair_j, s.hist, pstart, pair_j, hist)
        if self.rmodel == 2:    # the rolling springs by the same key
            rhist = np.zeros((pair_i.shape[0], 3))
            if s.rhist.shape[0]:
                neighbours.carry_history(s.pstart, s.pair_j, s.rhist, pstart, pair_j, rhist)
            s.rhist = rhist
        s.update(dict(pstart=pstart, pair_i=pair_i, pair_j=pair_j, hist=hist))
        self._gstart, self._gidx = gstart, gidx
        npair = pair_i.shape[0]
        if self._pforce.shape[0] != npair:
            self._pforce, self._ptorque = np.zeros((npair, 3)), np.zeros((npair, 3))
        if self.rmodel and self._prtorque.shape[0] != npair:
            self._prtorque = np.zeros((npair, 3))
        s.pos_build[:] = s.pos
        self._chunk_disp[:] = 0.0
        self.scalars["rebuilds"] += 1

    # ------------------------------------------------------------ forces
    def compute_forces(self, dt_hist, acc_weight):
        """Forces and torques of the current state (no step); ``dt_hist`` (s) the springs' increment,
        ``acc_weight`` (s) the weight of this evaluation in the wall sums. Returns the largest overlap/d."""
        self.update_poses()
        g, pr, prim, sums, step = self.records()
        ovl_p = 0.0
        if pr.i.shape[0]:
            pairs.pair_forces(g, pr, self.law, dt_hist, self.dt, self._chunk_ovl, (self.period_x, self.period_y))
            ovl_p = self._chunk_ovl.max()
        accumulate.gather(g, pr, prim, self.law, sums, step.gravity, dt_hist, acc_weight, self.dt,
                          accumulate.FORCES_ONLY)
        o = max(ovl_p, self._wall_ovl.max())
        if o > self.scalars["max_overlap"]:
            self.scalars["max_overlap"] = float(o)
        return o

    # ------------------------------------------------------------ stepping
    def step(self, nsteps=1):
        """Advance ``nsteps`` velocity-Verlet steps (compiled driver, dem.stepper)."""
        remaining = int(nsteps)
        drifted = False
        while remaining > 0:
            g, pr, prim, sums, step = self.records()
            done, status, o = stepper.advance(remaining, drifted, self.time, g, pr, prim, self.motion, self.law,
                                              sums, step)
            remaining -= done
            self.scalars["steps"] += done
            self.scalars["time"] += done * self.dt
            self.scalars["acc_time"] += done * self.dt
            if o > self.scalars["max_overlap"]:
                self.scalars["max_overlap"] = float(o)
            if status == stepper.OVERLAP:
                raise DemBlowUp(f"overlap/d = {o:.3g} exceeds max_overlap_fraction = "
                                f"{self.health.max_overlap_fraction:g} at t = {self.time:.6g} s "
                                f"(step {self.steps}); dt too large or stiffness too low?")
            if status == stepper.NEED_REBUILD:
                self.rebuild()
                drifted = True

    def step_python(self, nsteps=1):
        """The same steps, driven from Python kernel by kernel (reference for tests)."""
        s = self.state
        dt = self.dt
        for _ in range(int(nsteps)):
            integrate.kick_drift(s.grains(), dt, self._chunk_disp)
            if not self._chunk_disp.max() <= 0.5 * self.skin:
                self.rebuild()
            self.scalars["time"] += dt  # the forces of this step are those at its end time
            o = self.compute_forces(dt, dt)
            self.scalars["time"] -= dt
            integrate.kick(s.grains(), dt, self.nchunk)
            self.scalars["steps"] += 1
            self.scalars["time"] += dt
            self.scalars["acc_time"] += dt
            if o > self.health.max_overlap_fraction:
                raise DemBlowUp(f"overlap/d = {o:.3g} exceeds max_overlap_fraction at t = {self.time:.6g} s")

    def check_health(self):
        """NaN and speed checks (call every output): raises DemBlowUp."""
        s = self.state
        a = s.active
        v = s.vel[a]
        if not (np.isfinite(v).all() and np.isfinite(s.pos[a]).all() and np.isfinite(s.omega[a]).all()):
            raise DemBlowUp(f"NaN/inf in the particle state at t = {self.time:.6g} s (step {self.steps})")
        if v.size:
            vmax = float(np.sqrt(np.einsum("ij,ij->i", v, v).max()))
            if vmax > self.health.max_speed:
                raise DemBlowUp(f"particle speed {vmax:.3g} m/s exceeds {self.health.max_speed:g} m/s "
                                f"at t = {self.time:.6g} s (step {self.steps})")

    def take_wall_impulse(self, moments=False):
        """(impulse per wall (nw, 3) N·s, normal impulse per pressure bin (nbins,) N·s,
        accumulation time s, max overlap/d) since the last call; with ``moments`` also
        (angular impulse about each primitive's centre (nw, 3) N·m·s, work each primitive did
        on the grains (nw,) J). Resets the accumulators."""
        s = self.state
        imp = s.wall_acc.sum(axis=0)
        pimp = s.p_acc.sum(axis=0)[: self.nbins]
        timp = s.wall_tacc.sum(axis=0)
        work = s.wall_pacc.sum(axis=0)
        t = self.scalars["acc_time"]
        o = self.scalars["max_overlap"]
        for a in (s.wall_acc, s.p_acc, s.wall_tacc, s.wall_pacc):
            a[:] = 0.0
        self.scalars["acc_time"] = 0.0
        self.scalars["max_overlap"] = 0.0
        return (imp, pimp, t, o, timp, work) if moments else (imp, pimp, t, o)
