"""DESIGN.md §1: the solvers know nothing of each other; compare never imports a solver.

Parses every module's imports (ast), so a violation anywhere in a package fails
here even if that module is never executed by other tests.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FORBIDDEN = {"dem": {"mpm", "compare"}, "mpm": {"dem", "compare"}, "compare": {"dem", "mpm"},
             "cases": {"dem", "mpm", "compare"}}


def imported_top_packages(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module.split(".")[0])
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) == "import_module":
            if node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
                out.add(node.args[0].value.split(".")[0])
    return out


@pytest.mark.parametrize("pkg", sorted(FORBIDDEN))
def test_import_rules(pkg):
    bad = []
    for p in sorted((ROOT / pkg).rglob("*.py")):
        hit = imported_top_packages(p) & FORBIDDEN[pkg]
        if hit:
            bad.append(f"{p.relative_to(ROOT)} imports {sorted(hit)}")
    assert not bad, "import rule broken: " + "; ".join(bad)


def test_checker_catches_a_violation(tmp_path):
    f = tmp_path / "x.py"
    f.write_text("import numpy\nfrom mpm.solver import run\nimport importlib\nimportlib.import_module('compare.x')\n")
    assert imported_top_packages(f) >= {"mpm", "compare"}


def test_ti_init_called_in_exactly_one_place():
    calls = []
    for p in sorted((ROOT / "mpm").rglob("*.py")):
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.Call) and getattr(node.func, "attr", "") == "init" \
                    and getattr(node.func, "value", None) is not None and getattr(node.func.value, "id", "") == "ti":
                calls.append(str(p.relative_to(ROOT)))
    for pkg in ("dem", "compare", "cases"):
        for p in (ROOT / pkg).rglob("*.py"):
            assert "ti.init(" not in p.read_text(), f"{p} calls ti.init"
    # one place = one module (an arch switch there may hold two call sites)
    assert len(set(calls)) == 1, f"ti.init called in {sorted(set(calls)) or 'no module'}"
