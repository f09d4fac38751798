"""Bodies as data (issue 17): the schema's bodies, the two contact forms, the motion formulas
(cases.bodies) and their numba twin (dem.bodies), the per-contact conversion (cases.derived)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granbench.cases import bodies as B
from granbench.cases import derived
from granbench.cases.loader import CaseError, load_case
from tests.fakes.util import LIB

DRUM = (LIB / "drum.toml").read_text()
MIXER = (LIB / "mixer.toml").read_text()


def _case(tmp_path, text, variant=""):
    p = tmp_path / "case.toml"
    p.write_text(text)
    return load_case(f"{p}{variant}")


def _edit(text, old, new):
    """Replace the first ``old``; with ``new`` empty, drop the whole line holding it."""
    assert old in text, old
    if new:
        return text.replace(old, new, 1)
    lines = text.splitlines(keepends=True)
    i = next(k for k, ln in enumerate(lines) if old in ln)
    return "".join(lines[:i] + lines[i + 1:])


# ------------------------------------------------------------------ refused inputs, each naming the key
BAD = [
    ("unknown-body-kind", DRUM, 'kind = "cylinder"', 'kind = "cone"', ("bodies[0].kind", "'cone'", "must be one of")),
    ("zero-axis", DRUM, "axis = [0.0, 1.0, 0.0]", "axis = [0.0, 0.0, 0.0]", ("bodies[0].axis", "zero vector")),
    ("axis-not-a-vector", DRUM, "axis = [0.0, 1.0, 0.0]", "axis = [0.0, 1.0]", ("bodies[0].axis", "three numbers")),
    ("axis-nan", DRUM, "axis = [0.0, 1.0, 0.0]", "axis = [0.0, nan, 0.0]", ("bodies[0].axis", "finite")),
    ("cylinder-without-radius", DRUM, "radius_m = 0.08                          # reconstructed", "",
     ("bodies[0].radius_m", "required for a cylinder")),
    ("key-of-another-kind", DRUM, 'caps = "both"', 'caps = "both"\ncount = 3',
     ("bodies[0].count", "not a key of a cylinder body")),
    ("blade-hub-beyond-tip", MIXER, "hub_radius_m = 0.003", "hub_radius_m = 0.04", ("bodies[1].hub_radius_m", "below")),
    ("rotation-without-speed", DRUM, "angular_velocity_rad_s = 1.0471975512    # reconstructed", "",
     ("bodies[0].angular_velocity_rad_s", "required when")),
    ("speed-on-fixed-body", MIXER, 'friction = 0.7002                        # tan 35°, as the grains',
     "friction = 0.7002\nangular_velocity_rad_s = 1.0", ("bodies[0].angular_velocity_rad_s", "motion = 'fixed'")),
    ("duplicate-body-name", MIXER, 'name = "blades"', 'name = "vessel"', ("bodies[1].name", "second body")),
    ("body-overlaps-sample", DRUM, "radius_m = 0.08                          # reconstructed", "radius_m = 0.06",
     ("bodies[0]", "overlaps the sample at t = 0", "clearance")),
    ("chute-key-in-bodies-case", DRUM, 'kind = "bodies"', 'kind = "bodies"\nchute_width_m = 0.2',
     ("geometry.chute_width_m", "a chute key")),
    ("missing-domain", DRUM, "domain_hi_m = [0.1, 0.055, 0.1]", "", ("geometry.domain_hi_m", "required when")),
    ("mixed-contact-forms", DRUM, "contact_time_s = 1.0e-3", "contact_time_s = 1.0e-3\nkn_N_m = 100.0",
     ("contact.contact_time_s", "mixes two forms")),
    ("incomplete-contact-form", DRUM, "restitution_tangential = 0.3             # given", "",
     ("contact.restitution_tangential", "visco-elastic form needs")),
    ("restitution-below-clamped-minimum", DRUM, "restitution_normal = 0.3                 # given",
     "restitution_normal = 0.1", ("contact.restitution_normal", "0.1353", "clamped")),
    ("restitution-above-one", DRUM, "restitution_normal = 0.3                 # given", "restitution_normal = 1.2",
     ("contact.restitution_normal", "≤ 1")),
    ("lattice-outside-domain", DRUM, "lattice_hi_m = [0.055, 0.0448, 0.055]", "lattice_hi_m = [0.055, 0.0448, 0.2]",
     ("preparation.lattice_hi_m", "inside the domain")),
    ("unknown-solver", MIXER, 'solvers = ["dem"]', 'solvers = ["dem", "lbm"]', ("run.solvers", "unknown solver")),
    ("solver-left-out-without-reason", MIXER, 'solver_notes = "the MPM', 'xsolver_notes = "the MPM',
     ("xsolver_notes",)),
]


@pytest.mark.parametrize("name,text,old,new,needles", BAD, ids=[b[0] for b in BAD])
def test_bad_bodies_input_names_the_key(tmp_path, name, text, old, new, needles):
    with pytest.raises(CaseError) as e:
        _case(tmp_path, _edit(text, old, new))
    msg = str(e.value)
    assert "case.toml" in msg
    for n in needles:
        assert n in msg, f"{n!r} not in {msg}"


def test_zero_length_and_skew_panels_are_refused(tmp_path):
    panel = ('[[bodies]]\nname = "plate"\nkind = "panel"\npoint_m = [0.07, 0.0, -0.01]\n'
             'edge_u_m = [0.0, 0.0, 0.0]\nedge_v_m = [0.0, 0.0, 0.02]\nfriction = 0.1\n\n[material]')
    text = _edit(DRUM, "[material]", panel)
    with pytest.raises(CaseError, match=r"bodies\[1\].edge_u_m.*zero-length panel edge"):
        _case(tmp_path, text)
    with pytest.raises(CaseError, match=r"bodies\[1\].edge_v_m.*rectangles"):
        _case(tmp_path, text.replace("edge_u_m = [0.0, 0.0, 0.0]", "edge_u_m = [0.0, 0.01, 0.01]"))


def test_a_solver_left_out_needs_no_continuum_block():
    c = load_case("sphere_pair")
    assert c.continuum is None and c.run.solvers == ("dem",)
    assert "not a continuum" in c.run.solver_notes


def test_new_keys_leave_the_chute_hashes_unchanged():
    """The keys added for bodies (HASH_NEUTRAL) are left out of the canonical JSON at their neutral values:
    the stored baselines' solver hashes (tests/baselines) still name the same cases."""
    import json
    for f in sorted((LIB.parent.parent / "tests" / "baselines").glob("*.json")):
        b = json.loads(f.read_text())
        assert load_case(b["case"]).solver_hash(b["solver"]) == b["solver_case_hash"], f.name
    d = load_case("chute_40").physics_dict()
    assert "kind" not in d["geometry"] and "bodies" not in d and "contact_time_s" not in d["contact"]


def test_case_json_round_trip_of_bodies_cases():
    from granbench.cases.loader import case_from_json
    for spec in ("drum:small", "mixer:rpm50", "sphere_pair:double"):
        c = load_case(spec)
        back = case_from_json(c.to_json(), "x.h5")
        assert back.content_hash == c.content_hash and back.bodies == c.bodies
        assert back.grain_materials == c.grain_materials


# ------------------------------------------------------------------ motion: formulas and the numba twin
def test_speed_factor_and_travel():
    assert B.speed_factor(0.5, 1.0, 0.5) == 0.0 and B.speed_factor(1.25, 1.0, 0.5) == 0.5
    assert B.speed_factor(2.0, 1.0, 0.5) == 1.0 and B.speed_factor(1.0 + 1e-12, 1.0, 0.0) == 1.0
    # travel is the integral of the speed factor (trapezoid on a fine grid, exact for a piecewise-linear s)
    t = np.linspace(0.0, 3.0, 30001)
    s = np.array([B.speed_factor(x, 1.0, 0.5) for x in t])
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (s[1:] + s[:-1]) * np.diff(t))])
    tr = np.array([B.travel(x, 1.0, 0.5) for x in t])
    assert np.max(np.abs(tr - integral)) < 1e-8


def test_numba_poses_match_the_python_formulas():
    """granbench.dem.bodies.update_poses against cases.bodies.rotate/travel for a rotating blade set and a translating plane."""
    from granbench.dem import bodies as DB
    from granbench.dem.solver import body_walls
    from granbench.dem.system import System
    case = load_case("mixer:rpm50")
    walls = body_walls(case)
    s = System(np.array([[0.0, 0.0, 0.05]]), np.array([0.0015]), density=2400.0, kn=100.0, ks=50.0, beta=0.3,
               mu=0.5, walls=walls, gravity=(0, 0, -9.81), dt=1e-5, skin=0.001)
    b = case.body("blades")
    prims = [p for p in B.primitives(case) if p.body == 1]
    for t in (0.0, 0.3, 0.65, 2.0):
        s.update_poses(t)
        ang = b.angular_velocity_rad_s * B.travel(t, b.start_time_s, b.ramp_time_s)
        for k, p in enumerate(prims):
            w = 2 + k  # vessel shell and its bottom come first
            assert np.allclose(s.primitives.point[w], B.rotate(p.point, np.array(b.centre), b.axis, ang), atol=1e-15)
            assert np.allclose(s.primitives.normal[w], B.rotate(p.normal, np.zeros(3), b.axis, ang), atol=1e-15)
            assert np.allclose(s.primitives.u[w], B.rotate(p.u, np.zeros(3), b.axis, ang), atol=1e-15)
            om = B.speed_factor(t, b.start_time_s, b.ramp_time_s) * b.angular_velocity_rad_s * B.unit(b.axis)
            assert np.allclose(s.primitives.ang_vel[w], om, atol=1e-15)
            # velocity of a blade point from the kernel's (ω, centre) = the Python body_velocity
            x = s.primitives.point[w] + 0.01 * s.primitives.u[w]
            v = s.primitives.lin_vel[w] + np.cross(s.primitives.ang_vel[w], x - s.primitives.centre[w])
            assert np.allclose(v, B.body_velocity(b, x, t)[0], atol=1e-15)
    # translation
    assert DB.travel(2.0, 1.0, 0.5) == B.travel(2.0, 1.0, 0.5)
    assert DB.speed_factor(1.2, 1.0, 0.5) == B.speed_factor(1.2, 1.0, 0.5)


def test_blades_lie_through_the_axis_at_their_phase():
    c = load_case("mixer:small")
    blades = [p for p in B.primitives(c) if p.body == 1]
    assert len(blades) == 4
    dirs = np.array([p.u for p in blades])
    assert np.allclose(dirs @ dirs.T, np.round(dirs @ dirs.T))   # 90° apart
    assert all(abs(p.u @ B.unit(c.body("blades").axis)) < 1e-15 for p in blades)


def test_lattice_is_hexagonal_close_packed_with_the_gap():
    d, gap = 0.003, 0.003
    pos = B.lattice_sites((0, 0, 0), (0.05, 0.05, 0.05), d, gap)
    from scipy.spatial import cKDTree
    dist, _ = cKDTree(pos).query(pos, k=13)
    assert np.allclose(dist[:, 1].min(), d + gap) and np.all(dist[:, 1] >= d + gap - 1e-12)
    interior = np.all((pos > 0.015) & (pos < 0.035), axis=1)
    # 12 neighbours at the lattice spacing inside an HCP lattice
    assert np.allclose(dist[interior, 1:13], d + gap)
    assert np.all(pos - d / 2 >= -1e-12) and np.all(pos + d / 2 <= 0.05 + 1e-12)


# ------------------------------------------------------------------ contact forms: the conversion
@pytest.mark.parametrize("e", [0.14, 0.3, 0.7, 0.95, 1.0])
def test_viscoelastic_normal_gives_t_c_and_e_with_the_clamped_force(e):
    t_c = 1e-3
    w2, beta = derived.viscoelastic_normal(t_c, e)
    m = 3.4e-5
    assert derived.restitution_clamped(beta) == pytest.approx(e, abs=1e-12)
    assert derived.contact_duration_clamped(w2 * m, m, beta) == pytest.approx(t_c, rel=1e-12)


def test_contact_parameters_of_the_stiffness_form_are_the_old_constants():
    c = load_case("chute_40").contact
    p = derived.contact_parameters(c)
    assert p["kn_c"][0, 0] == c.kn_N_m and p["kn_m"][0, 0] == 0.0 and p["gn"][0, 0] == 2.0 * c.damping_ratio
    assert p["mu"][0, 0] == pytest.approx(math.tan(math.radians(53.0)))


def test_mixed_materials_use_the_mean_restitution_and_the_smaller_friction():
    c = load_case("sphere_pair:double")
    p = derived.contact_parameters(c.contact, c.grain_materials)
    assert p["kn_m"].shape == (2, 2)
    _, beta01 = derived.viscoelastic_normal(1e-4, 0.5 * (0.7 + 0.35))
    assert p["gn"][0, 1] == p["gn"][1, 0] == pytest.approx(2 * beta01)
    assert derived.restitution_clamped(0.5 * p["gn"][1, 1]) == pytest.approx(0.35)


def test_viscoelastic_time_step_is_the_safety_factor_times_t_c():
    c = load_case("drum:small")
    dt, reason, bound = derived.dem_time_step(c.material, c.contact, 0.05)
    assert dt == pytest.approx(5e-5) and "contact_time_s" in reason and bound > dt
    with pytest.raises(ValueError, match="stability bound"):
        derived.dem_time_step(c.material, c.contact, 0.05, dt_explicit=2 * bound)


# ------------------------------------------------------------------ the command line
def test_a_solver_the_case_leaves_out_is_refused_with_its_reason(tmp_path, capsys):
    from granbench.cli.main import main
    rc = main(["run", "mixer:small", "--solver", "mpm", "--results", str(tmp_path), "-q"])
    err = capsys.readouterr().err
    assert rc == 2 and "not run with MPM" in err and "moving-panel contact" in err
    assert not list(tmp_path.rglob("*.h5"))
    rc = main(["status", "sphere_pair", "--results", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0 and "excluded sphere_pair / mpm" in out and "not a continuum" in out


def test_mpm_refuses_what_it_cannot_run_naming_the_body():
    from granbench.mpm.solver import make_model
    with pytest.raises(ValueError, match=r"bodies\[1\] 'blades'.*moving-panel"):
        make_model(load_case("mixer:small"))


def test_an_error_inside_an_overridden_list_names_the_override():
    with pytest.raises(CaseError, match=r"override --set bodies=.*bodies\[0\]\.axis.*zero vector"):
        load_case("drum:small", ['bodies=[{name="d", kind="cylinder", point_m=[0,0,0], axis=[0,0,0], radius_m=0.05, '
                                 'length_m=0.03, friction=0.5}]'])
