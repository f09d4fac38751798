"""granbench's Python API: read result files as pandas frames, run cases, load cases.

::

    import granbench

    r = granbench.load("results/chute_40__small/dem-<key>.h5")
    r.case                  # the validated Case (cases.schema.Case)
    r.meta                  # root attributes: solver, solver_version, dt_s, steps, completed, …
    r.timeseries            # DataFrame indexed by time_s, scalar float64 columns (retaining_Fx_N, …)
    r.timeseries.attrs["units"]
    r.snapshots             # [(time_s, {field: array})]; r.snapshot(0.5) the nearest one
    r.metrics()             # DataFrame metric / value (float64) / unit; r.info the text entries

    path = granbench.run("chute_40:small", "dem", overrides=["run.end_time_s=0.5"])
    case = granbench.load_case("chute_40:small", ["geometry.inclination_deg=35"])

The column-naming rule is in :mod:`granbench.api`. Nothing in the project imports this
package (it may import every layer, like the command line ``cases.cli``).

Immune to a user's ``compare.py``
---------------------------------
The project's packages are called ``cases``, ``compare``, ``dem``, ``mpm``. Before anything
else, this module calls :func:`granbench._isolation.ensure_project_packages`, which imports
the project's ``cases`` and ``compare`` from the folder beside this package, whatever is first
on ``sys.path`` (a ``compare.py`` or ``cases.py`` in the working folder no longer breaks
``import granbench``), and raises :class:`ShadowError` (an ImportError naming the module and
its file) if a same-named module that is not the project's was imported before granbench:
one process can hold one module per name. If the user's same-named module exists but was
not imported yet, a :class:`ShadowWarning` says that ``import compare`` in this process now
gives granbench's package. The full reasoning is in :mod:`granbench._isolation`.
"""

from ._isolation import ShadowError, ShadowWarning, ensure_project_packages

ensure_project_packages()

from .api import ArgumentError, Run, RunError, Snapshot, load, load_case, run  # noqa: E402


def _version() -> str:
    from importlib import metadata
    try:
        return metadata.version("granbench")
    except metadata.PackageNotFoundError:  # a checkout used through PYTHONPATH only
        from cases import __version__ as v
        return v


__version__ = _version()

__all__ = ["ArgumentError", "Run", "RunError", "ShadowError", "ShadowWarning", "Snapshot", "__version__", "load", "load_case",
           "run"]
