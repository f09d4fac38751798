"""dem/ imports cases only (DESIGN.md §1): never mpm/ or compare/."""

import ast
from pathlib import Path

DEM = Path(__file__).resolve().parents[2] / "dem"


def test_dem_never_imports_mpm_or_compare():
    bad = []
    files = sorted(DEM.glob("*.py"))
    assert len(files) >= 8
    for f in files:
        for node in ast.walk(ast.parse(f.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            bad += [f"{f.name}: {n}" for n in names if n.split(".")[0] in ("mpm", "compare")]
    assert not bad, bad
