"""The solver descriptor: everything the rest of granbench knows about a solver, given by its package.

A solver package registers one :class:`SolverDescriptor` under the entry-point group
``granbench.solvers`` (``pyproject.toml``)::

    [project.entry-points."granbench.solvers"]
    dem = "granbench.dem.descriptor:DESCRIPTOR"

The contract, the runner, compare and the command line ask the registry (:func:`descriptor`,
:func:`descriptors`) for the solver's label, colours, its ``[numerics.<name>]`` block, the case
blocks it reads, the case families it runs, its resource estimates, how an ensemble varies it and
how a report describes its model; none of them names a solver. A third solver is a package with a
model module (the protocol of :mod:`granbench.cases.driver`) and a descriptor, and an entry point.

The descriptor module must be pure Python over the contract: no compiled kernels, no Taichi,
nothing started. Every process imports it (the loader builds the numerics blocks from it); the
worker alone imports :attr:`SolverDescriptor.module`.

Where the entry points come from: granbench's own from the repository's ``pyproject.toml`` in a
checkout, else from the installed distribution's metadata; every other installed distribution's
too (a plug-in solver installs its own). The registry is read once per process.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import tomllib
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Callable, Optional

GROUP = "granbench.solvers"
ROOT = Path(__file__).resolve().parents[1]

SOLVER_BLOCKS = ("contact", "continuum")
"""The physics blocks of a case that only some solvers read: ``contact`` (the grain contact law) and
``continuum`` (the continuum's constitutive model). A solver names those it reads in
:attr:`SolverDescriptor.reads`; the others never enter its key. Every other block is shared."""

FAMILIES = ("chute", "bodies")
"""The frames (``geometry.kind``: the chute, or a vessel of bodies) a solver may run; a
descriptor's ``families``. (The experiments within them, drum, mixer, …, are cases/families.py's.)"""

KINDS = ("discrete", "continuum")
"""What a solver's points are: grains (with a radius, at the grain density) or material points of a
continuum (at the bulk density)."""

EXECUTION_KEYS = ("threads", "max_memory_GB", "max_steps", "max_hours")
"""Keys every numerics block declares: execution resources, outside every hash (cases.schema)."""


class SolverRegistryError(RuntimeError):
    """An entry point of :data:`GROUP` that cannot be loaded or does not name a valid descriptor
    (a broken or hostile plug-in): the command line says so in one line and exits 2."""


@dataclass(frozen=True, kw_only=True)
class SolverDescriptor:
    """One solver, as its package describes it.

    Identity and display: ``name`` (registry key, the prefix of its result files, ``--solver``),
    ``label`` (tables, legends: "DEM"), ``method`` (one line of what it models), ``kind``
    ("discrete": its points are grains with a radius; "continuum": material points of a continuum
    at the bulk density), ``order`` (tables
    and figures list solvers by it; the lowest one present is the reference of relative
    differences), ``color`` and ``variant_colors`` (matplotlib colours of its results and of
    another variant's runs), ``marker`` and ``linestyle`` (sweep plots).

    What it runs: ``module`` (the model module the worker imports), ``numerics`` (the frozen
    dataclass of ``[numerics.<name>]``, declaring every :data:`EXECUTION_KEYS` key), ``reads``
    (which of :data:`SOLVER_BLOCKS` it reads; a case that lists the solver must have them),
    ``families`` (the :data:`FAMILIES` it runs: a case of another family leaves it out of its
    default ``run.solvers``), ``check`` (``check(case)`` raises ValueError naming what its model
    cannot represent in a valid case of a family it runs; asked before a run), ``validate(case)`` → None
    or (key, value or None when the key is missing, rule): what a case that lists the solver must satisfy (the loader refuses it
    otherwise, naming the file), ``frictionless_walls`` (chute walls it
    models without friction whatever the material says: cases.walls).

    Estimates (checked before any worker starts: cases.limits): ``steps(case)`` → the steps dict of
    :func:`granbench.cases.limits.steps_estimate` or None; ``step_cost(case)`` → (seconds per step,
    how); ``memory(case)`` → {"total", "snapshots", "timeseries", "base", …} bytes; ``speed_bounds(case)``
    → [(m/s, why)]; ``threads_error(case)`` → None or (key, value, rule).

    Ensembles (compare.baseline, ``report --seeds``): ``ensemble(case, n)`` → [(label, overrides)] of
    n − 1 members besides the nominal run; ``nominal_label(case)`` → what the nominal run is within
    it; ``variations(case)`` → [overrides] of a baseline's variability runs.

    Reports: ``describe_model(result)`` and ``describe_resolution(result)`` → one line each.

    ``hash_neutral``: {numerics key: value} added after its results were stored; at that value the key
    is left out of the canonical case JSON and every hash (cases.schema.HASH_NEUTRAL for the shared
    blocks).
    """

    name: str
    label: str
    method: str
    kind: str = "discrete"
    module: str
    numerics: type
    reads: tuple = ()
    families: tuple = FAMILIES
    order: int = 100
    color: str = "tab:gray"
    variant_colors: tuple = ("tab:gray",)
    marker: str = "o"
    linestyle: str = "-"
    check: Optional[Callable] = None
    validate: Optional[Callable] = None
    frictionless_walls: tuple = ()
    steps: Optional[Callable] = None
    step_cost: Optional[Callable] = None
    memory: Optional[Callable] = None
    speed_bounds: Optional[Callable] = None
    threads_error: Optional[Callable] = None
    ensemble: Optional[Callable] = None
    nominal_label: Optional[Callable] = None
    variations: Optional[Callable] = None
    describe_model: Optional[Callable] = None
    describe_resolution: Optional[Callable] = None
    hash_neutral: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"solver {self.name!r}: kind {self.kind!r}: not among {KINDS}")
        bad = [b for b in self.reads if b not in SOLVER_BLOCKS]
        if bad:
            raise ValueError(f"solver {self.name!r}: reads {bad}: not among {SOLVER_BLOCKS}")
        bad = [f for f in self.families if f not in FAMILIES]
        if bad:
            raise ValueError(f"solver {self.name!r}: families {bad}: not among {FAMILIES}")
        if not dataclasses.is_dataclass(self.numerics):
            raise ValueError(f"solver {self.name!r}: numerics must be a dataclass, got {self.numerics!r}")
        names = {f.name for f in dataclasses.fields(self.numerics)}
        missing = [k for k in EXECUTION_KEYS if k not in names]
        if missing:
            raise ValueError(f"solver {self.name!r}: its numerics block {self.numerics.__name__} lacks {missing}")


def _entry_points() -> dict[str, str]:
    """{name: "module:attribute"} of :data:`GROUP`: granbench's own from the repository's pyproject.toml
    in a checkout (the source of truth there: an installed copy's metadata, or a stale
    ``granbench.egg-info`` left in the working directory, may be older), else from the installed
    distribution; then every other installed distribution's (a plug-in solver's)."""
    found = {}
    py = ROOT / "pyproject.toml"
    checkout = py.is_file() and (ROOT / "cases" / "solvers.py").is_file()
    if checkout:
        found.update(tomllib.loads(py.read_text()).get("project", {}).get("entry-points", {}).get(GROUP, {}))
    for ep in metadata.entry_points(group=GROUP):
        own = ep.dist is not None and ep.dist.name == "granbench"
        if not (own and checkout):
            found.setdefault(ep.name, ep.value)
    return found


@functools.lru_cache(maxsize=1)
def descriptors() -> dict[str, SolverDescriptor]:
    """{name: descriptor} of every registered solver, in :attr:`SolverDescriptor.order`, then by name."""
    out = {}
    for name, value in _entry_points().items():
        module, _, attr = value.partition(":")
        try:
            d = getattr(importlib.import_module(module), attr or "DESCRIPTOR")
        except (ImportError, AttributeError, ValueError) as e:   # ValueError: a descriptor that fails its checks
            raise SolverRegistryError(f"solver {name!r}: entry point {value!r} of {GROUP!r} cannot be loaded: "
                                      f"{type(e).__name__}: {e}") from e
        if not isinstance(d, SolverDescriptor) or d.name != name:
            raise SolverRegistryError(f"solver {name!r}: entry point {value!r} of {GROUP!r} must name a "
                                      f"SolverDescriptor called {name!r}, not {type(d).__name__}")
        out[name] = d
    return dict(sorted(out.items(), key=lambda kv: (kv[1].order, kv[0])))


def names() -> tuple[str, ...]:
    """The registered solvers' names, in order."""
    return tuple(descriptors())


def descriptor(name: str) -> SolverDescriptor:
    """The descriptor of solver ``name``; ValueError naming the registered ones."""
    try:
        return descriptors()[name]
    except KeyError:
        raise ValueError(f"unknown solver {name!r}; registered: {', '.join(descriptors()) or 'none'} "
                         f"(entry points {GROUP!r})") from None


def find(name: str) -> SolverDescriptor | None:
    """The descriptor of ``name`` or of the solver ``name`` is a variant of (``mpm:small_mu_i``), else None
    (an imported result, ``external:…``)."""
    d = descriptors()
    return d.get(name) or d.get(str(name).partition(":")[0])


def order_key(name: str) -> tuple:
    """Sort key: registered solvers by order, their variants beside them, then everything else as given."""
    d = find(name)
    return (0, d.order, d.name, name) if d is not None else (1, 0, "", "")


def default_solvers(family: str) -> tuple[str, ...]:
    """``run.solvers`` of a case that does not say: every registered solver that runs ``family``."""
    return tuple(n for n, d in descriptors().items() if family in d.families)


def reading(block: str) -> tuple[str, ...]:
    """The registered solvers that read ``block`` (one of :data:`SOLVER_BLOCKS`)."""
    return tuple(n for n, d in descriptors().items() if block in d.reads)
