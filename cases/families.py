"""Case families: what kind of experiment a case is, decided once from the validated case.

``geometry.kind`` says which frame a case lives in (the chute, or a vessel of bodies); the family
says which experiment it is, and through it compare picks the measures, the report and the
baselines (compare/families.py). The families:

=============  =========================================================================
chute          the chute frame (geometry.kind = "chute"): flow down an incline, a wall
sphere_pair    bodies frame, preparation.dem = "sphere_pairs": free spheres dropped on fixed ones
mixer          bodies frame with a "blades" body: a bladed mixer
drum           bodies frame with a cylinder rotating about a horizontal axis: a rotating drum
bodies         any other bodies case (planes, panels, cylinders): the generic body measures
=============  =========================================================================

The rule is evaluated in that order (a sphere-pair case with blades would be a sphere pair); it is
the only place that reads body shapes to name the experiment.
"""

from __future__ import annotations

FAMILIES = ("chute", "sphere_pair", "mixer", "drum", "bodies")


def _horizontal_axis(axis) -> bool:
    from .bodies import unit
    return abs(unit(axis)[2]) < 1e-9


def drum_body(case):
    """The rotating cylinder of a drum case (about a horizontal axis), or None."""
    return next((b for b in case.bodies if b.kind == "cylinder" and b.motion == "rotation"
                 and _horizontal_axis(b.axis)), None)


def family(case) -> str:
    """The family of a validated case (the module docstring's table)."""
    if case.geometry.is_chute:
        return "chute"
    if case.preparation.dem == "sphere_pairs":
        return "sphere_pair"
    if any(b.kind == "blades" for b in case.bodies):
        return "mixer"
    if drum_body(case) is not None:
        return "drum"
    return "bodies"
