"""continuum.model = "mohr_coulomb" | "mu_i" in case files (issue 14, item 1): each model's own
required keys, no defaults, mixing keys is an error naming the key, a variant that names the
model replaces the base continuum table; and a μ(I) chute case runs end to end in MPM."""
import math
import re
from pathlib import Path

import pytest

from granbench.cases.loader import CaseError, load_case

LIB = Path(__file__).resolve().parents[2] / "cases" / "library"
MU_I = ('continuum = { model = "mu_i", youngs_modulus_Pa = 50.0e3, poisson_ratio = 0.25, mu_s = 0.38, '
        'mu_2 = 0.64, I0 = 0.28, grain_diameter_m = 0.0141 }')


def _case_file(tmp_path, extra="", continuum=None):
    """chute_40.toml with its [continuum] table replaced by ``continuum`` (a TOML body) and
    ``extra`` appended (variants)."""
    text = (LIB / "chute_40.toml").read_text()
    if continuum is not None:
        text = re.sub(r"\[continuum\][^\[]*", "[continuum]\n" + continuum + "\n\n", text, count=1)
    p = tmp_path / "c.toml"
    p.write_text(text + "\n" + extra)
    return p


def test_mohr_coulomb_stays_the_default_and_its_hash_is_unchanged():
    c = load_case("chute_40:small")
    assert c.continuum.model == "mohr_coulomb" and c.continuum.mu_s is None
    assert c.solver_hash("mpm") == "6b7577213ef15831"       # the value before the model key existed


def test_a_mu_i_variant_replaces_the_base_continuum(tmp_path):
    p = _case_file(tmp_path, "[variants.mu]\n" + MU_I + "\n")
    c = load_case(f"{p}:mu")
    k = c.continuum
    assert (k.model, k.mu_s, k.mu_2, k.I0, k.grain_diameter_m) == ("mu_i", 0.38, 0.64, 0.28, 0.0141)
    assert k.friction_angle_deg is None and k.cohesion_Pa is None       # not inherited from the base
    assert k.dilatancy_angle_rad == 0.0 and k.friction_angle_rad == math.atan(0.38)
    assert "μ(I)" in k.summary
    assert load_case(str(p)).continuum.model == "mohr_coulomb"          # the base is left alone


def test_a_variant_that_switches_the_contact_model_replaces_the_contact_table(tmp_path):
    p = _case_file(tmp_path, '[variants.hm]\ncontact = { model = "hertz_mindlin", youngs_modulus_Pa = 1.0e7, '
                   'poisson_ratio = 0.3, restitution_normal = 0.5, friction_angle_deg = 25.0 }\n'
                   '[variants.roll]\ncontact = { rolling_model = "constant_torque", rolling_friction = 0.1 }\n')
    hm = load_case(f"{p}:hm").contact
    assert hm.model == "hertz_mindlin" and hm.kn_N_m is None and hm.friction_angle_deg == 25.0
    roll = load_case(f"{p}:roll").contact        # no model key: merged into the base's linear table
    assert roll.model == "linear" and roll.kn_N_m == 400.0e3 and roll.rolling_model == "constant_torque"


@pytest.mark.parametrize("continuum, key, words", [
    # a key of the other model
    ('model = "mu_i"\nyoungs_modulus_Pa = 5e4\npoisson_ratio = 0.25\nmu_s = 0.38\nmu_2 = 0.64\nI0 = 0.28\n'
     'grain_diameter_m = 0.0141\nfriction_angle_deg = 53.0', "continuum.friction_angle_deg", "belongs to"),
    ('youngs_modulus_Pa = 5e4\npoisson_ratio = 0.25\nfriction_angle_deg = 53.0\ndilatancy_angle_deg = 0.0\n'
     'cohesion_Pa = 0.0\nmu_s = 0.4', "continuum.mu_s", "belongs to"),
    # a model's required key missing (no defaults)
    ('model = "mu_i"\nyoungs_modulus_Pa = 5e4\npoisson_ratio = 0.25\nmu_s = 0.38\nmu_2 = 0.64\n'
     'grain_diameter_m = 0.0141', "continuum.I0", "required when continuum.model = 'mu_i'"),
    ('youngs_modulus_Pa = 5e4\npoisson_ratio = 0.25\nfriction_angle_deg = 53.0\ncohesion_Pa = 0.0',
     "continuum.dilatancy_angle_deg", "required when continuum.model = 'mohr_coulomb'"),
    # μ2 must exceed μs
    ('model = "mu_i"\nyoungs_modulus_Pa = 5e4\npoisson_ratio = 0.25\nmu_s = 0.6\nmu_2 = 0.5\nI0 = 0.28\n'
     'grain_diameter_m = 0.0141', "continuum.mu_2", "must exceed continuum.mu_s"),
    # an unknown model
    ('model = "mu_I"\nyoungs_modulus_Pa = 5e4\npoisson_ratio = 0.25', "continuum.model", "mu_i"),
    # out of range
    ('model = "mu_i"\nyoungs_modulus_Pa = 5e4\npoisson_ratio = 0.25\nmu_s = 0.38\nmu_2 = 0.64\nI0 = -1.0\n'
     'grain_diameter_m = 0.0141', "continuum.I0", "> 0"),
])
def test_bad_continuum_tables_name_key_value_and_file(tmp_path, continuum, key, words):
    p = _case_file(tmp_path, continuum=continuum)
    with pytest.raises(CaseError) as e:
        load_case(str(p))
    msg = str(e.value)
    assert e.value.key == key and words in msg and str(p) in msg, msg


def test_a_mu_i_override_on_a_mohr_coulomb_case_names_the_key_to_remove():
    with pytest.raises(CaseError) as e:
        load_case("chute_40:small", ["continuum.model=mu_i", "continuum.mu_s=0.38", "continuum.mu_2=0.6",
                                     "continuum.I0=0.3", "continuum.grain_diameter_m=0.014"])
    assert e.value.key in ("continuum.friction_angle_deg", "continuum.dilatancy_angle_deg", "continuum.cohesion_Pa")
    assert "--set 'continuum={ model = \"mu_i\", … }'" in str(e.value)
    # which is what works: the whole table
    c = load_case("chute_40:small", ["continuum=" + MU_I.split("=", 1)[1]])
    assert c.continuum.model == "mu_i" and c.continuum.cohesion_Pa is None


def test_a_mu_i_chute_runs_end_to_end_beside_mohr_coulomb_in_a_report(tmp_path):
    """chute_40:small and its μ(I) variant for 0.4 s through the runner and ``granbench report
    --mpm-variant``: the μ(I) result says which model ran and the material left the box, and
    the report has the "MPM (mu)" column with the μ(I) parameters in its set-up table."""
    import json

    import h5py

    from granbench.cli.main import main
    p = _case_file(tmp_path, "[variants.mu]\n" + MU_I + "\n"
                   'geometry = { chute_length_m = 0.80, chute_width_m = 0.15, gate_x_m = 0.15, '
                   'sample_height_m = 0.15, wall_x_m = 0.65, wall_height_m = 0.30 }\n')
    res, out = tmp_path / "res", tmp_path / "rep"
    rc = main(["report", f"{p}:small", "--solver", "mpm", "--mpm-variant", "mu", "--set", "run.end_time_s=0.4",
               "--results", str(res), "--out", str(out), "-q"])
    assert rc == 0
    (h5,) = [f for f in res.rglob("mpm-*.h5") if "mu" in f.parent.name.split("__")[-1]]
    with h5py.File(h5) as f:
        assert bool(f.attrs["completed"])
        num = json.loads(f["provenance"].attrs["numerics_json"])
        assert "mu(I)" in num["scheme"]["constitutive"]
        front = f["timeseries/front_x_m"][()]
        assert front[-1] > 0.25 > 0.15 >= front[0] - 1e-9
    (md,) = out.rglob("report.md")
    text = md.read_text()
    assert "| MPM | MPM (mu) |" in text
    assert "μ(I) (μs 0.38, μ2 0.64, I0 0.28, d 14.1 mm) continuum" in text
    assert "2-D plane strain Mohr-Coulomb continuum" in text
