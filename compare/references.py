"""Experimental reference values with their provenance (compare/data/*.json).

The measured maxima apply to the full-size tests; for a reduced variant
(``case_variant`` set, e.g. ``small``) :func:`measurement` still returns the
value but with ``applies = False``, and the report labels it "for orientation
only" instead of comparing against it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from granbench.cases.schema import Case

DATA = Path(__file__).resolve().parent / "data"
MEASUREMENTS_FILE = DATA / "chute_measurements.json"


@dataclass(frozen=True)
class Measurement:
    case_name: str
    peak_kN_m: float
    quantity: str
    source: str
    original: str
    uncertainty: str
    applies_to: str
    applies: bool           # False for a reduced variant of the measured case

    def label(self) -> str:
        return (f"experiment max {self.peak_kN_m:g} kN/m"
                + ("" if self.applies else " (full-size test; orientation only)"))


@lru_cache(maxsize=None)
def _table() -> dict:
    return json.loads(MEASUREMENTS_FILE.read_text())["measurements"]


def measurement(case_name: str, variant: str | None = None) -> Measurement | None:
    """The measured maximum for a case name ("chute_40"), or None if there is none."""
    rec = _table().get(case_name)
    if rec is None:
        return None
    return Measurement(case_name=case_name, peak_kN_m=float(rec["peak_normal_force_kN_m"]),
                       quantity=rec["quantity"], source=rec["source"], original=rec["original"],
                       uncertainty=rec["uncertainty"], applies_to=rec["applies_to"], applies=not variant)


def for_case(case: Case) -> Measurement | None:
    """Measurement for a case (``Result.case``: the validated Case of a result file)."""
    return measurement(case.name, case.variant)
