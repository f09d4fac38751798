"""granbench's Python API: what the command line does, from Python (reference: docs/API.md).

::

    import granbench

    granbench.list_cases()                       # DataFrame: name, description, family, variants
    v = granbench.show_case("chute_40:small", {"geometry.inclination_deg": 35})
    v.case, v.derived                            # the validated Case; derived quantities (value, unit)

    path = granbench.run("bounce", "dem", {"run.end_time_s": 0.05})   # cached like granbench run
    r = path.load()                              # or granbench.load(path): a Run
    r.timeseries                                 # DataFrame indexed by time_s (s); units in .attrs["units"]
    r.snapshots                                  # long DataFrame: a row per grain per snapshot time
    r.metrics()                                  # metric / value / unit / note (why a value is not given)

    granbench.sweep("chute_40:small", {"geometry.inclination_deg": [35, 40]}, solver="dem")
    granbench.import_result("yade.csv", "yade"); granbench.export(path, csv="dem.csv")
    granbench.report(["chute_40:small"], out="reports/mine"); granbench.score(path)

Columns follow one naming rule (:mod:`granbench.api_frames`); errors are the classes of
:mod:`granbench.errors` (one base, :class:`granbench.errors.GranbenchError`), never SystemExit;
``quiet=True`` (the default of every call that runs something) prints nothing. The API may import
every layer below it; only the command line :mod:`granbench.cli` imports it.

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

_API = ("ResultPath", "Run", "load", "load_case", "results_folder", "run")
_COMMANDS = ("export", "import_result", "list_cases", "metrics", "report", "schema", "score", "show_case", "sweep")
_ERRORS = ("ArgumentError", "BaselineError", "CaseError", "CommandError", "ExportError", "GranbenchError",
           "ImportFileError", "IncompleteResultError", "OutputError", "ReportError", "ResultError", "RunError",
           "SolverRefused", "SweepError")


def __getattr__(name: str):
    """The API (:mod:`granbench.api`, which imports pandas) is loaded on first use, so that
    ``import granbench.cases.loader`` in a worker or the command line stays light (PEP 562)."""
    if name in _API:
        from . import api
        return getattr(api, name)
    if name in _COMMANDS:
        from . import api_commands
        return getattr(api_commands, name)
    if name in _ERRORS:
        from . import errors
        return getattr(errors, name)
    if name == "__version__":
        from importlib import metadata
        try:
            return metadata.version("granbench")
        except metadata.PackageNotFoundError:  # a checkout used through PYTHONPATH only
            from .cases import __version__ as v
            return v
    raise AttributeError(f"module 'granbench' has no attribute {name!r}")


__all__ = [*_API, *_COMMANDS, *_ERRORS, "__version__"]
