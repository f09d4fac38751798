"""The names of the result file format (:mod:`cases.results`): the schema version, the groups,
the walls and their frame, the time-series columns (chute walls, bodies, derived), the snapshot
fields, the integrity digest's attribute and which root attributes are physics, and the solver
names a result may carry (a registered solver or ``external:<name>``).

Defined here once; :mod:`cases.results` (the writer) re-exports every name, and its docstring
gives the file's layout.
"""

from __future__ import annotations

import json
import re
from typing import Any

import numpy as np

from .walls import REPORTED, wall

SCHEMA_VERSION = "1.0"
SUPPORTED_VERSIONS = ("1.0",)

G_PROVENANCE = "provenance"
G_TIMESERIES = "timeseries"
G_SNAPSHOTS = "snapshots"

# the walls whose forces a result file carries, in column order, and their frame:
# wall → (outward normal: from the grains into the wall, tangent for the tangential
# component), both from the one wall registry :mod:`cases.walls`
WALLS: tuple[str, ...] = REPORTED
WALL_FRAME: dict[str, tuple[tuple, tuple]] = {w: (wall(w).normal_out, wall(w).tangent) for w in WALLS}

# column → (unit, doc, trailing shape or None for scalar, required)
TIMESERIES: dict[str, tuple[str, str, Any, bool]] = {
    "time_s": ("s", "end of the output interval, time since release", None, True),
    "kinetic_energy_J": ("J", "translational kinetic energy", None, True),
    "kinetic_energy_rot_J": ("J", "rotational kinetic energy (DEM)", None, False),
    "front_x_m": ("m", "largest x of any grain/point (flow front)", None, True),
    "mass_lost_kg": ("kg", "cumulative mass removed after leaving the domain", None, True),
    "wall_pressure_Pa": ("Pa", "normal pressure on the retaining wall per height bin, interval mean", "bins", False),
    "max_overlap_ratio": ("1", "largest overlap / smaller diameter over the interval (DEM)", None, False),
    "neighbour_rebuilds": ("1", "cumulative neighbour-list rebuilds (DEM)", None, False),
    "contacts": ("1", "number of active contacts at the end of the interval (DEM)", None, False),
    "max_cfl": ("1", "largest dt·(c_p + |v|)/dx over the interval (MPM)", None, False),
}
TIMESERIES["tracked_position_m"] = ("m", "position of each tracked (free) grain of a sphere_pairs case", "tracked",
                                    False)
TIMESERIES["tracked_velocity_m_s"] = ("m/s", "velocity of each tracked (free) grain of a sphere_pairs case",
                                      "tracked", False)
for _w in WALLS:
    # required in a chute case (geometry.kind = "chute"), absent in a bodies case
    TIMESERIES[f"force_{_w}_N"] = ("N", f"force by the grains on the {_w} wall, vector, interval mean", 3, True)
WALL_COLUMNS = tuple(f"force_{w}_N" for w in WALLS)

# per-body columns of a bodies case (geometry.kind = "bodies"): body_<name>_<quantity>, one set per
# body of the case (cases.schema.Body), all required there; the torque is about the body's centre
# (its rotation centre: cases.schema.Body.centre), the power is what the body gives the grains
BODY_COLUMNS: dict[str, tuple[str, str, Any]] = {
    "force_N": ("N", "force by the grains on the body, vector, interval mean", 3),
    "torque_Nm": ("N·m", "torque of the grains' forces on the body about its centre, vector, interval mean", 3),
    "power_W": ("W", "power the body gives the grains, Σ F_body→grain · v_body, interval mean", None),
}


def body_column(body: str, quantity: str) -> str:
    """``body_<name>_<quantity>`` (quantity a key of :data:`BODY_COLUMNS`)."""
    if quantity not in BODY_COLUMNS:
        raise KeyError(f"unknown body quantity {quantity!r}; known: {', '.join(BODY_COLUMNS)}")
    return f"body_{body}_{quantity}"


def column_spec(key: str, body_names=()) -> tuple | None:
    """(unit, doc, trailing shape, required) of a time-series column, or None if unknown
    (body columns are known for the names in ``body_names``)."""
    if key in TIMESERIES:
        return TIMESERIES[key]
    for q, (unit, doc, shape) in BODY_COLUMNS.items():
        for b in body_names:
            if key == f"body_{b}_{q}":
                return unit, doc, shape, True
    return None
DERIVED_TIMESERIES = {}
for _w in WALLS:
    DERIVED_TIMESERIES[f"force_{_w}_normal_N"] = ("N", f"normal force on the {_w} wall (compression > 0)")
    DERIVED_TIMESERIES[f"force_{_w}_tangential_N"] = ("N", f"tangential force on the {_w} wall along t")

# snapshot field → (unit, doc, trailing shape, required)
SNAPSHOT_FIELDS: dict[str, tuple[str, str, tuple, bool]] = {
    "position_m": ("m", "point position in the chute frame", (3,), True),
    "velocity_m_s": ("m/s", "point velocity", (3,), True),
    "mass_kg": ("kg", "point mass", (), True),
    "volume_m3": ("m³", "point volume (DEM: sphere solid volume; MPM: current material volume)", (), True),
    "radius_m": ("m", "sphere radius (DEM)", (), False),
    "angular_velocity_rad_s": ("rad/s", "angular velocity (DEM)", (3,), False),
    "stress_Pa": ("Pa", "Cauchy stress, tension positive (MPM)", (3, 3), False),
    "id": ("1", "stable point identifier", (), False),
    "colour": ("1", "grain colour for the mixing index (0, 1; −1: none) (DEM lattice cases)", (), False),
}

DIGEST_ATTR = "integrity_sha256"          # root attribute: digest of attributes + layout (see attrs_digest)

RECORDED_ATTRS = frozenset({"start_time", "end_time", "wall_seconds", "git_commit", DIGEST_ATTR})
"""Root attributes that say when, where and how fast a run was made — recorded, never part of what
two runs must agree on (with the ``env_*``, ``target_*``, thread-count and timing attributes:
:func:`is_physics_attr`)."""


def is_physics_attr(name: str) -> bool:
    """Whether a root attribute (or a key inside a JSON attribute) is part of a run's answer. Not:
    clock times and wall seconds, rates (``*_per_s``), thread counts, the environment (``env_*``,
    cases.environment), the runner's stamps (``target_*``), the git commit, the digest, and a packing's
    cache bookkeeping (``cached``, ``cache_key``). Two runs of one target in one environment agree
    bitwise on every physics attribute and dataset, whatever the thread count (tests/regression/
    test_determinism.py)."""
    return not (name in RECORDED_ATTRS or name.startswith(("env_", "target_")) or "wall_s" in name
                or name.endswith("per_s") or "threads" in name or name in ("cached", "cache_key"))


def physics_attrs(attrs) -> dict:
    """The physics attributes of a result's root ``attrs`` (:func:`is_physics_attr`); a JSON object
    attribute (e.g. ``dem_packing``) keeps only its physics keys."""
    out = {}
    for k in attrs:
        if not is_physics_attr(k):
            continue
        v = attrs[k]
        if isinstance(v, (str, bytes)):
            text = v.decode() if isinstance(v, bytes) else v
            if text.startswith("{"):
                try:
                    obj = json.loads(text)
                except ValueError:
                    obj = None
                if isinstance(obj, dict):
                    v = {kk: vv for kk, vv in obj.items() if is_physics_attr(kk)}
        out[k] = v.tolist() if isinstance(v, np.ndarray) else v
    return out
UNSEALED_PREFIX = "target_"               # root attributes stamped after close, outside the digest


# a result's solver: a registered solver's name (cases/solvers.py), or "external:<name>" for the results
# of another code or an experiment imported through cases/external.py (name: lower-case letters,
# digits, "_" and "-")
EXTERNAL_PREFIX = "external:"
EXTERNAL_NAME = re.compile(r"^[a-z0-9][a-z0-9_-]{0,63}$")


def is_external(solver: str) -> bool:
    """Whether ``solver`` names an imported result (``external:<name>``)."""
    return isinstance(solver, str) and solver.startswith(EXTERNAL_PREFIX)


def check_solver(solver: str) -> str:
    """``solver`` if it is a registered solver or ``external:<name>`` with a valid name, else ValueError."""
    from .solvers import names
    if solver in names():
        return solver
    if is_external(solver) and EXTERNAL_NAME.match(solver[len(EXTERNAL_PREFIX):]):
        return solver
    own = ", ".join(repr(n) for n in names())
    raise ValueError(f"solver must be a registered one ({own}) or 'external:<name>' (name: 1-64 of a-z, 0-9, '_', "
                     f"'-', starting with a letter or digit), got {solver!r}")
