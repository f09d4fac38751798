"""Case families (cases/families.py, compare/families.py): decided once from the case; the report,
the analysis and the baselines come from the family."""

from __future__ import annotations

import pytest

from granbench.cases import families
from granbench.cases.bodies import SHAPE_TEXT, describe_body
from granbench.cases.loader import library_names, list_variants, load_case
from granbench.cases.schema import BODY_KINDS

EXPECTED = {"chute_30": "chute", "chute_40": "chute", "impact_block": "chute", "column_collapse": "chute",
            "column_slot": "chute", "bounce": "chute", "drum": "drum", "mixer": "mixer", "sphere_pair": "sphere_pair"}


@pytest.mark.parametrize("name", sorted(library_names()))
def test_every_library_case_and_variant_has_its_family(name):
    assert name in EXPECTED, f"a new library case {name!r}: say which family it is here"
    for spec in [name, *(f"{name}:{v}" for v in list_variants(name))]:
        assert load_case(spec).family == EXPECTED[name], spec


def test_the_rule_reads_the_case_not_its_name(tmp_path):
    # a drum whose cylinder stands upright is no drum; without a rotating horizontal cylinder nor blades:
    # the generic bodies family
    c = load_case("drum:small")
    assert families.family(c) == "drum" and families.drum_body(c) is c.bodies[0]
    import dataclasses
    upright = dataclasses.replace(c.bodies[0], axis=(0.0, 0.0, 1.0))
    assert families.family(dataclasses.replace(c, bodies=(upright,))) == "bodies"
    still = dataclasses.replace(c.bodies[0], motion="fixed")
    assert families.family(dataclasses.replace(c, bodies=(still,))) == "bodies"


def test_every_body_kind_describes_itself():
    assert set(SHAPE_TEXT) == set(BODY_KINDS)
    b = load_case("mixer:small").bodies
    texts = [describe_body(x) for x in b]
    assert any(t.startswith("4 blades") or "blades, radius" in t for t in texts), texts
    assert all("friction" in t for t in texts)
    import dataclasses
    with pytest.raises(ValueError, match="no description for kind 'spring'"):
        describe_body(dataclasses.replace(b[0], kind="spring"))


def test_compare_takes_analysis_report_and_baselines_from_the_family():
    from granbench.compare import baseline, metrics, report_bodies
    from granbench.compare.families import family
    chute, drum, pair = load_case("chute_40:small"), load_case("drum:small"), load_case("sphere_pair")
    assert family(chute).settings_type is metrics.Settings and family(chute).imports and family(chute).ensembles
    assert family(drum).settings_type is report_bodies.BodiesSettings and not family(drum).imports
    assert baseline.metrics_for(drum) == baseline.DRUM_METRICS
    assert "peak_kN_m" in baseline.metrics_for(chute)
    with pytest.raises(ValueError, match="no baseline metrics for a case of the 'sphere_pair' family"):
        baseline.metrics_for(pair)


def test_every_bodies_family_supplies_each_part_of_its_report():
    """A family's measures, figures, headline, notes, metrics rows, key figures and index cell come from
    tables keyed by the family; a family missing from one would fail at its first report."""
    from granbench.compare import bodies_analysis, bodies_figures, bodies_tables, report_bodies
    fams = set(families.FAMILIES) - {"chute"}
    for table in (bodies_analysis.FAMILY_MEASURES, bodies_figures.KIND_FIGURES, report_bodies.HEADLINES,
                  report_bodies.NOTES, bodies_tables.METRIC_ROWS, bodies_tables.KEY_FIGURES, bodies_tables.INDEX_CELLS):
        assert set(table) == fams, (table, fams)
