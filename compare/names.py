"""Display names of solvers, one vocabulary for every table, legend and title of a report.

``dem`` → "DEM", ``mpm`` → "MPM"; ``external:NAME`` (an imported result of another code or an
experiment, ``granbench import``) → "NAME (imported)"; ``mpm:VARIANT`` / ``dem:VARIANT`` (the run
of another variant of the case file, ``granbench report --mpm-variant / --dem-variant``) →
"MPM (VARIANT)" / "DEM (VARIANT)". Both :mod:`compare.report` and :mod:`compare.paper_figures`
(which never imports the report) name solvers through :data:`NAMES`, so that a figure's legend
and the report's tables say the same words.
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
