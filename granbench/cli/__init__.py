"""``granbench``: the command line, the composition root (imports runner and compare; nothing imports it).

A solver entry point that cannot be loaded (granbench.cases.solvers.SolverRegistryError: a broken
or hostile plug-in) fails the import of the command line, which reads the registry for its
``--solver`` choices; ``main`` then says so in one error line and exits 2 instead of a traceback.
"""

import sys

from granbench.cases.solvers import SolverRegistryError

try:
    from .main import build_parser, main  # noqa: F401
except SolverRegistryError as _broken:
    _why = str(_broken)

    def main(argv=None) -> int:
        print(f"error: {_why}", file=sys.stderr)
        return 2
