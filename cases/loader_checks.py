"""The cross-checks of a validated case (:func:`_cross_checks`): the rules between keys and
blocks that one key's declaration cannot say — grain sizes, the contact form and model, the chute
or the bodies geometry, the lattice preparation, the bounds of :mod:`cases.limits`, the output
schedule against the run, the listed solvers (:func:`_solvers_of`) and each solver's own checks.

Used by :func:`cases.loader.build_case`; :mod:`cases.loader` re-exports :func:`_cross_checks`,
:func:`_solvers_of` and :data:`MAX_BODIES`.
"""

from __future__ import annotations

import dataclasses
import math

from . import bodies, derived, limits, solvers
from .loader_errors import NO_VALUE, CaseError
from .loader_keys import _check_name
from .schema import MAX_SNAPSHOTS, MAX_TIMESERIES_ROWS, Case
from .schema_blocks import BODY_KEYS

MAX_BODIES = 64


def _cross_checks(file, c: Case):
    g, m, n = c.geometry, c.material, c.numerics
    if m.d_min_m > m.d_max_m:
        raise CaseError(file, "material.d_min_m", m.d_min_m, f"must not exceed material.d_max_m = {m.d_max_m}")
    if not (m.d_min_m <= m.d50_m <= m.d_max_m):
        raise CaseError(file, "material.d50_m", m.d50_m, f"must lie in [d_min_m, d_max_m] = [{m.d_min_m}, {m.d_max_m}]")
    _contact_checks(file, c)
    if g.is_chute:
        _chute_checks(file, c)
        _limit_checks(file, c)
    else:
        _bodies_checks(file, c)    # with _limit_checks before it builds the t = 0 sample
    _lattice_prep_checks(file, c)
    k = c.continuum
    if k is not None and k.model == "mohr_coulomb" and k.dilatancy_angle_deg > k.friction_angle_deg:
        raise CaseError(file, "continuum.dilatancy_angle_deg", k.dilatancy_angle_deg,
                        f"must not exceed continuum.friction_angle_deg = {k.friction_angle_deg}")
    if k is not None and k.model == "mu_i" and not k.mu_2 > k.mu_s:
        raise CaseError(file, "continuum.mu_2", k.mu_2, f"must exceed continuum.mu_s = {k.mu_s} "
                        "(μ rises from μs at I → 0 to μ2 at I → ∞)")
    if c.preparation.release == "velocity" and c.preparation.initial_velocity_m_s <= 0:
        raise CaseError(file, "preparation.initial_velocity_m_s", c.preparation.initial_velocity_m_s,
                        "must be > 0 when preparation.release = 'velocity'")
    for k in ("timeseries_interval_s", "snapshot_interval_s"):
        v = getattr(c.output, k)
        if v > c.run.end_time_s:
            raise CaseError(file, f"output.{k}", v, f"must not exceed run.end_time_s = {c.run.end_time_s}")
    _output_checks(file, c)
    r = c.run
    for s in r.solvers:   # what each listed solver's model needs of a valid case (its descriptor)
        check = solvers.descriptor(s).validate
        bad = check(c) if check is not None else None
        if bad is not None:   # (key, value or None for a missing one, rule)
            key, value, rule = bad
            raise CaseError(file, key, NO_VALUE if value is None else value, rule)


def _solvers_of(file, r, family: str):
    """The run block with ``run.solvers`` checked (registered names, each once) or, left out, filled with
    every registered solver that runs the case's family; a list that leaves one of those out needs
    ``run.solver_notes``."""
    default = solvers.default_solvers(family)
    if r.solvers is None:
        return dataclasses.replace(r, solvers=default)
    if not r.solvers:
        raise CaseError(file, "run.solvers", list(r.solvers), "must name at least one solver")
    known = solvers.names()
    for s in r.solvers:
        if s not in known:
            raise CaseError(file, "run.solvers", list(r.solvers), f"unknown solver {s!r}: must be one of "
                            f"{', '.join(repr(k) for k in known)} (the registered solvers)")
        if family not in solvers.descriptor(s).families:
            raise CaseError(file, "run.solvers", list(r.solvers), f"solver {s!r} does not run {family} cases "
                            f"(it runs {', '.join(solvers.descriptor(s).families)})")
    if len(set(r.solvers)) != len(r.solvers):
        raise CaseError(file, "run.solvers", list(r.solvers), "names a solver twice")
    if not set(default) <= set(r.solvers) and not r.solver_notes.strip():
        raise CaseError(file, "run.solver_notes", r.solver_notes,
                        "required when run.solvers leaves a solver out: say why that solver cannot run the case")
    return r


_CONTACT_FORMS = {"stiffness": ("kn_N_m", "ks_N_m", "damping_ratio"),
                  "visco-elastic": ("contact_time_s", "restitution_normal", "restitution_tangential")}


_LINEAR_ONLY = ("kn_N_m", "ks_N_m", "damping_ratio", "contact_time_s", "restitution_tangential")


def _rolling_checks(file, c: Case):
    """μ_r > 0 with a rolling model, 0 without (rolling_damping: the schema's required_if/only_if)."""
    ct = c.contact
    if ct.rolling_model == "none" and ct.rolling_friction != 0:
        raise CaseError(file, "contact.rolling_friction", ct.rolling_friction,
                        "a non-zero rolling friction needs a rolling model: set contact.rolling_model to "
                        "'constant_torque' or 'elastic_plastic' (it is 'none'), or contact.rolling_friction to 0")
    if ct.rolling_model != "none" and not ct.rolling_friction > 0:
        raise CaseError(file, "contact.rolling_friction", ct.rolling_friction,
                        f"must be > 0 with contact.rolling_model = {ct.rolling_model!r}")


def _hertz_checks(file, c: Case):
    """contact.model = "hertz_mindlin": E, ν (schema: required_if/only_if) and e_n; none of the linear keys."""
    ct = c.contact
    for k in _LINEAR_ONLY:
        if getattr(ct, k) is not None:
            raise CaseError(file, f"contact.{k}", getattr(ct, k),
                            "belongs to contact.model = 'linear', not to 'hertz_mindlin' (which takes "
                            "youngs_modulus_Pa, poisson_ratio and restitution_normal): remove it")
    if ct.restitution_normal is None:
        raise CaseError(file, "contact.restitution_normal", NO_VALUE,
                        "missing: contact.model = 'hertz_mindlin' needs youngs_modulus_Pa, poisson_ratio and "
                        "restitution_normal")
    if c.grain_materials:
        raise CaseError(file, "grain_materials", NO_VALUE, "grain materials need the linear visco-elastic contact "
                        "form, not contact.model = 'hertz_mindlin'")


def _contact_checks(file, c: Case):
    """Exactly one complete contact form; grain materials only with the visco-elastic form."""
    _rolling_checks(file, c)
    if c.contact.model == "hertz_mindlin":
        _hertz_checks(file, c)
        return
    given = {form: [k for k in keys if getattr(c.contact, k) is not None] for form, keys in _CONTACT_FORMS.items()}
    both = [f for f, ks in given.items() if ks]
    if len(both) == 2:
        k = given["visco-elastic"][0]
        raise CaseError(file, f"contact.{k}", getattr(c.contact, k),
                        "the contact block mixes two forms: give either (kn_N_m, ks_N_m, damping_ratio) or "
                        "(contact_time_s, restitution_normal, restitution_tangential), not keys of both "
                        f"(stiffness keys given: {', '.join(given['stiffness'])})")
    if not both:
        raise CaseError(file, "contact.kn_N_m", NO_VALUE, "missing contact parameters: give either (kn_N_m, ks_N_m, "
                        "damping_ratio) or (contact_time_s, restitution_normal, restitution_tangential)")
    form = both[0]
    for k in _CONTACT_FORMS[form]:
        if getattr(c.contact, k) is None:
            raise CaseError(file, f"contact.{k}", NO_VALUE, f"missing: the {form} form needs "
                            f"{', '.join(_CONTACT_FORMS[form])}")
    if form == "visco-elastic":
        emin = derived.MIN_RESTITUTION_CLAMPED
        pairs = [("contact.restitution_normal", c.contact.restitution_normal)]
        pairs += [(f"grain_materials[{i}].restitution_normal", gm.restitution_normal)
                  for i, gm in enumerate(c.grain_materials)]
        for key, e in pairs:
            if e < emin:
                raise CaseError(file, key, e, f"must be ≥ {emin:.4f} = e^-2: the least normal restitution a linear "
                                "spring-dashpot with the normal force clamped at zero can give (β → 1)")
    if c.grain_materials and form != "visco-elastic":
        raise CaseError(file, "grain_materials", NO_VALUE, "grain materials need the visco-elastic contact form "
                        "(contact_time_s, restitution_normal, restitution_tangential)")
    names = [gm.name for gm in c.grain_materials]
    for i, nm in enumerate(names):
        _check_name(file, f"grain_materials[{i}].name", nm)
        if nm in names[:i]:
            raise CaseError(file, f"grain_materials[{i}].name", nm, "a second grain material of that name")


def _chute_checks(file, c: Case):
    g, m, n = c.geometry, c.material, c.numerics
    for k in ("friction_base", "friction_lateral", "friction_wall"):
        if getattr(m, k) is None:
            raise CaseError(file, f"material.{k}", NO_VALUE, "required when geometry.kind = 'chute'")
    for k in ("domain_lo_m", "domain_hi_m"):
        if getattr(g, k) is not None:
            raise CaseError(file, f"geometry.{k}", list(getattr(g, k)), "given, but geometry.kind = 'chute' "
                            "(the chute's domain follows from its geometry)")
    for k in ("periodic_x", "periodic_y"):
        if getattr(g, k):
            raise CaseError(file, f"geometry.{k}", True, "periodic boundaries are for geometry.kind = 'bodies' "
                            "(a chute has a back wall and an end)")
    if c.bodies:
        raise CaseError(file, "bodies", NO_VALUE, "bodies beside the chute are not supported yet: use "
                        "geometry.kind = 'bodies'")
    if c.preparation.dem in ("sphere_pairs", "lattice"):
        raise CaseError(file, "preparation.dem", c.preparation.dem, "needs geometry.kind = 'bodies'")
    if c.preparation.dem == "single_sphere" and c.preparation.drop_height_m is None:
        raise CaseError(file, "preparation.drop_height_m", NO_VALUE, "required when preparation.dem = "
                        "'single_sphere' (the gap the sphere falls)")
    if g.gate_x_m >= g.chute_length_m:
        raise CaseError(file, "geometry.gate_x_m", g.gate_x_m,
                        f"the sample box must fit in the chute (gate_x < chute_length_m = {g.chute_length_m})")
    smallest = min(g.gate_x_m, g.chute_width_m, g.sample_height_m)
    if m.d_max_m >= smallest:
        raise CaseError(file, "material.d_max_m", m.d_max_m,
                        f"a grain must fit in the sample box (smallest box side {smallest} m)")
    if g.retaining_wall:
        if g.wall_x_m <= g.gate_x_m:
            raise CaseError(file, "geometry.wall_x_m", g.wall_x_m,
                            f"the retaining wall must stand downstream of the gate (gate_x_m = {g.gate_x_m})")
        if g.wall_x_m > g.chute_length_m:
            raise CaseError(file, "geometry.wall_x_m", g.wall_x_m,
                            f"the retaining wall must stand on the chute (chute_length_m = {g.chute_length_m})")
    else:
        for k in ("wall_x_m", "wall_height_m"):
            if getattr(g, k) is not None:
                raise CaseError(file, f"geometry.{k}", getattr(g, k), "given, but geometry.retaining_wall = false")


_CHUTE_KEYS = ("chute_length_m", "chute_width_m", "gate_x_m", "sample_height_m",
               "retaining_wall", "wall_x_m", "wall_height_m")
# which optional body keys each kind reads (the rest must be absent): cases.schema_blocks.BODY_KEYS
_BODY_KEYS = BODY_KEYS
_SHAPE_KEYS = {"normal", "edge_u_m", "edge_v_m", "axis", "radius_m", "length_m", "caps", "count", "hub_radius_m",
               "phase_deg"}
_BODY_DEFAULTS = {"caps": "both", "hub_radius_m": 0.0, "phase_deg": 0.0}


def _norm(v) -> float:
    return math.sqrt(sum(x * x for x in v))


def _lattice_prep_checks(file, c: Case):
    """preparation.lattice_sizes and lattice_fixed_below_m (a rough base of glued grains): lattice only;
    the height must fix at least one grain and leave at least one free (cases.bodies.sample)."""
    p = c.preparation
    if p.dem != "lattice":
        if p.lattice_sizes != "equal":
            raise CaseError(file, "preparation.lattice_sizes", p.lattice_sizes, f"given, but preparation.dem = "
                            f"{p.dem!r} (it is a key of the 'lattice' preparation)")
        if p.lattice_fixed_below_m is not None:
            raise CaseError(file, "preparation.lattice_fixed_below_m", p.lattice_fixed_below_m, f"given, but "
                            f"preparation.dem = {p.dem!r} (it is a key of the 'lattice' preparation)")
        return
    if p.lattice_fixed_below_m is None:
        return
    z = bodies.sample(c).pos[:, 2]
    nfix = int((z < p.lattice_fixed_below_m).sum())
    if nfix == 0 or nfix == len(z):
        lo_z = float(z.min()) if len(z) else float("nan")
        hi_z = float(z.max()) if len(z) else float("nan")
        raise CaseError(file, "preparation.lattice_fixed_below_m", p.lattice_fixed_below_m,
                        f"fixes {'no' if nfix == 0 else 'every'} grain of the lattice (its centres lie at z = "
                        f"{lo_z:.6g} … {hi_z:.6g} m): it must lie above the lowest and at or below the highest")


def _bodies_checks(file, c: Case):
    """geometry.kind = 'bodies': no chute keys, a domain box, bodies whose shapes make sense and that
    do not cut into the sample at t = 0 (:func:`cases.bodies.overlap_at_start`)."""
    g, m, p = c.geometry, c.material, c.preparation
    for k in _CHUTE_KEYS:
        if getattr(g, k) is not None:
            raise CaseError(file, f"geometry.{k}", getattr(g, k), "a chute key, given but geometry.kind = 'bodies'")
    for k in ("friction_base", "friction_lateral", "friction_wall"):
        if getattr(m, k) is not None:
            raise CaseError(file, f"material.{k}", getattr(m, k), "a chute wall's friction, given but geometry.kind "
                            "= 'bodies' (each body has its own friction)")
    lo, hi = g.domain_lo_m, g.domain_hi_m
    for i in range(3):
        if not lo[i] < hi[i]:
            raise CaseError(file, "geometry.domain_hi_m", list(hi), f"must exceed geometry.domain_lo_m = {list(lo)} "
                            "in every component")
    if p.dem in ("random_settle", "single_sphere"):
        raise CaseError(file, "preparation.dem", p.dem, "needs geometry.kind = 'chute' (use 'lattice' or "
                        "'sphere_pairs' in a bodies geometry)")
    if p.release != "gate" or p.initial_velocity_m_s:
        raise CaseError(file, "preparation.release", p.release, "a bodies geometry releases its grains at rest: "
                        "release must be 'gate' (nothing to remove)")
    if p.dem in ("sphere_pairs", "lattice") and m.d_min_m != m.d_max_m and p.lattice_sizes == "equal":
        raise CaseError(file, "material.d_max_m", m.d_max_m, f"preparation.dem = {p.dem!r} places equal spheres: "
                        f"d_min_m = d50_m = d_max_m required"
                        + (" (or preparation.lattice_sizes = 'distribution')" if p.dem == "lattice" else ""))
    if p.dem == "sphere_pairs":
        if p.drop_height_m is None:
            raise CaseError(file, "preparation.drop_height_m", NO_VALUE, "required when preparation.dem = "
                            "'sphere_pairs' (the gap between the spheres)")
        if p.pairs > 1 and p.pair_spacing_m is None:
            raise CaseError(file, "preparation.pair_spacing_m", NO_VALUE, "required when preparation.pairs > 1")
        if p.pair_spacing_m is not None and p.pair_spacing_m <= m.d_max_m:
            raise CaseError(file, "preparation.pair_spacing_m", p.pair_spacing_m,
                            f"pairs would touch: must exceed the diameter {m.d_max_m} m")
        if p.pairs - 1 > len(c.grain_materials):
            raise CaseError(file, "preparation.pairs", p.pairs, f"pair k uses grain material k: {p.pairs} pairs need "
                            f"{p.pairs - 1} [[grain_materials]] (given: {len(c.grain_materials)})")
    if p.dem == "lattice":
        llo, lhi = p.lattice_lo_m, p.lattice_hi_m
        for i in range(3):
            if not lhi[i] - llo[i] >= m.d_max_m:
                raise CaseError(file, "preparation.lattice_hi_m", list(lhi), "the lattice box must hold at least "
                                f"one grain (d = {m.d_max_m} m) in every direction from lattice_lo_m = {list(llo)}")
            if not (lo[i] <= llo[i] and lhi[i] <= hi[i]):
                raise CaseError(file, "preparation.lattice_hi_m", list(lhi), "the lattice box must lie inside the "
                                f"domain box [{list(lo)}, {list(hi)}]")
    if g.inclination_deg is not None and not g.periodic_x:
        raise CaseError(file, "geometry.inclination_deg", g.inclination_deg, "in a bodies case it tilts gravity for "
                        "an inclined periodic flow (the base plane z = 0 becomes the incline): needs "
                        "geometry.periodic_x = true")
    for ax, k in ((0, "periodic_x"), (1, "periodic_y")):
        if not getattr(g, k):
            continue
        for i, b in enumerate(c.bodies):
            if b.kind != "plane" or abs(b.normal[ax]) > 1e-12 * _norm(b.normal):
                raise CaseError(file, f"bodies[{i}]", b.name, f"geometry.{k} needs every body to be a plane "
                                f"whose normal has no {'xy'[ax]} component (this is a {b.kind}"
                                + (f" with normal {list(b.normal)}" if b.kind == "plane" else "") + ")")
    if len(c.bodies) > MAX_BODIES:
        raise CaseError(file, "bodies", NO_VALUE, f"{len(c.bodies)} bodies; at most {MAX_BODIES} are allowed")
    names = []
    for i, b in enumerate(c.bodies):
        key = f"bodies[{i}]"
        _check_name(file, f"{key}.name", b.name)
        if b.name in names:
            raise CaseError(file, f"{key}.name", b.name, "a second body of that name (names label result columns)")
        names.append(b.name)
        used = _BODY_KEYS[b.kind]
        for k in sorted(_SHAPE_KEYS - used):
            if k == "axis" and b.motion == "rotation":
                continue            # any body may turn: then axis is its rotation axis
            v = getattr(b, k)
            if v is not None and v != _BODY_DEFAULTS.get(k):
                raise CaseError(file, f"{key}.{k}", v, f"not a key of a {b.kind} body (it reads "
                                f"{', '.join(sorted(used))})")
        for k in sorted(used - set(_BODY_DEFAULTS)):
            if getattr(b, k) is None:
                raise CaseError(file, f"{key}.{k}", NO_VALUE, f"required for a {b.kind} body")
        for k in ("normal", "axis"):
            v = getattr(b, k)
            if v is not None and _norm(v) < 1e-12:
                raise CaseError(file, f"{key}.{k}", list(v), "a direction must not be the zero vector")
        if b.kind == "panel":
            for k in ("edge_u_m", "edge_v_m"):
                if _norm(getattr(b, k)) < 1e-9:
                    raise CaseError(file, f"{key}.{k}", list(getattr(b, k)), "a zero-length panel edge")
            u, v = b.edge_u_m, b.edge_v_m
            cross = (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])
            if _norm(cross) < 1e-9 * _norm(u) * _norm(v):
                raise CaseError(file, f"{key}.edge_v_m", list(v), f"parallel to edge_u_m = {list(u)}: the panel has no area")
            if abs(sum(a * b for a, b in zip(u, v))) > 1e-9 * _norm(u) * _norm(v):
                raise CaseError(file, f"{key}.edge_v_m", list(v), f"panels are rectangles: edge_v_m must be "
                                f"perpendicular to edge_u_m = {list(u)}")
        if b.kind == "blades" and b.hub_radius_m >= b.radius_m:
            raise CaseError(file, f"{key}.hub_radius_m", b.hub_radius_m, f"must be below radius_m = {b.radius_m}")
        if b.motion == "rotation":
            if b.axis is None:
                raise CaseError(file, f"{key}.axis", NO_VALUE, "required for a rotating body (the rotation axis)")
        else:
            for k in ("angular_velocity_rad_s", "centre_m"):
                if getattr(b, k) is not None:
                    raise CaseError(file, f"{key}.{k}", getattr(b, k), f"given, but {key}.motion = {b.motion!r}")
        if b.motion != "translation" and b.velocity_m_s is not None:
            raise CaseError(file, f"{key}.velocity_m_s", list(b.velocity_m_s), f"given, but {key}.motion = {b.motion!r}")
        if b.motion == "fixed" and (b.start_time_s or b.ramp_time_s):
            raise CaseError(file, f"{key}.start_time_s", b.start_time_s, f"given, but {key}.motion = 'fixed'")
    _limit_checks(file, c)
    hit = bodies.overlap_at_start(c)
    if hit is not None:
        i, what = hit
        raise CaseError(file, f"bodies[{i}]", c.bodies[i].name, f"overlaps the sample at t = 0: {what}")


def _limit_checks(file, c: Case):
    """The bounds of :mod:`cases.limits` that a case must meet on any machine: the grains of a
    lattice counted before it is built, and motions (bodies, the release) the solvers can run."""
    for check in (limits.sample_error, limits.motion_error):
        bad = check(c)
        if bad is not None:   # (key, value or None for a missing one, rule)
            key, value, rule = bad
            raise CaseError(file, key, NO_VALUE if value is None else value, rule)


def _output_checks(file, c: Case):
    """The output schedule against the run: not more rows or snapshots than the bounds of the
    schema (a row and a snapshot at t = 0 and at the end of every interval). That no interval is
    shorter than a solver's time step is the solver's own check (its descriptor's ``validate``)."""
    end = c.run.end_time_s
    for k, bound, what in (("timeseries_interval_s", MAX_TIMESERIES_ROWS, "time-series rows"),
                           ("snapshot_interval_s", MAX_SNAPSHOTS, "snapshots")):
        v = getattr(c.output, k)
        n = math.ceil(end / v - 1e-9) + 1
        if n > bound:
            raise CaseError(file, f"output.{k}", v, f"run.end_time_s = {end:g} s gives {n:.4g} {what}; at most "
                                                    f"{bound:,} are allowed (interval ≥ {end / (bound - 1):.4g} s)")
