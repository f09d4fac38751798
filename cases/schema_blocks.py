"""The dataclasses of a case file's blocks (``[geometry]``, ``[[bodies]]``, ``[material]``,
``[contact]``, ``[[grain_materials]]``, ``[continuum]``, ``[preparation]``, ``[output]``, ``[run]``,
``[reference]``) and :func:`spec`, how each of their fields declares its unit, doc and range.

:mod:`cases.schema` holds the case itself (:class:`cases.schema.Case`), the bounds on text and
output, the hash rules and the numerics blocks, and re-exports every name here; its docstring
gives the conventions (units, angles, the chute frame) these fields follow.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from . import detmath
from .derived import G

Vec3 = tuple
"""A vector of three numbers in the case frame (``[x, y, z]`` in TOML); the loader checks it."""


def spec(unit: str, doc: str, *, default: Any = dataclasses.MISSING, gt=None, ge=None,
         lt=None, le=None, choices=None, required_if=None, only_if=None, max_len=None):
    """Declare a case field: unit ("1" for dimensionless), doc, default, range.

    A field without ``default`` is required. ``default=None`` marks an optional
    field that the physics does not need unless another key asks for it
    (``required_if=("key", value)`` makes that rule explicit); ``only_if=("key", value)``: the
    field belongs to that choice of another key and is an error under any other. ``max_len``: the
    longest string (or list item) allowed, default :data:`MAX_TEXT_CHARS`.
    """
    md = dict(unit=unit, doc=doc, gt=gt, ge=ge, lt=lt, le=le, choices=choices,
              required_if=required_if, only_if=only_if, max_len=max_len)
    if default is dataclasses.MISSING:
        return field(metadata=md)
    return field(default=default, metadata=md)


@dataclass(frozen=True, kw_only=True)
class Geometry:
    """The chute frame (kind = "chute"), or a vessel made only of the listed bodies (kind = "bodies").

    chute: chute, sample box, gate and retaining wall, in the chute frame (module docstring).
    bodies: a lab frame with z up, gravity (0, 0, −g), the boundaries are the ``[[bodies]]``
    list and grains outside ``[domain_lo_m, domain_hi_m]`` leave the domain.
    """

    kind: str = spec("1", "chute (the chute frame and its walls) or bodies (only the [[bodies]] list, lab frame, "
                     "z up)", default="chute", choices=("chute", "bodies"))
    chute_length_m: Optional[float] = spec("m", "length of the chute base from the back wall (x = 0) to its end",
                                           default=None, gt=0, required_if=("kind", "chute"))
    chute_width_m: Optional[float] = spec("m", "channel width W between the lateral walls (y = ±W/2)", default=None,
                                          gt=0, required_if=("kind", "chute"))
    inclination_deg: Optional[float] = spec("deg", "chute inclination θ to the horizontal; in a periodic bodies "
                                            "case (periodic_x) the tilt of gravity g(sin θ, 0, −cos θ), the plane "
                                            "z = 0 then an incline with x downhill", default=None, ge=0,
                                            lt=90, required_if=("kind", "chute"))
    gate_x_m: Optional[float] = spec("m", "gate position; the sample fills x ∈ [0, gate_x] behind it", default=None,
                                     gt=0, required_if=("kind", "chute"))
    sample_height_m: Optional[float] = spec("m", "height of the sample box normal to the base", default=None, gt=0,
                                            required_if=("kind", "chute"))
    retaining_wall: Optional[bool] = spec("1", "whether a rigid retaining wall closes the chute", default=None,
                                          required_if=("kind", "chute"))
    wall_x_m: Optional[float] = spec("m", "retaining-wall position along x (normal −x)", default=None,
                                     gt=0, required_if=("retaining_wall", True))
    wall_height_m: Optional[float] = spec("m", "retaining-wall height above the base", default=None,
                                          gt=0, required_if=("retaining_wall", True))
    domain_lo_m: Optional[Vec3] = spec("m", "bodies: lower corner of the domain box (grains leaving it are removed, "
                                       "their mass counted lost)", default=None, required_if=("kind", "bodies"))
    domain_hi_m: Optional[Vec3] = spec("m", "bodies: upper corner of the domain box", default=None,
                                       required_if=("kind", "bodies"))
    periodic_x: bool = spec("1", "bodies, DEM: periodic along x over [domain_lo_m.x, domain_hi_m.x) (a grain "
                            "leaving one side re-enters the other with its contacts); every body a plane "
                            "with normal·x = 0", default=False)
    periodic_y: bool = spec("1", "bodies, DEM: periodic along y over [domain_lo_m.y, domain_hi_m.y), as periodic_x "
                            "(with both, a doubly periodic layer); every body a plane with normal·y = 0",
                            default=False)

    @property
    def is_chute(self) -> bool:
        return self.kind == "chute"

    @property
    def inclination_rad(self) -> float:
        """θ in radians; a bodies case without inclination_deg (not required there) is level: 0."""
        return 0.0 if self.inclination_deg is None else math.radians(self.inclination_deg)

    @property
    def gravity(self) -> np.ndarray:
        """Gravity after release, m/s², shape (3,): g(sin θ, 0, −cos θ) in the chute frame,
        (0, 0, −g) in the lab frame of a bodies geometry (tilted the same way by inclination_deg
        in a periodic bodies case)."""
        t = self.inclination_rad
        return np.array([G * detmath.sin(t), 0.0, -G * detmath.cos(t)])

    @property
    def sample_volume_m3(self) -> float:
        return self.gate_x_m * self.chute_width_m * self.sample_height_m

    @property
    def travel_m(self) -> Optional[float]:
        """Gate-to-wall distance, m (None without a retaining wall)."""
        return None if self.wall_x_m is None else self.wall_x_m - self.gate_x_m


BODY_KINDS = ("plane", "panel", "cylinder", "blades", "sphere")
# the optional shape keys each kind reads (the loader refuses the others; the rest of a kind's keys
# are required unless they have a default)
BODY_KEYS = {"plane": {"normal"}, "panel": {"edge_u_m", "edge_v_m"},
             "cylinder": {"axis", "radius_m", "length_m", "caps"},
             "blades": {"axis", "radius_m", "length_m", "count", "hub_radius_m", "phase_deg"},
             "sphere": {"radius_m"}}
MOTIONS = ("fixed", "rotation", "translation")


@dataclass(frozen=True, kw_only=True)
class Body:
    """A rigid boundary body with a prescribed motion (``[[bodies]]``, DESIGN.md §3).

    Shapes (lab frame, every vector in m or as a direction):

    * ``plane``: through ``point_m`` with ``normal`` pointing into the domain (one-sided).
    * ``panel``: the parallelogram ``point_m + a edge_u_m + b edge_v_m``, a, b ∈ [0, 1]; two-sided
      (a grain is pushed off whichever face it touches, and off its edges).
    * ``cylinder``: a shell of ``radius_m`` around the axis through ``point_m`` along ``axis``,
      from ``point_m`` to ``point_m + length_m axis``; grains are inside it. ``caps`` closes
      the start, the end, both or neither with a flat (square, side 2R) one-sided end wall.
    * ``blades``: ``count`` flat two-sided blades (panels) through the axis at ``point_m`` along
      ``axis``: blade k spans radii [hub_radius_m, radius_m] in the direction at angle
      ``phase_deg + 360 k/count`` from the reference direction e1 and ``length_m`` along the axis.
      e1 = the unit part of x̂ perpendicular to the axis (ŷ if the axis is along x).
    * ``sphere``: a rigid sphere obstacle of ``radius_m`` centred at ``point_m``; grains are outside
      it. It rotates about ``axis`` through ``centre_m`` or translates like any body.

    Motion (a rigid motion from the pose above at t = 0): ``fixed``; ``rotation`` at
    ``angular_velocity_rad_s`` (right-handed about ``axis``) about the axis through ``centre_m``
    (default ``point_m``); ``translation`` at ``velocity_m_s``. The speed is 0 before
    ``start_time_s``, grows linearly over ``ramp_time_s``, then stays constant. Outputs per body:
    force by the grains on it (N), their torque about its centre (N·m) and the power it gives the
    grains (W), interval means.
    """

    name: str = spec("1", "body name (letters, digits, _ and -): names its result columns")
    kind: str = spec("1", "shape: plane, panel, cylinder, blades or sphere (the keys each reads: Body docstring)",
                     choices=BODY_KINDS)
    friction: float = spec("1", "Coulomb friction coefficient grain–body", ge=0)
    point_m: Vec3 = spec("m", "plane: a point on it; panel: a corner; cylinder, blades: the start of the axis; "
                         "sphere: its centre")
    normal: Optional[Vec3] = spec("1", "plane: normal into the domain", default=None, required_if=("kind", "plane"))
    edge_u_m: Optional[Vec3] = spec("m", "panel: first edge from the corner", default=None,
                                    required_if=("kind", "panel"))
    edge_v_m: Optional[Vec3] = spec("m", "panel: second edge from the corner", default=None,
                                    required_if=("kind", "panel"))
    axis: Optional[Vec3] = spec("1", "cylinder, blades: axis direction; rotation: the rotation axis", default=None)
    radius_m: Optional[float] = spec("m", "cylinder: inner radius; blades: outer (tip) radius; sphere: its radius",
                                    default=None, gt=0)
    length_m: Optional[float] = spec("m", "cylinder, blades: extent along the axis from point_m", default=None, gt=0)
    caps: str = spec("1", "cylinder: which ends are closed", default="both", choices=("both", "start", "end", "none"))
    count: Optional[int] = spec("1", "blades: number of blades", default=None, ge=1, le=64,
                                required_if=("kind", "blades"))
    hub_radius_m: float = spec("m", "blades: inner radius where the blades start", default=0.0, ge=0)
    phase_deg: float = spec("deg", "blades: angle of the first blade from e1", default=0.0)
    motion: str = spec("1", "prescribed motion: fixed, rotation or translation", default="fixed", choices=MOTIONS)
    angular_velocity_rad_s: Optional[float] = spec("rad/s", "rotation: angular velocity about the axis "
                                                   "(right-handed)", default=None, required_if=("motion", "rotation"))
    centre_m: Optional[Vec3] = spec("m", "rotation: a point on the rotation axis (default point_m)", default=None)
    velocity_m_s: Optional[Vec3] = spec("m/s", "translation: velocity", default=None,
                                        required_if=("motion", "translation"))
    start_time_s: float = spec("s", "the motion starts at this time after release", default=0.0, ge=0)
    ramp_time_s: float = spec("s", "the speed grows linearly from 0 to full over this time", default=0.0, ge=0)

    @property
    def centre(self) -> tuple:
        return tuple(self.centre_m if self.centre_m is not None else self.point_m)


@dataclass(frozen=True, kw_only=True)
class Material:
    """Shared facts about the grains and the surfaces (both solvers)."""

    grain_density_kg_m3: float = spec("kg/m³", "density of the grain solid ρs", gt=0)
    porosity: float = spec("1", "porosity n of the sample (bulk density ρs(1−n))", gt=0, lt=1)
    d50_m: float = spec("m", "median grain diameter", gt=0, ge=1e-7)   # ≥ cases.limits.MIN_SIZE_M
    d_min_m: float = spec("m", "smallest grain diameter", gt=0, ge=1e-7)
    d_max_m: float = spec("m", "largest grain diameter", gt=0, ge=1e-7)
    size_distribution: str = spec("1", "how diameters are drawn in [d_min, d_max]",
                                  choices=("uniform_number", "uniform_volume"))
    friction_base: Optional[float] = spec("1", "chute: Coulomb friction coefficient grain–base μ_b", default=None,
                                          ge=0)
    friction_lateral: Optional[float] = spec("1", "chute: Coulomb friction coefficient grain–lateral walls μ_w,l",
                                             default=None, ge=0)
    friction_wall: Optional[float] = spec("1", "chute: Coulomb friction coefficient grain–retaining wall μ_w,r",
                                          default=None, ge=0)

    @property
    def bulk_density_kg_m3(self) -> float:
        return self.grain_density_kg_m3 * (1.0 - self.porosity)


@dataclass(frozen=True, kw_only=True)
class Contact:
    """DEM contact physics: linear spring-dashpot (default) or Hertz–Mindlin, with a Coulomb slider
    and optional rolling resistance.

    ``model = "linear"``: exactly one of two forms: stiffness (kn_N_m, ks_N_m, damping_ratio: the
    same k and β for every contact) or visco-elastic (contact_time_s, restitution_normal,
    restitution_tangential, as YADE's ViscElMat: k and the dashpot follow each contact's effective
    mass so that every contact lasts t_c and restitutes e_n; conversion in
    :func:`cases.derived.contact_parameters`). ``model = "hertz_mindlin"``: youngs_modulus_Pa,
    poisson_ratio and restitution_normal (Tsuji-type damping); the linear keys are then an error.
    Rolling resistance (torque only): rolling_model with rolling_friction μ_r (and rolling_damping
    η_r for "elastic_plastic"); dem/README.md has the equations. A variant whose contact table
    sets ``model`` replaces the base's contact table (cases.loader.MODEL_BLOCKS).
    """

    model: str = spec("1", "contact law: 'linear' spring-dashpot or 'hertz_mindlin' (no-slip Hertz–Mindlin)",
                      default="linear", choices=("linear", "hertz_mindlin"))
    youngs_modulus_Pa: Optional[float] = spec("Pa", "hertz_mindlin: Young's modulus E of the grains", default=None,
                                              gt=0, required_if=("model", "hertz_mindlin"),
                                              only_if=("model", "hertz_mindlin"))
    poisson_ratio: Optional[float] = spec("1", "hertz_mindlin: Poisson's ratio ν of the grains", default=None,
                                          gt=-1, lt=0.5, required_if=("model", "hertz_mindlin"),
                                          only_if=("model", "hertz_mindlin"))

    kn_N_m: Optional[float] = spec("N/m", "stiffness form: normal contact stiffness k_n", default=None, gt=0)
    ks_N_m: Optional[float] = spec("N/m", "stiffness form: tangential contact stiffness k_s", default=None, gt=0)
    damping_ratio: Optional[float] = spec("1", "stiffness form: viscous damping ratio β, normal and tangential "
                                          "(c = 2β√(m_eff k))", default=None, ge=0, lt=1)
    contact_time_s: Optional[float] = spec("s", "visco-elastic form: duration t_c of every normal contact "
                                           "(force clamped at zero)", default=None, gt=0)
    restitution_normal: Optional[float] = spec("1", "visco-elastic form or hertz_mindlin: normal restitution e_n "
                                               "of every contact",
                                               default=None, gt=0, le=1)
    restitution_tangential: Optional[float] = spec("1", "visco-elastic form: tangential restitution e_t (YADE's "
                                                   "definition: of the tangential spring-dashpot on 2/7 m_eff)",
                                                   default=None, gt=0, le=1)
    friction_angle_deg: float = spec("deg", "interparticle friction angle (μ = tan φ)", ge=0, lt=90)
    rolling_friction: float = spec("1", "rolling-resistance coefficient μ_r (limit torque μ_r R* F_n; must be > 0 "
                                   "with a rolling_model, 0 without)", default=0.0, ge=0)
    rolling_model: str = spec("1", "rolling resistance: 'none' (spheres roll freely), 'constant_torque' (type A of "
                              "Ai et al. 2011) or 'elastic_plastic' (type C: spring-dashpot with a plastic limit)",
                              default="none", choices=("none", "constant_torque", "elastic_plastic"))
    rolling_damping: Optional[float] = spec("1", "elastic_plastic: rolling dashpot η_r, ratio of critical damping "
                                            "(C_r = 2 η_r √(I_r k_r))", default=None, ge=0, lt=1,
                                            required_if=("rolling_model", "elastic_plastic"),
                                            only_if=("rolling_model", "elastic_plastic"))

    @property
    def friction(self) -> float:
        return detmath.tan(math.radians(self.friction_angle_deg))

    @property
    def form(self) -> str:
        """"stiffness" or "visco-elastic" (the loader checks that exactly one is complete), or
        "hertz_mindlin" for that model."""
        if self.model == "hertz_mindlin":
            return "hertz_mindlin"
        return "visco-elastic" if self.contact_time_s is not None else "stiffness"


@dataclass(frozen=True, kw_only=True)
class GrainMaterial:
    """A further grain material (``[[grain_materials]]``, visco-elastic form only): grains the
    preparation assigns to it use these restitutions and friction; t_c is the contact block's.
    A contact between two different materials uses the mean of their restitutions and the
    smaller friction (cases.derived.contact_parameters)."""

    name: str = spec("1", "material name")
    restitution_normal: float = spec("1", "normal restitution e_n", gt=0, le=1)
    restitution_tangential: float = spec("1", "tangential restitution e_t", gt=0, le=1)
    friction_angle_deg: float = spec("deg", "interparticle friction angle", ge=0, lt=90)

    @property
    def friction(self) -> float:
        return detmath.tan(math.radians(self.friction_angle_deg))


@dataclass(frozen=True, kw_only=True)
class Continuum:
    """MPM physics: linear elasticity with one of two plastic models (``model``):

    ``mohr_coulomb`` — rate-independent Mohr-Coulomb yield (φ, c) with a non-associated
    potential (ψ), the founding paper's model;
    ``mu_i`` — the rate-dependent μ(I) rheology (Jop, Forterre & Pouliquen 2006, Nature 441):
    τ̄ = μ(I) p with μ(I) = μs + (μ2 − μs) / (I0 / I + 1), I = γ̇ d / √(p / ρs), the pressure p
    from the elastic volumetric response, zero stress in tension and when the material is
    looser than its packing (the disconnected state, as in Dunatunga & Kamrin 2015).

    Each model has its own required keys and no defaults; a key of the other model is an error.
    A variant whose continuum table sets ``model`` replaces the base continuum table (so a
    ``mu_i`` variant of a Mohr-Coulomb case does not inherit φ, ψ, c)."""

    model: str = spec("1", "plastic model: mohr_coulomb (rate-independent, φ, ψ, c) or mu_i (rate-dependent "
                      "μ(I) rheology: mu_s, mu_2, I0, grain_diameter_m)", default="mohr_coulomb",
                      choices=("mohr_coulomb", "mu_i"))
    youngs_modulus_Pa: float = spec("Pa", "Young's modulus E", gt=0)
    poisson_ratio: float = spec("1", "Poisson's ratio ν", gt=-1, lt=0.5)
    friction_angle_deg: Optional[float] = spec("deg", "mohr_coulomb: friction angle φ", default=None, ge=0, lt=90,
                                               required_if=("model", "mohr_coulomb"),
                                               only_if=("model", "mohr_coulomb"))
    dilatancy_angle_deg: Optional[float] = spec("deg", "mohr_coulomb: dilatancy angle ψ of the plastic potential",
                                                default=None, ge=0, lt=90, required_if=("model", "mohr_coulomb"),
                                                only_if=("model", "mohr_coulomb"))
    cohesion_Pa: Optional[float] = spec("Pa", "mohr_coulomb: cohesion c", default=None, ge=0,
                                        required_if=("model", "mohr_coulomb"), only_if=("model", "mohr_coulomb"))
    mu_s: Optional[float] = spec("1", "mu_i: static friction coefficient μs (the I → 0 limit: a Drucker-Prager "
                                 "cone √J2 = μs p)", default=None, gt=0, required_if=("model", "mu_i"),
                                 only_if=("model", "mu_i"))
    mu_2: Optional[float] = spec("1", "mu_i: limiting friction coefficient μ2 (I → ∞), > mu_s", default=None, gt=0,
                                 required_if=("model", "mu_i"), only_if=("model", "mu_i"))
    I0: Optional[float] = spec("1", "mu_i: inertial number I0 at which μ is half-way from μs to μ2", default=None,
                               gt=0, required_if=("model", "mu_i"), only_if=("model", "mu_i"))
    grain_diameter_m: Optional[float] = spec("m", "mu_i: grain diameter d in I = γ̇ d / √(p / ρs) (ρs = "
                                             "material.grain_density_kg_m3)", default=None, gt=0,
                                             required_if=("model", "mu_i"), only_if=("model", "mu_i"))

    @property
    def friction_angle_rad(self) -> float:
        """Mohr-Coulomb φ (rad); for mu_i the angle atan μs of its I → 0 friction, which the
        geostatic K0 = 1 − sin φ and the Rankine coefficients then use."""
        if self.model == "mu_i":
            return detmath.atan(self.mu_s)
        return math.radians(self.friction_angle_deg)

    @property
    def dilatancy_angle_rad(self) -> float:
        """Mohr-Coulomb ψ (rad); mu_i flows at constant volume (0)."""
        return 0.0 if self.model == "mu_i" else math.radians(self.dilatancy_angle_deg)

    @property
    def summary(self) -> str:
        """The model and its parameters in one line (reports)."""
        e = f"E {self.youngs_modulus_Pa:g} Pa, ν {self.poisson_ratio:g}"
        if self.model == "mu_i":
            return (f"μ(I): {e}, μs {self.mu_s:g}, μ2 {self.mu_2:g}, I0 {self.I0:g}, "
                    f"d {self.grain_diameter_m:g} m")
        return (f"Mohr-Coulomb: {e}, φ {self.friction_angle_deg:g}°, ψ {self.dilatancy_angle_deg:g}°, "
                f"c {self.cohesion_Pa:g} Pa")


@dataclass(frozen=True, kw_only=True)
class Preparation:
    """How the sample is made before t = 0 and how it is released at t = 0."""

    dem: str = spec("1", "DEM sample preparation: random placement + settling; one sphere dropped (bounce test); "
                    "pairs of a fixed and a free sphere (sphere_pairs); a regular hexagonal lattice released "
                    "at t = 0 (lattice)", choices=("random_settle", "single_sphere", "sphere_pairs", "lattice"))
    settle_ke_per_mass_J_kg: Optional[float] = spec(
        "J/kg", "DEM settling ends when kinetic energy per mass falls below this", default=None, gt=0,
        required_if=("dem", "random_settle"))
    settle_max_time_s: Optional[float] = spec(
        "s", "DEM settling gives up (error) after this simulated time", default=None, gt=0,
        required_if=("dem", "random_settle"))
    drop_height_m: Optional[float] = spec(
        "m", "single_sphere, sphere_pairs: initial gap between the sphere's underside and the target's top",
        default=None, gt=0)
    pairs: int = spec("1", "sphere_pairs: number of pairs; pair k (0-based) is a fixed sphere at (k·spacing, 0, 0) "
                      "under a free one, both of grain material k (0: the contact block)", default=1, ge=1, le=100)
    pair_spacing_m: Optional[float] = spec("m", "sphere_pairs: distance between pairs along x", default=None, gt=0)
    lattice_lo_m: Optional[Vec3] = spec("m", "lattice: lower corner of the box the lattice fills", default=None,
                                        required_if=("dem", "lattice"))
    lattice_hi_m: Optional[Vec3] = spec("m", "lattice: upper corner of the box", default=None,
                                        required_if=("dem", "lattice"))
    lattice_gap_m: Optional[float] = spec("m", "lattice: gap between neighbouring sphere surfaces", default=None,
                                          ge=0, required_if=("dem", "lattice"))
    colour_axis: str = spec("1", "lattice: grains get colour 0 below and 1 above the box's middle along this axis "
                            "(for the mixing index)", default="none", choices=("none", "x", "y", "z"))
    lattice_sizes: str = spec("1", "lattice: 'equal' (every grain d50, d_min = d_max required) or 'distribution' "
                              "(sites spaced for d_max, each diameter drawn from material.size_distribution in "
                              "[d_min, d_max] with run.seed: cases.bodies.sample)", default="equal",
                              choices=("equal", "distribution"))
    lattice_fixed_below_m: Optional[float] = spec(
        "m", "lattice: grains whose centre lies below this height z are fixed (glued: a rough base of grains; "
        "with lattice_sizes = 'distribution' their tops are as irregular as their sizes)", default=None)
    bounce_target: str = spec("1", "single_sphere: what the sphere falls on (a fixed sphere of the same size, "
                              "or the base plane)", default="plane", choices=("plane", "sphere"))
    mpm_stress: Optional[str] = spec("1", "MPM initial stress: geostatic (σv = ρ g depth, σh = K0 σv) or damped "
                                     "settling (required when run.solvers includes mpm)", default=None,
                                     choices=("geostatic", "settle"))
    release: str = spec("1", "gate removal at t = 0, or a prescribed initial velocity (impact phase)",
                        choices=("gate", "velocity"))
    initial_velocity_m_s: float = spec("m/s", "uniform initial velocity along +x (release = velocity)",
                                       default=0.0, ge=0, required_if=("release", "velocity"))


@dataclass(frozen=True, kw_only=True)
class Output:
    """Output schedule for the result file."""

    timeseries_interval_s: float = spec(
        "s", "interval of time-series rows (forces are impulse/interval); at least the DEM time step (and "
        "numerics.mpm.dt_s if set), at most run.end_time_s, and at most 1 000 000 rows", gt=0)
    snapshot_interval_s: float = spec(
        "s", "interval between point snapshots; at least the DEM time step (and numerics.mpm.dt_s if set), "
        "at most run.end_time_s, and at most 10 000 snapshots", gt=0)
    wall_pressure_bins: int = spec("1", "chute: bins over the retaining-wall height for the pressure profile "
                                   "(at most 1 000: a bin narrower than a grain measures nothing)", default=1, ge=1,
                                   le=1000)


@dataclass(frozen=True, kw_only=True)
class RunControl:
    """Run length and randomness."""

    end_time_s: float = spec("s", "simulated time after release", gt=0)
    seed: int = spec("1", "seed of every random draw (DEM packing); at most 2^63 − 1 (a 64-bit integer)", ge=0,
                     le=2 ** 63 - 1)
    solvers: Optional[tuple] = spec("1", "the solvers that can run this case (a solver left out is refused, with "
                                    "run.solver_notes as the reason); none = every registered solver that runs the "
                                    "case's family (geometry.kind)", default=None)
    solver_notes: str = spec("1", "why a solver is left out of run.solvers", default="")


@dataclass(frozen=True, kw_only=True)
class Reference:
    """Where the case comes from: citation, what was measured, what we reconstructed."""

    citation: str = spec("1", "the source of the case")
    measured: str = spec("1", "what the source measured, in words")
    reconstructed: tuple = spec("1", "list of values not given by the source and reconstructed here "
                                "(at most 100 items)", default=())
    measured_peak_force_kN_m: Optional[float] = spec("kN/m", "measured maximum normal wall force per unit width",
                                                     default=None, ge=0)
