"""The typed records the compiled kernels take: grains, pairs, boundary primitives, their motion,
the contact law, the accumulators and the step's constants.

Each is a :class:`typing.NamedTuple` of numpy arrays and scalars. Why named tuples (issue 26):
numba compiles attribute access on them to a static field load (no boxing, no cost in the inner
loops), functions that take them keep ``cache=True`` (numba's jitclass and structref cannot be
cached or cost a compile per process), and in Python they are ordinary tuples that tests and the
twins in :mod:`dem.reference` read by name. The arrays inside are shared, not copied: a kernel
updates them in place; a field whose array is *replaced* (the pair list at a neighbour rebuild) is
handed over by building a new record (:meth:`dem.system.System.records`).

One rule for kernel writers: inside a ``prange`` loop use only arrays and scalars bound to local
names before the loop (``force = grains.force``), never a record's field (``grains.force[i, 0]``)
nor an inlined helper that takes a record. numba 0.68 compiles both without complaint, but a write
through a record's field there is lost, and each read costs a reference count: the per-grain kernel
ran 3–4× slower that way (measured, issue 26's note). The helpers called in those loops
(:mod:`dem.geometry`, :mod:`dem.law`, :mod:`dem.integrate`) therefore take arrays and scalars; the
records are the kernels' interface. The twins' tests fail if a write goes missing.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np

from .geometry import SHAPES  # noqa: F401 (index = Walls.shape)


class Grains(NamedTuple):
    """The spheres (index i < N)."""

    pos: np.ndarray          # (N, 3) m, centres
    vel: np.ndarray          # (N, 3) m/s
    omega: np.ndarray        # (N, 3) rad/s
    force: np.ndarray        # (N, 3) N, total force of the last evaluation
    torque: np.ndarray       # (N, 3) N·m, about the centre
    radius: np.ndarray       # (N,) m
    mass: np.ndarray         # (N,) kg (1e250 for a fixed grain: m_eff = the other's mass)
    mat: np.ndarray          # (N,) int64 grain material index < M
    inv_mass: np.ndarray     # (N,) 1/kg (0: fixed)
    inv_inertia: np.ndarray  # (N,) 1/(kg·m²), I = 2/5 m r² (0: rotation locked)
    active: np.ndarray       # (N,) bool (False: removed, never touched)
    pos_build: np.ndarray    # (N, 3) m, positions at the last neighbour rebuild


class Pairs(NamedTuple):
    """The Verlet pair list (CSR by i, j ascending, :mod:`dem.neighbours`) and its per-pair slots."""

    i: np.ndarray        # (P,) int32, the first grain (i < j)
    j: np.ndarray        # (P,) int32
    hist: np.ndarray     # (P, 3) m, tangential spring ξ
    rhist: np.ndarray    # (P, 3) N·m, type-C rolling spring (0 rows unless rolling == 2)
    force: np.ndarray    # (P, 3) N, force on i (on j: its negative)
    torque: np.ndarray   # (P, 3) N, n × F: torque on i is r_i·torque, on j r_j·torque
    rtorque: np.ndarray  # (P, 3) N·m, rolling couple on i (on j: its negative); 0 rows without rolling
    gstart: np.ndarray   # (N + 1,) int64, per-grain gather list: pairs of grain i are gidx[gstart[i]:gstart[i+1]]
    gidx: np.ndarray     # (2P,) int32


class Walls(NamedTuple):
    """Boundary primitives w < W in their current pose (:mod:`cases.bodies`, :class:`dem.system.Wall`).

    Panel (shape 0): plane through ``point`` with unit ``normal`` into the domain, in-plane axes
    ``u``, ``v``, extent u ∈ [umin, umax], v ∈ [vmin, vmax] (±inf: an unbounded plane).
    Cylinder shell (shape 1): the inside of radius ``radius`` about the axis through ``point``
    along ``normal``, over 0 ≤ s ≤ umax. Sphere (shape 2): the outside of a sphere of radius
    ``radius`` centred at ``point``.
    """

    point: np.ndarray      # (W, 3) m
    normal: np.ndarray     # (W, 3) unit
    u: np.ndarray          # (W, 3) unit
    v: np.ndarray          # (W, 3) unit
    umin: np.ndarray       # (W,) m
    umax: np.ndarray       # (W,) m
    vmin: np.ndarray       # (W,) m
    vmax: np.ndarray       # (W,) m
    radius: np.ndarray     # (W,) m (cylinder, sphere)
    mu: np.ndarray         # (W,) friction coefficient against grains
    shape: np.ndarray      # (W,) int64: 0 panel, 1 cylinder shell, 2 sphere (SHAPES)
    two_sided: np.ndarray  # (W,) int64: 1 = either face of a panel pushes
    moving: np.ndarray     # (W,) int64: 1 = prescribed motion (its velocity enters the contact)
    moments: np.ndarray    # (W,) int64: 1 = torque and power are summed (bodies, moving walls)
    active: np.ndarray     # (W,) bool
    lin_vel: np.ndarray    # (W, 3) m/s, current linear velocity
    ang_vel: np.ndarray    # (W, 3) rad/s, current angular velocity
    centre: np.ndarray     # (W, 3) m, current centre of rotation / moments
    hist: np.ndarray       # (N, W, 3) m, tangential spring per grain and primitive
    rhist: np.ndarray      # (N or 0, W, 3) N·m, type-C rolling spring




class Motion(NamedTuple):
    """Prescribed motion of each primitive (:mod:`dem.bodies`), from its t = 0 pose."""

    code: np.ndarray        # (W,) int64: 0 fixed, 1 rotation, 2 translation (cases.bodies.MOTION_CODES)
    axis: np.ndarray        # (W, 3) unit rotation axis
    omega: np.ndarray       # (W,) rad/s
    velocity: np.ndarray    # (W, 3) m/s
    start: np.ndarray       # (W,) s
    ramp: np.ndarray        # (W,) s
    ref_point: np.ndarray   # (W, 3) m, t = 0 pose
    ref_normal: np.ndarray  # (W, 3)
    ref_u: np.ndarray       # (W, 3)
    ref_v: np.ndarray       # (W, 3)
    ref_centre: np.ndarray  # (W, 3) m


class Law(NamedTuple):
    """Contact constants per pair of grain materials (a, b) (:func:`cases.derived.contact_parameters`).

    Linear law: k_n = kn_c + kn_m·m_eff (N/m), k_s likewise; Hertz–Mindlin (``law`` 1): kn_c =
    (4/3) E*, ks_c = 8 G* (Pa), scaled by √(R* δ) each step. Dashpots c = g √(m_eff k) with
    g = ``gn``, ``gt``. ``rolling`` 0 none, 1 constant torque, 2 elastic–plastic (μ_r, η_r).
    """

    kn_c: np.ndarray  # (M, M)
    kn_m: np.ndarray  # (M, M) N/(m·kg)
    ks_c: np.ndarray  # (M, M)
    ks_m: np.ndarray  # (M, M)
    gn: np.ndarray    # (M, M) 1
    gt: np.ndarray    # (M, M) 1
    mu: np.ndarray    # (M, M) 1, grain–grain friction
    law: int          # 0 linear spring-dashpot, 1 Hertz–Mindlin (CONTACT_LAWS)
    rolling: int      # 0, 1, 2 (ROLLING_MODELS)
    mu_r: float       # rolling friction μ_r
    eta_r: float      # rolling damping η_r (type C)


CONTACT_LAWS = ("linear", "hertz_mindlin")                         # index = Law.law
ROLLING_MODELS = ("none", "constant_torque", "elastic_plastic")     # index = Law.rolling
PARAMETER_ROWS = ("kn_c", "kn_m", "ks_c", "ks_m", "gn", "gt", "mu")  # cases.derived.contact_parameters' rows


def law_from(params, law: int, rolling: int, mu_r: float, eta_r: float) -> Law:
    """A :class:`Law` from :func:`cases.derived.contact_parameters`' named (M, M) arrays (a mapping
    with the keys ``PARAMETER_ROWS``), or from those arrays stacked in that order into one
    (7, M, M) table (the tests' shorthand: the one place a table is read by position)."""
    if isinstance(params, dict):
        missing = set(PARAMETER_ROWS) - set(params)
        if missing:
            raise KeyError(f"contact parameters missing: {sorted(missing)}")
        rows = {k: np.ascontiguousarray(params[k], dtype=np.float64) for k in PARAMETER_ROWS}
    else:
        table = np.ascontiguousarray(params, dtype=np.float64)
        rows = {k: np.ascontiguousarray(table[r]) for r, k in enumerate(PARAMETER_ROWS)}
    m = rows["kn_c"].shape
    if len(m) != 2 or m[0] != m[1] or any(a.shape != m for a in rows.values()):
        raise ValueError(f"contact parameters must be (M, M) arrays, got shapes {[a.shape for a in rows.values()]}")
    return Law(**rows, law=int(law), rolling=int(rolling), mu_r=float(mu_r), eta_r=float(eta_r))


class Sums(NamedTuple):
    """Per-chunk accumulators, summed by the caller in chunk order (deterministic for any thread count)."""

    wall_force: np.ndarray   # (C, W, 3) N·s (weighted: impulse), BY the grains ON each primitive
    wall_torque: np.ndarray  # (C, W, 3) N·m·s, about each primitive's centre
    wall_power: np.ndarray   # (C, W) J, work each primitive does on the grains
    pressure: np.ndarray     # (C, max(B, 1)) N·s, normal impulse on ``pressure_wall`` per bin of its v axis
    pressure_wall: int       # primitive whose pressure is binned (−1: none)
    nbins: int               # B
    chunk_disp: np.ndarray   # (C,) m, largest |x − x_build| per grain chunk
    chunk_ovl: np.ndarray    # (C,) largest pair overlap / smaller diameter per pair chunk
    wall_ovl: np.ndarray     # (C,) largest primitive overlap / diameter per grain chunk


class Step(NamedTuple):
    """The constants of the time loop."""

    dt: float            # s
    half_skin: float     # m: rebuild when a grain moved further since the last build
    ovl_bound: float     # overlap / d that stops the run
    period_x: float      # m, periodic length along x (0: not periodic)
    period_y: float      # m, periodic length along y (0: not periodic)
    any_moving: bool     # some primitive moves (poses updated every step)
    gravity: np.ndarray  # (3,) m/s²


@dataclass
class State:
    """Everything the time loop needs to continue, by name (:attr:`dem.system.System.state`): what a
    checkpoint holds (:func:`dem.state.save_state`, the file's array names are these field names).

    Shapes as in :class:`Grains`, :class:`Pairs` and :class:`Walls`; ``pstart`` (N + 1,) int64 is the
    pair list's CSR row start by i; ``whist``/``whist_roll`` are ``Walls.hist``/``Walls.rhist``;
    ``w_active`` ``Walls.active``; ``wall_acc``, ``wall_tacc``, ``wall_pacc``, ``p_acc`` the
    :class:`Sums` accumulators (wall_force, wall_torque, wall_power, pressure).
    """

    pos: np.ndarray
    vel: np.ndarray
    omega: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    radius: np.ndarray
    mass: np.ndarray
    mat: np.ndarray
    inv_mass: np.ndarray
    inv_inertia: np.ndarray
    active: np.ndarray
    pos_build: np.ndarray
    whist: np.ndarray
    whist_roll: np.ndarray
    pstart: np.ndarray
    pair_i: np.ndarray
    pair_j: np.ndarray
    hist: np.ndarray
    rhist: np.ndarray
    gravity: np.ndarray
    w_active: np.ndarray
    wall_acc: np.ndarray
    wall_tacc: np.ndarray
    wall_pacc: np.ndarray
    p_acc: np.ndarray

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The array names, in field order."""
        return tuple(f.name for f in fields(cls))

    def arrays(self) -> dict[str, np.ndarray]:
        """name → array (the arrays themselves, not copies)."""
        return {k: getattr(self, k) for k in self.names()}

    def update(self, arrays: dict) -> None:
        """Replace the named arrays (a restored checkpoint); an unknown name is a KeyError."""
        unknown = set(arrays) - set(self.names())
        if unknown:
            raise KeyError(f"not a DEM state array: {sorted(unknown)}")
        for k, a in arrays.items():
            setattr(self, k, a)

    def grains(self) -> Grains:
        """The :class:`Grains` record over these arrays."""
        return Grains(self.pos, self.vel, self.omega, self.force, self.torque, self.radius, self.mass, self.mat,
                      self.inv_mass, self.inv_inertia, self.active, self.pos_build)
