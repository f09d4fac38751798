"""Display names and curve colours of solvers, one vocabulary for every table, legend and title of a report.

``dem`` → "DEM", ``mpm`` → "MPM"; ``external:NAME`` (an imported result of another code or an
experiment, ``granbench import``) → "NAME (imported)"; ``mpm:VARIANT`` / ``dem:VARIANT`` (the run
of another variant of the case file, ``granbench report --mpm-variant / --dem-variant``) →
"MPM (VARIANT)" / "DEM (VARIANT)". Both :mod:`compare.report` and :mod:`compare.paper_figures`
(which never imports the report) name solvers through :data:`NAMES`, so that a figure's legend
and the report's tables say the same words, and draw a solver in the same colour (:data:`COLORS`).
"""

from __future__ import annotations

EXTERNAL_PREFIX = "external:"     # an imported result of another code or an experiment (cases/external.py)
OWN_SOLVERS = ("dem", "mpm")


class _SolverNames(dict):
    """``NAMES[solver]`` → its display name (see the module docstring); ``NAMES.get`` would skip
    the rule for keys not stored, so call it by index."""

    def __missing__(self, key):
        key = str(key)
        if key.startswith(EXTERNAL_PREFIX):
            return f"{key[len(EXTERNAL_PREFIX):]} (imported)"
        for own in OWN_SOLVERS:
            if key.startswith(own + ":"):
                return f"{own.upper()} ({key[len(own) + 1:]})"
        return key

    def get(self, key, default=None):   # the rule holds for .get too
        return self[key]


NAMES = _SolverNames({"dem": "DEM", "mpm": "MPM"})


_EXTRA_COLORS = ("tab:green", "tab:purple", "tab:brown", "tab:olive", "tab:gray")   # imported results
# runs of another variant of the case file (report --dem-variant / --mpm-variant): their own palettes,
# near their solver's colour, so that they never take an import's colour or each other's
_VARIANT_COLORS = {"dem": ("tab:cyan", "teal", "slateblue"), "mpm": ("tab:orange", "tab:pink", "goldenrod")}


class _SolverColors(dict):
    """Curve colour of a solver: DEM blue, MPM red, others a fixed colour from their name (the same
    imported code gets the same colour in every report)."""

    def __missing__(self, key):
        import zlib
        key = str(key)
        own, sep, _ = key.partition(":")
        pal = _VARIANT_COLORS.get(own, _EXTRA_COLORS) if sep else _EXTRA_COLORS
        return pal[zlib.crc32(key.encode()) % len(pal)]


COLORS = _SolverColors({"dem": "tab:blue", "mpm": "tab:red"})
