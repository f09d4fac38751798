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

The column-naming rule is in :mod:`granbench.api`. The API may import every layer below it;
only the command line :mod:`granbench.cli` imports it.

One installed name
------------------
The solvers, the contract and the comparison live in the repository's top-level folders
(``cases/``, ``dem/``, ``mpm/``, ``compare/``, ``benchmarks/``) and are installed as
subpackages of this one (``granbench.cases`` …; setuptools' package-dir mapping in
pyproject.toml), so a user's ``compare.py`` or an unrelated ``cases`` package never meets
ours. In a checkout (editable install, or the repository on ``PYTHONPATH``) the folder
above this package is added to its ``__path__``, which is how ``granbench.cases`` finds
``<checkout>/cases``; an installed wheel holds them inside the package and needs nothing.
"""

from pathlib import Path as _Path

_checkout = _Path(__file__).resolve().parent.parent
if (_checkout / "pyproject.toml").is_file() and (_checkout / "cases" / "schema.py").is_file() \
        and str(_checkout) not in __path__:
    __path__.append(str(_checkout))

_API = ("ArgumentError", "Run", "RunError", "Snapshot", "load", "load_case", "run")


def __getattr__(name: str):
    """The API (:mod:`granbench.api`, which imports pandas) is loaded on first use, so that
    ``import granbench.cases.loader`` in a worker or the command line stays light (PEP 562)."""
    if name in _API:
        from . import api
        return getattr(api, name)
    if name == "__version__":
        from importlib import metadata
        try:
            return metadata.version("granbench")
        except metadata.PackageNotFoundError:  # a checkout used through PYTHONPATH only
            from .cases import __version__ as v
            return v
    raise AttributeError(f"module 'granbench' has no attribute {name!r}")


__all__ = [*_API, "__version__"]
