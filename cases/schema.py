"""The case schema: frozen, typed dataclasses, one per TOML block.

Every field carries its unit, a one-line doc and its allowed range in its
dataclass metadata; :mod:`cases.loader` validates a TOML file against these
declarations, so the table below *is* the specification of a case file.
``granbench show --schema`` prints it.

The block dataclasses and :func:`spec`, which declares their fields, are in
:mod:`cases.schema_blocks` (re-exported here); this module holds the bounds on text and
output, the hash rules (:data:`EXECUTION_KEYS`, :data:`HASH_NEUTRAL`), the :class:`Case`, the
numerics blocks of the registered solvers and the schema table.

Conventions (DESIGN.md §2): SI units, angles in degrees in the file (keys ending
in ``_deg``) and in radians through ``*_rad`` properties, converted here once.
Chute frame: x down the chute along the base, y across, z normal to the base;
the base is z = 0, lateral walls y = ±W/2, the back wall of the sample box
x = 0, the gate x = gate_x, the retaining wall x = wall_x (normal −x).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Any, Optional

from . import solvers
from .schema_blocks import (BODY_KINDS, MOTIONS, Body, Contact, Continuum, Geometry,  # noqa: F401 (re-exported)
                            GrainMaterial, Material, Output, Preparation, Reference, RunControl, Vec3,
                            spec)


# Bounds on text and on output (the loader refuses beyond them, naming key, value and bound):
NAME_PATTERN = r"[A-Za-z0-9][A-Za-z0-9_-]*"
"""Case and variant names: letters, digits, ``_`` and ``-``, starting with a letter or digit (no path
separators, no ``.``/``..``, not empty): a name becomes a folder of the results and reports."""
MAX_NAME_CHARS = 64
MAX_DESCRIPTION_CHARS = 10_000
MAX_TEXT_CHARS = 2_000           # every other string key (citation, what was measured, …)
MAX_LIST_ITEMS = 100             # list-of-strings keys (reference.reconstructed)
MAX_TIMESERIES_ROWS = 1_000_000  # run.end_time_s / output.timeseries_interval_s + 1
MAX_SNAPSHOTS = 10_000           # run.end_time_s / output.snapshot_interval_s + 1

# numerics keys that are execution resources, not part of a result's identity: results are the
# same for any value (DEM: bitwise across thread counts, tests/unit/test_dem_kernels.py; MPM: P2G
# by slab colouring and serial wall sums, tests/unit/test_case_limits.py), so Case.solver_hash
# leaves them out and changing them never makes a new target; every solver's numerics block declares
# them (cases/solvers.py checks a descriptor's block against this one tuple)
EXECUTION_KEYS = solvers.EXECUTION_KEYS

# keys added after results and baselines were stored: at these values they are left out of the
# canonical JSON and so out of every hash (a chute case written before they existed keeps its keys)
HASH_NEUTRAL = {
    ("geometry", "kind"): "chute",
    ("geometry", "domain_lo_m"): None,
    ("geometry", "domain_hi_m"): None,
    ("geometry", "periodic_x"): False,
    ("geometry", "periodic_y"): False,
    ("contact", "contact_time_s"): None,
    ("continuum", "model"): "mohr_coulomb",
    ("continuum", "mu_s"): None,
    ("continuum", "mu_2"): None,
    ("continuum", "I0"): None,
    ("continuum", "grain_diameter_m"): None,
    ("contact", "restitution_normal"): None,
    ("contact", "restitution_tangential"): None,
    ("contact", "model"): "linear",
    ("contact", "youngs_modulus_Pa"): None,
    ("contact", "poisson_ratio"): None,
    ("contact", "rolling_model"): "none",
    ("contact", "rolling_damping"): None,
    ("preparation", "pairs"): 1,
    ("preparation", "pair_spacing_m"): None,
    ("preparation", "lattice_lo_m"): None,
    ("preparation", "lattice_hi_m"): None,
    ("preparation", "lattice_gap_m"): None,
    ("preparation", "colour_axis"): "none",
    ("preparation", "lattice_sizes"): "equal",
    ("preparation", "lattice_fixed_below_m"): None,
    ("run", "solver_notes"): "",
    ("bodies",): (),
    ("grain_materials",): (),
}


@dataclass(frozen=True, kw_only=True)
class Case:
    """A fully resolved, validated case (after variant and overrides)."""

    name: str
    description: str
    geometry: Geometry
    material: Material
    contact: Contact
    continuum: Optional[Continuum]        # None only when run.solvers leaves MPM out
    preparation: Preparation
    output: Output
    run: RunControl
    numerics: Any                         # numerics_class(): one block per registered solver
    reference: Reference
    bodies: tuple = ()                    # Body, in file order
    grain_materials: tuple = ()           # GrainMaterial, in file order
    variant: Optional[str] = None
    source: Optional[str] = None          # file it was read from (not part of the hash)
    overrides: tuple = ()                 # "key=value" strings applied (part of the hash through values)

    @property
    def label(self) -> str:
        return self.name if not self.variant else f"{self.name}:{self.variant}"

    @property
    def family(self) -> str:
        """The experiment this case is (cases.families: chute, sphere_pair, mixer, drum, bodies)."""
        from .families import family
        return family(self)

    def physics_dict(self) -> dict:
        """Canonical dict of everything that defines the case (no source path); keys of
        :data:`HASH_NEUTRAL` at their neutral value are left out."""
        d = dataclasses.asdict(self)
        for k in ("source", "overrides"):
            d.pop(k)
        d = _jsonable(d)
        for path, neutral in HASH_NEUTRAL.items():
            node = d
            for p in path[:-1]:
                node = node[p] if isinstance(node, dict) else None
            if isinstance(node, dict) and path[-1] in node and node[path[-1]] == _jsonable(neutral):
                del node[path[-1]]
        # each solver's numerics keys added after its results were stored (its descriptor's hash_neutral)
        for name, desc in solvers.descriptors().items():
            node = d["numerics"].get(name, {})
            for k, neutral in desc.hash_neutral.items():
                if k in node and node[k] == _jsonable(neutral):
                    del node[k]
        # run.solvers at its default (every registered solver of the family) is left out too
        if d["run"].get("solvers") == list(solvers.default_solvers(self.geometry.kind)):
            del d["run"]["solvers"]
        return d

    def body(self, name: str) -> Body:
        for b in self.bodies:
            if b.name == name:
                return b
        raise KeyError(f"case {self.label} has no body {name!r}")

    def to_json(self) -> str:
        return json.dumps(self.physics_dict(), sort_keys=True, separators=(",", ":"))

    @property
    def content_hash(self) -> str:
        """SHA-256 (first 16 hex digits) of the canonical case JSON."""
        return hashlib.sha256(self.to_json().encode()).hexdigest()[:16]

    def solver_hash(self, solver: str) -> str:
        """Hash of what one solver reads: shared physics, the solver-specific blocks its descriptor
        ``reads`` (cases.solvers.SOLVER_BLOCKS) and its own numerics block, without the execution
        resources (:data:`EXECUTION_KEYS`: thread count, memory limit, run limits)."""
        d = self.physics_dict()
        for other in list(d["numerics"]):
            if other != solver:
                d["numerics"].pop(other)
        own = d["numerics"][solver]
        # max_memory_GB is dropped (it came after the keys already stored); threads is pinned to its
        # default rather than dropped, so that the keys of existing results and baselines stay valid;
        # the run limits (max_steps, max_hours: issue 24) are dropped like max_memory_GB
        for k in EXECUTION_KEYS:
            if k != "threads":
                own.pop(k, None)
        own["threads"] = 0
        reads = solvers.descriptor(solver).reads
        for b in solvers.SOLVER_BLOCKS:
            if b not in reads:
                d.pop(b, None)
        d.pop("description"), d.pop("reference")
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


BLOCKS = {
    "geometry": Geometry,
    "material": Material,
    "contact": Contact,
    "continuum": Continuum,
    "preparation": Preparation,
    "output": Output,
    "run": RunControl,
    "reference": Reference,
}
LIST_BLOCKS = {"bodies": Body, "grain_materials": GrainMaterial}   # [[name]] arrays of tables


def numerics_blocks() -> dict:
    """{solver: the dataclass of its ``[numerics.<solver>]`` block}, from the solver registry
    (:mod:`granbench.cases.solvers`: each solver package declares its own)."""
    return {n: d.numerics for n, d in solvers.descriptors().items()}


@functools.lru_cache(maxsize=1)
def numerics_class() -> type:
    """The frozen dataclass of a case's ``[numerics]``: one field per registered solver, holding its
    block (``case.numerics.dem``). Built once per process from the registry; importable as
    ``granbench.cases.schema.Numerics`` (so that a Case pickles)."""
    cls = dataclasses.make_dataclass(
        "Numerics", [(n, b, field(default_factory=b)) for n, b in numerics_blocks().items()],
        frozen=True, kw_only=True)
    cls.__module__ = __name__
    cls.__doc__ = "Numerics per solver: change accuracy and cost, not the physics (one block per registered solver)."
    return cls


def __getattr__(name):
    if name == "Numerics":
        return numerics_class()
    if name == "NUMERICS_BLOCKS":
        return numerics_blocks()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        raise ValueError("non-finite value in a case")
    return x


def schema_rows():
    """Yield (key, type, unit, required, default, doc) for every case key."""
    def rows(prefix, cls):
        for f in dataclasses.fields(cls):
            md = f.metadata
            req = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
            default = None if req else f.default
            yield (f"{prefix}.{f.name}", _type_name(f.type), md.get("unit"), req, default, md.get("doc"))
    for b, cls in BLOCKS.items():
        yield from rows(b, cls)
    for b, cls in LIST_BLOCKS.items():
        yield from rows(f"{b}[]", cls)
    for b, cls in numerics_blocks().items():
        yield from rows(f"numerics.{b}", cls)


def _type_name(t) -> str:
    return str(t).replace("Optional[", "").replace("]", "").replace("typing.", "")
