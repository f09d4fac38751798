"""``granbench``: the command line, the composition root (imports runner and compare; nothing imports it)."""

from .main import build_parser, main  # noqa: F401
