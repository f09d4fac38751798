"""Shared fixtures. Tests run from the repository root or anywhere (paths are absolute)."""

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


@pytest.fixture
def case_text():
    """The text of the library's chute_40.toml (to copy and break)."""
    return (ROOT / "cases" / "library" / "chute_40.toml").read_text()


@pytest.fixture
def write_case(tmp_path):
    """Write TOML text to a temp file and return its path."""
    def _write(text, name="case.toml"):
        p = tmp_path / name
        p.write_text(text)
        return p
    return _write


@pytest.fixture(autouse=True)
def _isolated_results(tmp_path, monkeypatch):
    """No test writes into the repository's results/ folder."""
    monkeypatch.setenv("GRANBENCH_RESULTS", str(tmp_path / "results"))
    yield
