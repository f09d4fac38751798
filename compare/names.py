"""Display names and curve colours of solvers, one vocabulary for every table, legend and title of a report.

A registered solver is named and coloured by its descriptor (granbench.cases.solvers: ``dem`` →
"DEM", blue); ``external:NAME`` (an imported result of another code or an experiment, ``granbench
import``) → "NAME (imported)"; ``SOLVER:VARIANT`` (the run of another variant of the case file,
``granbench report --mpm-variant / --dem-variant``) → "LABEL (VARIANT)", in a colour of its
solver's ``variant_colors``. Both :mod:`compare.report` and :mod:`compare.paper_figures` (which
never imports the report) name solvers through :data:`NAMES`, so that a figure's legend and the
report's tables say the same words, and draw a solver in the same colour (:data:`COLORS`).
"""

from __future__ import annotations

import zlib

from granbench.cases.solvers import descriptors, find

EXTERNAL_PREFIX = "external:"     # an imported result of another code or an experiment (cases/external.py)


class _SolverNames(dict):
    """``NAMES[solver]`` → its display name (see the module docstring); ``NAMES.get`` would skip
    the rule for keys not stored, so call it by index."""

    def __missing__(self, key):
        key = str(key)
        if key.startswith(EXTERNAL_PREFIX):
            return f"{key[len(EXTERNAL_PREFIX):]} (imported)"
        own, sep, variant = key.partition(":")
        d = descriptors().get(own)
        if d is not None:
            return f"{d.label} ({variant})" if sep else d.label
        return key

    def get(self, key, default=None):   # the rule holds for .get too
        return self[key]


NAMES = _SolverNames()


_EXTRA_COLORS = ("tab:green", "tab:purple", "tab:brown", "tab:olive", "tab:gray")   # imported results


class _SolverColors(dict):
    """Curve colour of a solver: its descriptor's (DEM blue, MPM red); a variant's run a colour of its
    solver's ``variant_colors``, so that it never takes an import's colour or its solver's; others a
    fixed colour from their name (the same imported code gets the same colour in every report)."""

    def __missing__(self, key):
        key = str(key)
        d = find(key)
        if d is not None and key == d.name:
            return d.color
        pal = d.variant_colors if d is not None and ":" in key else _EXTRA_COLORS
        return pal[zlib.crc32(key.encode()) % len(pal)]


COLORS = _SolverColors()
