"""Make sure ``cases`` and ``compare`` are the project's own packages, whatever the working folder.

The project's top-level packages have common names (``cases``, ``compare``, ``dem``, ``mpm``).
A script run from a folder that holds a ``compare.py`` has that folder first on ``sys.path``
(``''`` for ``python -c``, the script's folder for ``python script.py``), ahead of the
installed project, so a plain ``import compare`` there gets the user's file and the project's
``from compare import metrics`` fails ("'compare' is not a package"). The editable install
does not help: its finder is consulted after the path-based one.

What :func:`ensure_project_packages` does, before ``granbench`` imports anything of the project:

1. **Clash check first, nothing changed on failure.** For each package granbench imports in
   this process (:data:`IN_PROCESS`: ``cases``, ``compare``), a module of that name already in
   ``sys.modules`` must be the project's (its ``__file__`` is ``<root>/<name>/__init__.py``,
   ``<root>`` the folder holding this ``granbench`` package). If it is another one (the user's
   ``compare.py`` imported before granbench, or another checkout's), :class:`ShadowError` (an
   ImportError) names the module, its file and the project's folder, before anything is
   imported: one process can hold one module per name, and swapping modules under the user's
   feet (or under the project's own function-level imports) would break one of the two
   silently. The user's module stays as it was.
2. **Import ours from the project root.** Otherwise each package is imported through the
   ordinary import machinery (``importlib.import_module``: its module lock, its bookkeeping)
   with, for the duration of that one import, a finder at the front of ``sys.meta_path`` that
   answers for that one top-level name only and looks for it in ``<root>`` only
   (``PathFinder.find_spec(name, [<root>])``); the finder is removed again right after, and
   ``sys.path`` is never touched, so no other module (numpy, the user's own) resolves
   differently. Once the top-level package is in ``sys.modules`` its submodules are found
   through its ``__path__`` (``<root>/compare``), never through ``sys.path``, so later imports
   (``compare.report_bodies`` inside :meth:`granbench.Run.metrics`) are ours too.
3. **Say what the user loses.** If a module of that name that is not the project's would have
   been found on ``sys.path`` (the user's ``compare.py`` beside their script), a
   :class:`ShadowWarning` says that ``import compare`` in this process now gives granbench's
   package and names the user's file: rename it to use both.

``dem``, ``mpm`` and ``benchmarks`` are never imported by granbench in this process: a run
executes in a worker process (``python -m cases.runner.worker``) started with the project
root as its working folder and first on its path, so a user's ``dem.py`` neither breaks a run
nor clashes with granbench. The console script ``granbench`` (``cases.cli:main``) is not
affected either way: its ``sys.path[0]`` is the script's own folder (``.venv/bin``), not the
working folder. What this cannot fix: a user's ``granbench.py`` shadows this package itself.
"""

from __future__ import annotations

import importlib
import importlib.machinery
import sys
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
"""The folder holding the project's top-level packages (the repository, or site-packages)."""

IN_PROCESS = ("cases", "compare")
"""The project packages granbench imports in this process (dependencies first)."""


class ShadowError(ImportError):
    """A module of one of the project's package names, not the project's, is already imported."""


class ShadowWarning(UserWarning):
    """A same-named module of the user's can no longer be imported under its name in this process."""


def _file_of(module) -> Path | None:
    f = getattr(module, "__file__", None)
    return Path(f).resolve() if f else None


def _where(module) -> str:
    f = _file_of(module)
    if f is not None:
        return str(f)
    path = list(getattr(module, "__path__", []) or [])
    return f"a namespace package over {', '.join(map(str, path))}" if path else "a module without a file"


def is_ours(module, name: str) -> bool:
    """Whether ``module`` is the project's package ``name`` (its file is ``ROOT/name/__init__.py``)."""
    return _file_of(module) == (ROOT / name / "__init__.py").resolve()


def _clash_message(name: str, module) -> str:
    return (f"granbench: the module {name!r} already imported in this process is {_where(module)}, not "
            f"granbench's package {ROOT / name}. granbench needs its own {name!r}, and one Python process "
            f"can hold only one module of that name. Rename your {name!r} module (or run from a folder "
            f"without it); importing granbench first is no way out either: `import {name}` would then "
            "give granbench's package.")


class _RootFinder:
    """A meta-path finder for one top-level name, found in ROOT only (step 2 of the docstring)."""

    def __init__(self, name: str):
        self.name = name

    def find_spec(self, name, path=None, target=None):
        if name != self.name or name not in IN_PROCESS:
            return None
        return importlib.machinery.PathFinder.find_spec(name, [str(ROOT)])


def _import_from_root(name: str):
    """Import the top-level package ``name`` from ROOT, whatever sys.path says."""
    finder = _RootFinder(name)
    sys.meta_path.insert(0, finder)
    try:
        return importlib.import_module(name)
    finally:
        for i, f in enumerate(sys.meta_path):
            if f is finder:
                del sys.meta_path[i]
                break


def _shadow_file(name: str) -> str | None:
    """The file of a regular module or package ``name`` that sys.path would give and that is not
    the project's (a data folder without ``__init__.py`` does not count), else None."""
    try:
        spec = importlib.machinery.PathFinder.find_spec(name)
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.has_location or not spec.origin:
        return None
    origin = Path(spec.origin).resolve()
    return None if origin == (ROOT / name / "__init__.py").resolve() else str(origin)


def ensure_project_packages() -> None:
    """Steps 1–3 of the module docstring; raises :class:`ShadowError` on a clash."""
    for name in IN_PROCESS:
        m = sys.modules.get(name)
        if m is not None and not is_ours(m, name):
            raise ShadowError(_clash_message(name, m), name=name, path=str(_file_of(m) or ""))
    for name in IN_PROCESS:
        if name in sys.modules:
            continue
        shadow = _shadow_file(name)
        m = _import_from_root(name)
        if not is_ours(m, name):   # an import hook ahead of the path finder served another one
            raise ShadowError(_clash_message(name, m), name=name, path=str(_file_of(m) or ""))
        if shadow:
            warnings.warn(f"granbench: your {shadow} is shadowed: in this process `import {name}` now gives "
                          f"granbench's package {ROOT / name}. Rename your module to use both.",
                          ShadowWarning, stacklevel=3)
