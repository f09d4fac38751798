"""MPM simulation state and one explicit step, independent of the case schema.

``SimConfig`` holds plain numbers (SI); ``MpmSim`` owns the particle and grid arrays
(Taichi ndarrays, exportable as NumPy with ``export_state`` / ``import_state``) and calls
the kernels of ``mpm.kernels``. ``mpm.solver`` turns a case into a SimConfig and runs the
time loop with outputs; tests build SimConfigs directly.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
import taichi as ti

from granbench.cases import detmath
from granbench.cases.bodies import speed_factor
from granbench.cases.derived import bulk_modulus, shear_modulus
from granbench.mpm import kernels as K
from granbench.mpm import runtime
from granbench.mpm.boundary import N_WALLS

TRANSFERS = {"apic": K.T_APIC, "pic": K.T_PIC, "flip": K.T_FLIP}
MAX_BINS = K.MAX_BINS


@dataclass(frozen=True)
class CylinderWall:
    """A rigid cylinder shell with its axis along y (2-D bodies geometry, inside contact).

    centre: (x, z) of the axis, m; radius R, m; mu: Coulomb friction; omega: angular velocity
    about +y, rad/s (the body's omega times the y component of its unit axis), reached after
    ``start`` + ``ramp`` s with the speed factor s(t) of :func:`cases.bodies.speed_factor`;
    torque_centre: (x, z), m, the point the torque is taken about (None: ``centre``)."""
    centre: tuple
    radius: float
    mu: float
    omega: float = 0.0
    start: float = 0.0
    ramp: float = 0.0
    torque_centre: tuple | None = None


@dataclass(frozen=True)
class PlaneWall:
    """A fixed rigid half-plane (2-D bodies geometry): ``point`` (x, z), m; ``normal`` (x, z)
    into the material (normalised by MpmSim); mu; torque_centre (x, z), m (None: ``point``)."""
    point: tuple
    normal: tuple
    mu: float
    torque_centre: tuple | None = None


@dataclass(kw_only=True)
class SimConfig:
    """Plain numbers (SI) of one simulation. No physics defaults: the geometry, gravity,
    material and base-wall friction are required (``mpm.solver.build`` takes them from
    the case, tests state them); only numerical knobs and the optional walls (None =
    absent) have defaults."""
    dim: int
    dx: float
    # grid covers [lo - pad*dx, hi + pad*dx] along each axis (chute frame, dim axes:
    # 2-D (x, z), 3-D (x, y, z)); particles leaving [lo, hi] are removed
    lo: tuple
    hi: tuple
    pad: int = 3
    gravity: tuple
    # material
    density: float                   # bulk density of the continuum, kg/m^3
    E: float                         # Pa
    nu: float
    phi: float = 0.0                 # rad (mohr_coulomb)
    psi: float = 0.0                 # rad (mohr_coulomb)
    cohesion: float = 0.0            # Pa (mohr_coulomb)
    plastic: bool = True             # False: linear elastic (verification)
    # plastic model: "mohr_coulomb" (phi, psi, cohesion) or "mu_i" (the μ(I) rheology,
    # mpm.constitutive.mu_i_return3: mu_s, mu_2, I0, grain diameter d (m), grain density ρs)
    model: str = "mohr_coulomb"
    mu_s: float | None = None
    mu_2: float | None = None
    I0: float | None = None
    grain_diameter: float | None = None
    grain_density: float | None = None
    # periodic along x over [lo.x, hi.x): the grid's x columns are exactly one period
    # (no padding along x; (hi.x - lo.x) / dx a whole multiple of 4 cells, at least 8), points
    # leaving one side re-enter the other; the x walls (back, gate, retaining) must be off
    periodic_x: bool = False
    # transfer
    transfer: str = "apic"
    flip_blend: float = 0.95
    damping: float = 0.0             # viscous grid damping rate, 1/s
    # walls (friction coefficients; None disables the wall)
    mu_base: float | None
    mu_back: float | None = None
    mu_retaining: float | None = None
    retaining_x: float = 0.0
    retaining_h: float = 0.0
    retaining_thickness: float = 0.0
    mu_gate: float | None = None
    gate_x: float = 0.0
    mu_lateral: float | None = None
    lateral_half_width: float = 0.0
    pressure_bins: int = 0
    # out-of-plane thickness in 2-D (particle volumes carry it; forces are in N)
    thickness: float = 1.0
    # verification only (2-D): grid velocity prescribed as a rigid rotation at rate
    # rotation_rate (rad/s, about +y) around rotation_center (x, z); None = off
    rotation_rate: float | None = None
    rotation_center: tuple = (0.0, 0.0)
    # bodies geometry (2-D only; then the step is mpm.kernels.step_bodies and the chute walls
    # above are normally all None): one rotating cylinder, fixed planes (at most
    # mpm.kernels.MAX_PLANES); bodies_at_rest holds the cylinder still (preparation)
    cylinder: CylinderWall | None = None
    planes: tuple = ()
    bodies_at_rest: bool = False


class MpmSim:
    def __init__(self, cfg: SimConfig, n_capacity: int):
        if runtime.state() is None:
            raise RuntimeError("call mpm.runtime.init() first")
        self.cfg = cfg
        dim = self.dim = int(cfg.dim)
        if dim not in (2, 3):
            raise ValueError(f"dim must be 2 or 3, got {dim}")
        if len(cfg.lo) != dim or len(cfg.hi) != dim or len(cfg.gravity) != dim:
            raise ValueError("lo, hi, gravity must have dim components")
        self.mode = TRANSFERS[cfg.transfer]
        # a bodies geometry steps with mpm.kernels.step_bodies (2-D only)
        self.bodies = cfg.cylinder is not None or bool(cfg.planes)
        if self.bodies and dim != 2:
            raise ValueError("bodies (cylinder, planes) are implemented in 2-D (plane strain in x-z) only")
        if len(cfg.planes) > K.MAX_PLANES:
            raise ValueError(f"at most {K.MAX_PLANES} planes, got {len(cfg.planes)}")
        self._w_pushed = 0.0
        self.fdt = runtime.np_float()
        f = runtime.ti_float()
        dx = cfg.dx
        lo = np.asarray(cfg.lo, float)
        hi = np.asarray(cfg.hi, float)
        self.origin = lo - cfg.pad * dx
        nn = np.ceil((hi - lo) / dx).astype(int) + 2 * cfg.pad + 1
        if cfg.periodic_x:
            cols = (hi[0] - lo[0]) / dx
            if abs(cols - round(cols)) > 1e-9 * cols or round(cols) % (2 * K.SLAB) or round(cols) < 4 * K.SLAB:
                raise ValueError(f"periodic_x: the period {hi[0] - lo[0]} m must be a whole multiple of "
                                 f"{2 * K.SLAB} cells of {dx} m, at least {4 * K.SLAB} cells (got {cols:.6g})")
            if any(m is not None for m in (cfg.mu_back, cfg.mu_retaining, cfg.mu_gate)):
                raise ValueError("periodic_x: the back wall, gate and retaining wall must be off (None)")
            if cfg.cylinder is not None or cfg.planes:
                raise ValueError("periodic_x is implemented for the chute step, not for bodies")
            self.origin[0] = lo[0]
            nn[0] = int(round(cols))
        self.nn = nn
        self.n_nodes = int(np.prod(nn))
        self.N = int(n_capacity)
        N = max(self.N, 1)
        self.lay = K.layout(dim)
        self.P = ti.ndarray(f, (N, self.lay["n"]))
        self.Gr = ti.ndarray(f, (self.n_nodes, K.n_grid_cols(dim)))
        self.prm = ti.ndarray(f, K.N_PARAMS)
        self.acc = ti.ndarray(f, K.N_ACC)
        # periodic: exactly nn.x / SLAB slabs, an even count (the P2G colours alternate
        # across the seam too)
        self.n_slabs = int(nn[0] // K.SLAB) if cfg.periodic_x else int(nn[0] // K.SLAB + 1)
        self.Ibuf = ti.ndarray(ti.i32, K.ibuf_size(self.n_slabs, N))
        self.acc.fill(0)
        self.dt = 0.0
        self.time = 0.0
        self.steps = 0
        self.mass_lost = 0.0
        self.n_lost = 0
        self.x0 = None
        self.n_particles = 0
        self.imp_time = 0.0
        self.max_speed_interval = 0.0
        self.set_params()

    # ------------------------------------------------------------------ params
    def set_params(self, **changes):
        """Update config fields (e.g. gravity, damping, mu_gate=None) and push them."""
        if changes:
            self.cfg = dataclasses.replace(self.cfg, **changes)
        c = self.cfg
        dim = self.dim
        p = np.zeros(K.N_PARAMS)
        p[K.P_DT] = self.dt
        p[K.P_DX] = c.dx
        p[K.P_INV_DX] = 1.0 / c.dx
        p[K.P_ORIGIN:K.P_ORIGIN + dim] = self.origin
        p[K.P_GRAV:K.P_GRAV + dim] = c.gravity
        Km, Gm = float(bulk_modulus(c.E, c.nu)), float(shear_modulus(c.E, c.nu))
        self.K_mod, self.G_mod = Km, Gm
        p[K.P_K] = Km
        p[K.P_G] = Gm
        p[K.P_SPHI] = detmath.sin(c.phi)
        p[K.P_SPSI] = detmath.sin(c.psi)
        p[K.P_KC] = 2.0 * c.cohesion * detmath.cos(c.phi)
        p[K.P_PAPEX] = c.cohesion / detmath.tan(c.phi) if c.phi > 0 else 0.0
        if c.model == "mu_i":
            need = dict(mu_s=c.mu_s, mu_2=c.mu_2, I0=c.I0, grain_diameter=c.grain_diameter,
                        grain_density=c.grain_density)
            bad = [k for k, v in need.items() if v is None or not v > 0]
            if bad or not c.mu_2 > c.mu_s or c.cohesion:
                raise ValueError(f"model mu_i needs mu_s, mu_2 > mu_s, I0, grain_diameter, grain_density > 0 and "
                                 f"no cohesion (bad: {bad or 'mu_2 <= mu_s or cohesion'})")
            p[K.P_MODEL] = 1.0
            p[K.P_MUS], p[K.P_MU2], p[K.P_I0] = c.mu_s, c.mu_2, c.I0
            p[K.P_DGRAIN], p[K.P_RHOS] = c.grain_diameter, c.grain_density
            p[K.P_KC] = p[K.P_PAPEX] = 0.0
        elif c.model != "mohr_coulomb":
            raise ValueError(f"unknown model {c.model!r} (mohr_coulomb or mu_i)")
        p[K.P_PLASTIC] = 1.0 if c.plastic else 0.0
        p[K.P_DAMP] = c.damping
        p[K.P_FLIP] = c.flip_blend
        p[K.P_RHO] = c.density

        def wall(on_idx, mu_idx, mu):
            p[on_idx] = 0.0 if mu is None else 1.0
            p[mu_idx] = 0.0 if mu is None else mu

        wall(K.P_BASE_ON, K.P_MU_BASE, c.mu_base)
        wall(K.P_BACK_ON, K.P_MU_BACK, c.mu_back)
        wall(K.P_RET_ON, K.P_MU_RET, c.mu_retaining)
        p[K.P_RET_X] = c.retaining_x
        p[K.P_RET_H] = c.retaining_h
        p[K.P_RET_T] = c.retaining_thickness
        wall(K.P_GATE_ON, K.P_MU_GATE, c.mu_gate)
        p[K.P_GATE_X] = c.gate_x
        wall(K.P_LAT_ON, K.P_MU_LAT, c.mu_lateral)
        p[K.P_LAT_HW] = c.lateral_half_width
        if c.pressure_bins > MAX_BINS:
            raise ValueError(f"at most {MAX_BINS} wall pressure bins, got {c.pressure_bins}")
        p[K.P_NBINS] = c.pressure_bins
        p[K.P_LO:K.P_LO + dim] = c.lo
        p[K.P_HI:K.P_HI + dim] = c.hi
        if c.periodic_x:
            p[K.P_PERIOD] = c.hi[0] - c.lo[0]
            p[K.P_LO], p[K.P_HI] = -1e300, 1e300     # wrapped along x, never removed
        p[K.P_NN:K.P_NN + dim] = self.nn
        p[K.P_NSLAB] = self.n_slabs
        if c.rotation_rate is not None:
            if dim != 2:
                raise ValueError("prescribed rotation is implemented in 2-D only")
            p[K.P_ROT_ON] = 1.0
            p[K.P_ROT_W] = c.rotation_rate
            p[K.P_ROT_CX], p[K.P_ROT_CZ] = c.rotation_center
        if self.bodies:
            self._body_params(p)
        self.prm.from_numpy(p.astype(self.fdt))

    def _body_params(self, p):
        """Write the bodies' slots of the parameter vector ``p`` (2-D)."""
        c = self.cfg
        cy = c.cylinder
        if cy is not None:
            p[K.P_CYL_ON] = 1.0
            p[K.P_CYL_C:K.P_CYL_C + 2] = cy.centre
            p[K.P_CYL_R] = cy.radius
            p[K.P_CYL_MU] = cy.mu
            p[K.P_CYL_TC:K.P_CYL_TC + 2] = cy.centre if cy.torque_centre is None else cy.torque_centre
            # the wall's rate for the next step (MpmSim.step keeps it current)
            w = self.wall_rate(self.time + self.dt)
            p[K.P_CYL_W] = w
            self._w_pushed = w
        p[K.P_NPLANE] = len(c.planes)
        for q, pl in enumerate(c.planes):
            b = K.P_PLANE + q * K.PLANE_W
            nrm = np.asarray(pl.normal, float)
            nrm = nrm / math.sqrt(nrm[0] * nrm[0] + nrm[1] * nrm[1])
            tc = pl.point if pl.torque_centre is None else pl.torque_centre
            p[b + K.PL_PX], p[b + K.PL_PZ] = pl.point
            p[b + K.PL_NX], p[b + K.PL_NZ] = nrm
            p[b + K.PL_MU] = pl.mu
            p[b + K.PL_TCX], p[b + K.PL_TCZ] = tc

    def wall_rate(self, t: float) -> float:
        """Angular velocity (rad/s, about +y) of the cylinder at time t: s(t) omega
        (cases.bodies.speed_factor), 0 while ``bodies_at_rest`` or without a cylinder."""
        cy = self.cfg.cylinder
        if cy is None or self.cfg.bodies_at_rest or cy.omega == 0.0:
            return 0.0
        return speed_factor(t, cy.start, cy.ramp) * cy.omega

    def set_dt(self, dt: float):
        self.dt = float(dt)
        self.set_params()

    # --------------------------------------------------------------- particles
    def set_particles(self, x, vol, v=None, sig=None, syy=None, mass=None, active=None):
        """Load particles (positions (n, dim), volumes (n,) in m^3 including the 2-D
        thickness). Mass defaults to density * volume. Remaining capacity is inactive."""
        n = len(x)
        if n > self.N:
            raise ValueError(f"{n} particles exceed capacity {self.N}")
        dim = self.dim
        L = self.lay
        P = np.zeros((max(self.N, 1), L["n"]))
        x = np.asarray(x, float).reshape(n, dim)
        self.x0 = x.copy()
        P[:n, L["x"]:L["x"] + dim] = x
        if v is not None:
            P[:n, L["v"]:L["v"] + dim] = v
        if sig is not None:
            P[:n, L["sig"]:L["sig"] + dim * dim] = np.asarray(sig, float).reshape(n, dim * dim)
        if syy is not None:
            P[:n, L["syy"]] = syy
        vol = np.broadcast_to(np.asarray(vol, float), (n,))
        P[:n, L["vol"]] = vol
        P[:n, L["mass"]] = self.cfg.density * vol if mass is None else mass
        P[:n, L["active"]] = 1.0 if active is None else np.asarray(active, float)
        self.P.from_numpy(P.astype(self.fdt))
        self.n_particles = n

    def get(self, name: str) -> np.ndarray:
        """One particle quantity as NumPy: x, v (n, dim), C, sig (n, dim, dim), syy, vol,
        mass (n,), active (n,) bool."""
        n, dim, L = self.n_particles, self.dim, self.lay
        P = self.P.to_numpy()[:n].astype(float)
        return self._col(P, name)

    def _col(self, P, name):
        dim, L = self.dim, self.lay
        o = L[name]
        if name in ("x", "v"):
            return P[:, o:o + dim].copy()
        if name in ("C", "sig"):
            return P[:, o:o + dim * dim].reshape(-1, dim, dim).copy()
        if name == "active":
            return P[:, o] != 0.0
        return P[:, o].copy()

    # -------------------------------------------------------------------- step
    def reset_impulses(self):
        a = self.acc.to_numpy()
        a[: K.A_STATS] = 0.0
        self.acc.from_numpy(a)
        self.imp_time = 0.0
        self.max_speed_interval = 0.0

    def probe_wall_forces(self):
        """Instantaneous wall forces (N_WALLS, 3) and retaining-wall pressure-bin forces of
        the current state, from one step whose effect on the state is then undone."""
        saved = self.export_state()
        self.reset_impulses()
        self.step(1)
        F = self.wall_impulse() / self.dt
        Pb = self.pressure_impulse() / self.dt
        self.import_state(saved)
        self.reset_impulses()
        return F, Pb

    def step(self, n: int = 1):
        """n explicit steps (one fused kernel launch each). Statistics accumulate until
        ``read_stats``; wall impulses until ``reset_impulses``."""
        if self.dt <= 0:
            raise RuntimeError("set_dt() first")
        if self.bodies:
            # step k (0-based) ends at t_k+1 = time + (k + 1) dt; the cylinder's wall velocity
            # in its grid update is that of t_k+1 (the grid velocity is the new one), pushed
            # only when it changes (during the ramp)
            for k in range(n):
                w = self.wall_rate(self.time + (k + 1) * self.dt)
                if w != self._w_pushed:
                    self.prm[K.P_CYL_W] = w
                    self._w_pushed = w
                K.step_bodies(self.dim, self.mode, self.P, self.Gr, self.prm, self.acc, self.Ibuf)
            self.time += n * self.dt
            self.steps += n
            self.imp_time += n * self.dt
            return
        for _ in range(n):
            K.step(self.dim, self.mode, self.P, self.Gr, self.prm, self.acc, self.Ibuf)
        self.time += n * self.dt
        self.steps += n
        self.imp_time += n * self.dt

    def read_acc(self) -> np.ndarray:
        return self.acc.to_numpy().astype(float)

    def read_stats(self) -> dict:
        """Max particle speed, NaN count, plastic point-steps and lost mass since the last
        call; resets those accumulators (not the wall impulses)."""
        a = self.acc.to_numpy()
        st = a[K.A_STATS:].astype(float).copy()
        a[K.A_STATS:] = 0.0
        self.acc.from_numpy(a)
        self.mass_lost += float(st[K.S_MLOST])
        self.n_lost += int(round(st[K.S_NLOST]))
        self.max_speed_interval = max(self.max_speed_interval, float(st[K.S_VMAX]))
        return {"vmax": float(st[K.S_VMAX]), "nan": int(st[K.S_NAN]),
                "plastic": int(st[K.S_NPLASTIC]), "mass_lost": float(st[K.S_MLOST]),
                "n_lost": int(round(st[K.S_NLOST]))}

    # ------------------------------------------------------------------ export
    def wall_impulse(self) -> np.ndarray:
        """(N_WALLS, 3) impulse by the material on each wall since reset, N s."""
        return self.read_acc()[K.A_WALL:K.A_WALL + N_WALLS * 3].reshape(N_WALLS, 3)

    def pressure_impulse(self) -> np.ndarray:
        return self.read_acc()[K.A_PRES:K.A_PRES + self.cfg.pressure_bins]

    def body_impulse(self) -> np.ndarray:
        """(BODY_SLOTS, 4) per body slot (0 the cylinder, 1 + q plane q) since reset: the
        impulse by the material on the body along x and z (N s), its moment about +y through
        the body's torque centre (N m s) and the work the body did on the material (J)."""
        return self.read_acc()[K.A_BODY:K.A_BODY + K.BODY_SLOTS * K.BODY_W].reshape(K.BODY_SLOTS, K.BODY_W)

    def probe_body_forces(self) -> np.ndarray:
        """:meth:`body_impulse` / dt of one step from the current state, whose effect on the
        state is then undone: the instantaneous force (N), torque (N m) and power (W)."""
        saved = self.export_state()
        self.reset_impulses()
        self.step(1)
        B = self.body_impulse() / self.dt
        self.import_state(saved)
        self.reset_impulses()
        return B

    def export_state(self) -> dict:
        """All evolving state as NumPy arrays (for checkpoints and tests)."""
        n = self.n_particles
        P = self.P.to_numpy()[:n].astype(float)
        out = {k: self._col(P, k) for k in ("x", "v", "C", "sig", "syy", "vol", "mass", "active")}
        out.update({"x0": None if self.x0 is None else self.x0.copy(), "time": self.time,
                    "steps": self.steps, "mass_lost": self.mass_lost, "n_lost": self.n_lost,
                    "dt": self.dt, "acc": self.read_acc(), "imp_time": self.imp_time})
        return out

    def import_state(self, s: dict):
        self.set_particles(s["x"], s["vol"], v=s["v"], sig=s["sig"], syy=s["syy"],
                           mass=s["mass"], active=s["active"])
        P = self.P.to_numpy()
        n = len(s["x"])
        o = self.lay["C"]
        P[:n, o:o + self.dim ** 2] = np.asarray(s["C"]).reshape(n, -1)
        self.P.from_numpy(P)
        if s.get("x0") is not None:
            self.x0 = np.asarray(s["x0"])
        self.time, self.steps = float(s["time"]), int(s["steps"])
        self.mass_lost, self.n_lost = float(s["mass_lost"]), int(s["n_lost"])
        if "acc" in s:
            self.acc.from_numpy(np.asarray(s["acc"], self.fdt))
            self.imp_time = float(s.get("imp_time", 0.0))
        self.set_dt(s["dt"])

    def stress3(self, sig=None, syy=None) -> np.ndarray:
        """(n, 3, 3) Cauchy stress in the chute frame (2-D: y row/column = s_yy)."""
        sig = self.get("sig") if sig is None else sig
        if self.dim == 3:
            return sig
        syy = self.get("syy") if syy is None else syy
        out = np.zeros((len(sig), 3, 3))
        out[:, 0, 0] = sig[:, 0, 0]
        out[:, 0, 2] = out[:, 2, 0] = sig[:, 0, 1]
        out[:, 2, 2] = sig[:, 1, 1]
        out[:, 1, 1] = syy
        return out

    def to3(self, a: np.ndarray) -> np.ndarray:
        """(n, dim) -> (n, 3) chute frame vectors (2-D: y = 0)."""
        if self.dim == 3:
            return a
        out = np.zeros((len(a), 3))
        out[:, 0] = a[:, 0]
        out[:, 2] = a[:, 1]
        return out


def fill_box(lo, hi, dx, ppc, thickness=1.0, dim=2):
    """Regular lattice of material points filling the box [lo, hi]: ppc points per cell
    per direction, at the Gauss-like positions (i + 0.5)/ppc within each cell.
    Returns (x (n, dim), volume per point incl. 2-D thickness)."""
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    h = dx / ppc
    counts = np.maximum(np.round((hi - lo) / h).astype(int), 1)
    axes = [lo[d] + (np.arange(counts[d]) + 0.5) * (hi[d] - lo[d]) / counts[d] for d in range(dim)]
    grid = np.meshgrid(*axes, indexing="ij")
    x = np.stack([g.ravel() for g in grid], axis=1)
    vol = float(np.prod((hi - lo) / counts)) * (thickness if dim == 2 else 1.0)
    return x, vol
