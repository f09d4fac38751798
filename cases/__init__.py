"""granbench's shared contract: case schema and loader, derived formulas,
the result file format, the runner and the CLI."""

from .loader import CaseError, library_names, load_case  # noqa: F401
from .schema import Case  # noqa: F401

__version__ = "0.1.0"
