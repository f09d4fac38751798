"""Case loader: every kind of bad input is an error naming file, key, value and rule."""

import dataclasses
import math
import re

import pytest

from granbench.cases import CaseError, library_names, load_case
from granbench.cases.loader import LIBRARY, case_from_json


def _replace(text, old, new):
    assert old in text, f"test setup: {old!r} not in case text"
    return text.replace(old, new, 1)


def _err(path, *parts):
    with pytest.raises(CaseError) as ei:
        load_case(str(path))
    msg = str(ei.value)
    assert str(path) in msg, msg
    for p in parts:
        assert p in msg, f"{p!r} not in {msg!r}"
    return ei.value


def test_every_library_case_and_variant_loads():
    names = library_names()
    assert {"chute_30", "chute_40", "impact_block", "bounce", "column_collapse"} <= set(names)
    for n in names:
        c = load_case(n)
        assert c.reference.citation
        for v in load_case.__globals__["list_variants"](n):
            assert load_case(f"{n}:{v}").variant == v


def test_seed_parameters_exact():
    """Table 1 and Table 2 of the founding paper, verbatim."""
    for n, theta, fmax in (("chute_30", 30.0, 0.3), ("chute_40", 40.0, 0.8)):
        c = load_case(n)
        m, k, cc = c.material, c.contact, c.continuum
        assert (m.grain_density_kg_m3, m.porosity, m.d50_m) == (2650.0, 0.48, 0.0141)
        assert m.d_max_m / m.d_min_m == pytest.approx(2.0)
        assert (k.kn_N_m, k.ks_N_m, k.damping_ratio, k.friction_angle_deg) == (400e3, 100e3, 0.3, 53.0)
        assert (m.friction_base, m.friction_wall, m.friction_lateral) == (0.466, 0.384, 0.268)
        assert (cc.youngs_modulus_Pa, cc.poisson_ratio, cc.friction_angle_deg, cc.cohesion_Pa) == (50e3, 0.25, 53.0, 0.0)
        assert c.geometry.inclination_deg == theta
        assert c.geometry.inclination_rad == pytest.approx(math.radians(theta))
        assert c.reference.measured_peak_force_kN_m == fmax
        assert c.geometry.travel_m == pytest.approx(1.0)
        assert c.numerics.mpm.slice_width_m == 0.025


def test_gravity_vector_in_chute_frame():
    g = load_case("chute_40").geometry.gravity
    t = math.radians(40)
    assert g == pytest.approx([9.81 * math.sin(t), 0.0, -9.81 * math.cos(t)])


def test_variant_overrides_and_small_size():
    c = load_case("chute_40:small")
    assert c.geometry.gate_x_m == 0.15 and c.geometry.travel_m == pytest.approx(0.5)
    assert c.material.d50_m == 0.0141  # untouched keys come from the base tables
    assert c.content_hash != load_case("chute_40").content_hash


def test_override_goes_through_validation():
    c = load_case("chute_40", ["geometry.inclination_deg=35"])
    assert c.geometry.inclination_deg == 35.0 and c.overrides == ("geometry.inclination_deg=35",)
    with pytest.raises(CaseError, match=r"override --set geometry.inclination_deg=90.*must be < 90"):
        load_case("chute_40", ["geometry.inclination_deg=90"])
    with pytest.raises(CaseError, match="unknown key.*did you mean 'kn_N_m'"):
        load_case("chute_40", ["contact.kn=5"])


def test_hash_is_canonical_and_changes_with_physics():
    a, b = load_case("chute_40"), load_case("chute_40")
    assert a.content_hash == b.content_hash
    assert load_case("chute_40", ["contact.kn_N_m=400000"]).content_hash == a.content_hash
    assert load_case("chute_40", ["contact.kn_N_m=400001"]).content_hash != a.content_hash
    # numerics of one solver do not stale the other's target
    assert a.solver_hash("dem") == load_case("chute_40", ["numerics.mpm.cell_size_m=0.004"]).solver_hash("dem")
    assert a.solver_hash("mpm") != load_case("chute_40", ["numerics.mpm.cell_size_m=0.004"]).solver_hash("mpm")


def test_case_json_round_trip_for_every_library_case():
    """A result file stores Case.to_json(); case_from_json rebuilds an equal, validated Case."""
    for n in library_names():
        for v in [None, *load_case.__globals__["list_variants"](n)]:
            c = load_case(n if v is None else f"{n}:{v}", ["run.seed=3"])
            back = case_from_json(c.to_json(), "results/x.h5", c.overrides)
            assert back.content_hash == c.content_hash and back.to_json() == c.to_json()
            assert back.variant == c.variant and back.overrides == c.overrides
            assert back.source == "results/x.h5"
            assert dataclasses.replace(back, source=c.source) == c
            assert back.geometry.inclination_rad == c.geometry.inclination_rad


def test_case_json_goes_through_the_loader_validation():
    import json
    d = json.loads(load_case("chute_40:small").to_json())
    d["geometry"]["inclination_deg"] = 95.0
    with pytest.raises(CaseError, match=r"^res/run\.h5: key 'geometry.inclination_deg' = 95.0: must be < 90"):
        case_from_json(json.dumps(d), "res/run.h5")
    d = json.loads(load_case("chute_40:small").to_json())
    d["material"]["porosity"] = None           # null only stands for "unset" where the schema allows it
    with pytest.raises(CaseError, match="res/run.h5: key 'material.porosity' = None: expected a number"):
        case_from_json(json.dumps(d), "res/run.h5")
    d = json.loads(load_case("chute_40:small").to_json())
    d["colour"] = "red"
    with pytest.raises(CaseError, match="unknown top-level key"):
        case_from_json(json.dumps(d), "res/run.h5")
    with pytest.raises(CaseError, match="res/run.h5: the stored case is not valid JSON"):
        case_from_json("{", "res/run.h5")
    with pytest.raises(CaseError, match="must be a JSON object"):
        case_from_json("[1]", "res/run.h5")


def test_frozen():
    c = load_case("chute_40")
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.geometry.inclination_deg = 10


# ---------------------------------------------------------------- bad input
def test_unknown_key_with_suggestion(case_text, write_case):
    p = write_case(_replace(case_text, "kn_N_m =", "kn_Nm ="))
    e = _err(p, "contact.kn_Nm", "unknown key", "did you mean 'kn_N_m'")
    assert e.key == "contact.kn_Nm" and e.value == 400e3


def test_unknown_block_with_suggestion(case_text, write_case):
    p = write_case(_replace(case_text, "[geometry]", "[geometry]\n[geometri]\nx = 1\n[geometry2]"))
    _err(p, "unknown top-level key", "did you mean 'geometry'")


def test_missing_required_key(case_text, write_case):
    p = write_case(re.sub(r"\nporosity = 0.48\n", "\n", case_text, count=1))
    _err(p, "material.porosity", "missing required key")


def test_missing_required_block(case_text, write_case):
    i = case_text.index("[continuum]")
    j = case_text.index("[preparation]")
    _err(write_case(case_text[:i] + case_text[j:]), "missing required table [continuum]")


def test_wrong_type(case_text, write_case):
    _err(write_case(_replace(case_text, "kn_N_m = 400.0e3", 'kn_N_m = "stiff"')), "contact.kn_N_m", "expected a number")
    _err(write_case(_replace(case_text, "retaining_wall = true", "retaining_wall = 1")), "expected true or false")
    _err(write_case(_replace(case_text, "seed = 1", "seed = 1.5")), "run.seed", "expected an integer")


def test_nan_and_inf_rejected(case_text, write_case):
    _err(write_case(_replace(case_text, "kn_N_m = 400.0e3", "kn_N_m = nan")), "contact.kn_N_m", "finite")
    _err(write_case(_replace(case_text, "end_time_s = 3.0", "end_time_s = inf")), "run.end_time_s", "finite")


def test_negative_stiffness(case_text, write_case):
    e = _err(write_case(_replace(case_text, "ks_N_m = 100.0e3", "ks_N_m = -100.0e3")), "contact.ks_N_m", "must be > 0")
    assert e.value == -100e3


def test_negative_friction(case_text, write_case):
    _err(write_case(_replace(case_text, "friction_base = 0.466", "friction_base = -0.1")), "material.friction_base", "≥ 0")


def test_porosity_outside_unit_interval(case_text, write_case):
    _err(write_case(_replace(case_text, "porosity = 0.48", "porosity = 1.0")), "material.porosity", "must be < 1")
    _err(write_case(_replace(case_text, "porosity = 0.48", "porosity = 0")), "material.porosity", "must be > 0")


def test_dmin_above_dmax(case_text, write_case):
    _err(write_case(_replace(case_text, "d_min_m = 0.0094", "d_min_m = 0.02")), "material.d_min_m", "must not exceed")


def test_inclination_out_of_range(case_text, write_case):
    _err(write_case(_replace(case_text, "inclination_deg = 40.0", "inclination_deg = 90.0")), "must be < 90")
    _err(write_case(_replace(case_text, "inclination_deg = 40.0", "inclination_deg = -5.0")), "must be ≥ 0")


def test_sample_outside_chute(case_text, write_case):
    _err(write_case(_replace(case_text, "gate_x_m = 0.25", "gate_x_m = 2.0")), "geometry.gate_x_m",
         "must fit in the chute")


def test_wall_before_gate(case_text, write_case):
    _err(write_case(_replace(case_text, "wall_x_m = 1.25", "wall_x_m = 0.2")), "geometry.wall_x_m", "downstream of the gate")


def test_wall_keys_required_when_wall_present(case_text, write_case):
    _err(write_case(re.sub(r"\nwall_height_m = 0.40 .*\n", "\n", case_text, count=1)), "geometry.wall_height_m",
         "required when geometry.retaining_wall = True")


def test_bad_choice(case_text, write_case):
    _err(write_case(_replace(case_text, 'release = "gate"', 'release = "trapdoor"')), "preparation.release",
         "must be one of")


def test_velocity_release_needs_velocity(case_text, write_case):
    _err(write_case(_replace(case_text, 'release = "gate"', 'release = "velocity"')),
         "preparation.initial_velocity_m_s", "required when preparation.release")


def test_grain_larger_than_box(case_text, write_case):
    _err(write_case(_replace(case_text, "d_max_m = 0.0188", "d_max_m = 0.3")), "material.d_max_m", "must fit in the sample box")


def test_malformed_toml_names_line(case_text, write_case):
    lines = case_text.splitlines()
    lines[12] = "inclination_deg = = 40"
    e = _err(write_case("\n".join(lines)), "malformed TOML", "line 13")
    assert e.key is None


def test_unknown_variant(case_text, write_case):
    p = write_case(case_text)
    with pytest.raises(CaseError, match="no such variant.*did you mean 'small'"):
        load_case(f"{p}:smal")


def test_unknown_library_case():
    with pytest.raises(CaseError, match="did you mean 'chute_40'"):
        load_case("chute_41")


def test_physics_never_silently_defaulted():
    """Only numerics, optional geometry/preparation keys and the rolling option may have defaults."""
    from granbench.cases.schema import BLOCKS
    allowed = {("geometry", "wall_x_m"), ("geometry", "wall_height_m"), ("contact", "rolling_friction"),
               ("preparation", "initial_velocity_m_s"), ("preparation", "settle_ke_per_mass_J_kg"),
               ("preparation", "settle_max_time_s"), ("preparation", "drop_height_m"),
               ("preparation", "bounce_target"), ("reference", "reconstructed"),
               ("reference", "measured_peak_force_kN_m")}
    # keys that are None unless their geometry kind, contact form, preparation or solver needs them: each
    # is required there (required_if, or the loader's cross-checks; tests/unit/test_bodies.py)
    conditional = {("geometry", k) for k in ("chute_length_m", "chute_width_m", "inclination_deg", "gate_x_m",
                                             "sample_height_m", "retaining_wall", "domain_lo_m", "domain_hi_m")}
    conditional |= {("material", k) for k in ("friction_base", "friction_lateral", "friction_wall")}
    conditional |= {("contact", k) for k in ("kn_N_m", "ks_N_m", "damping_ratio", "contact_time_s",
                                             "restitution_normal", "restitution_tangential")}
    conditional |= {("preparation", k) for k in ("pair_spacing_m", "lattice_lo_m", "lattice_hi_m", "lattice_gap_m",
                                                 "mpm_stress")}
    # a model's own keys: required under that model (required_if), an error under the other (only_if)
    conditional |= {("continuum", k) for k in ("friction_angle_deg", "dilatancy_angle_deg", "cohesion_Pa", "mu_s",
                                               "mu_2", "I0", "grain_diameter_m")}
    for key in sorted(conditional):
        f = {f.name: f for f in dataclasses.fields(BLOCKS[key[0]])}[key[1]]
        if key[0] == "continuum":
            assert f.metadata["required_if"] and f.metadata["only_if"] == f.metadata["required_if"], key
    # model selectors: the founding paper's models unless a case names another
    valued_models = {("continuum", "model"), ("contact", "model"), ("contact", "rolling_model"),
                     ("preparation", "lattice_sizes")}
    conditional |= {("contact", k) for k in ("youngs_modulus_Pa", "poisson_ratio", "rolling_damping")}
    conditional |= {("preparation", "lattice_fixed_below_m")}
    # value defaults that are not physics: a case without geometry.kind is a chute (every case before bodies),
    # one pressure bin, both solvers, one sphere pair, no colours, no periodic boundary unless asked for
    valued = {("geometry", "kind"), ("output", "wall_pressure_bins"), ("run", "solvers"), ("run", "solver_notes"),
              ("preparation", "pairs"), ("preparation", "colour_axis"), ("geometry", "periodic_x"),
              ("geometry", "periodic_y")}
    for key in conditional:
        f = {f.name: f for f in dataclasses.fields(BLOCKS[key[0]])}[key[1]]
        assert f.default is None, key
    allowed |= conditional | valued | valued_models
    for b, cls in BLOCKS.items():
        for f in dataclasses.fields(cls):
            has_default = f.default is not dataclasses.MISSING
            assert not has_default or (b, f.name) in allowed, f"{b}.{f.name} has a default"
            assert f.metadata["unit"] and f.metadata["doc"], f"{b}.{f.name} lacks unit/doc"


def test_library_files_are_where_the_loader_looks():
    assert (LIBRARY / "chute_40.toml").exists()


# ---------------------------------------------------------------- issue 12 (loader part)
def test_binary_file_and_directory_are_case_errors(tmp_path):
    b = tmp_path / "b.toml"
    b.write_bytes(b'name = "x"\n\xc3\x28\n')
    e = _err(b, "not a text file", "byte 0xc3 at offset 11", "not UTF-8")
    assert e.key is None
    for p in (tmp_path / "d.toml", tmp_path / "d"):
        p.mkdir()
        _err(p, "is a directory, not a case file")


def test_variant_entry_must_be_a_table_with_a_safe_name(case_text, write_case):
    p = write_case(case_text + "\n[variants]\nbroken = 3\n")
    e = _err(p, "key 'variants.broken' = 3", "expected a table")
    assert e.key == "variants.broken" and e.value == 3
    p = write_case(case_text + '\n[variants."a/b"]\nrun = { end_time_s = 1.0 }\n')
    _err(p, "key 'variants.a/b'", "letters, digits")


def test_name_rule(case_text, write_case):
    for bad in ("..", ".", "", "a/b", "x" * 65, "_x"):
        _err(write_case(_replace(case_text, 'name = "chute_40"', f"name = '{bad}'")), "key 'name'",
             "letters, digits")
    assert load_case(str(write_case(_replace(case_text, 'name = "chute_40"', 'name = "A-b_9"')))).name == "A-b_9"


def test_long_values_are_shown_cut():
    e = CaseError("f.toml", "description", "y" * 100_000, "too long")
    assert len(str(e)) < 200 and "(100000 characters)" in str(e) and e.value == "y" * 100_000
    assert str(CaseError("f.toml", "k", [1] * 1000, "r")) == "f.toml: key 'k' = <list of 1000 items>: r"
    assert str(CaseError("f.toml", "k", 1.5, "r")) == "f.toml: key 'k' = 1.5: r"
