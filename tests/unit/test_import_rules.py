"""DESIGN.md §1: who may import whom, checked on fully qualified module names.

Everything installs under one name (issue 25): the repository's folders are subpackages of
``granbench`` (pyproject's package-dir mapping), so ``cases/loader.py`` is
``granbench.cases.loader`` and ``granbench/cli/main.py`` is ``granbench.cli.main``.

Layers, bottom to top (what each may import of the project; anything outside it is free):

    contract      granbench.cases (cases/*.py)          the contract only
    runner        granbench.cases.runner (cases/runner/) the contract and the runner
    dem, mpm      the solvers                           the contract (never each other, compare,
                                                        the runner, the api or the cli)
    compare       metrics, reports                      the contract (never a solver, the runner,
                                                        the api or the cli: compare never starts a run)
    benchmarks    performance workloads                 dem, mpm and the contract
    api           granbench (granbench/*.py)            everything below (not the cli)
    cli           granbench.cli (granbench/cli/)        everything (the composition root)

Every arrow points down: nothing imports the command line (except the command modules that
:data:`CLI_USERS` names for ``granbench.api_commands``, the Python API's twins of the commands, which
the command line in turn never imports), and only the command line imports the API. The old bare names (``import compare``, ``from cases.loader import …``) are violations
anywhere: they no longer name our modules. Every module's imports are parsed (ast), so a
violation anywhere fails here even if that module is never executed by other tests. Relative
imports are resolved (``from ..loader import x`` in cases/runner/ is granbench.cases.loader).
Dynamic imports count too: ``importlib.import_module("m")``, ``__import__("m")``,
``importlib.util.find_spec("m")`` with a literal, or with a name, subscript, ``.get()`` or loop
variable over a module-level table (dict, list, tuple, set) of string literals: every string in
the table that names a project module counts as imported. A dynamic import whose name is
computed at run time is a violation unless :data:`RUN_TIME_IMPORTS` allows it, with its reason.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# repository folder → the package it installs as
FOLDERS = {"cases": "granbench.cases", "dem": "granbench.dem", "mpm": "granbench.mpm",
           "compare": "granbench.compare", "benchmarks": "granbench.benchmarks", "granbench": "granbench"}
OLD_NAMES = ("cases", "dem", "mpm", "compare", "benchmarks")   # bare names that are not ours any more
LAYERS = ("contract", "runner", "dem", "mpm", "compare", "benchmarks", "api", "cli")

ALLOWED = {
    "contract": {"contract"},
    "runner": {"contract", "runner"},
    "dem": {"contract", "dem"},
    "mpm": {"contract", "mpm"},
    "compare": {"contract", "compare"},
    "benchmarks": {"contract", "dem", "mpm", "benchmarks"},
    "api": {"contract", "runner", "dem", "mpm", "compare", "benchmarks", "api"},
    "cli": set(LAYERS),
}
# one module of the api floor may import the command line's command modules, and why (issue 30 item 8):
# granbench.sweep / report / export / show_case call the command's own main (its checks and messages
# once, not copied into the API); the command line never imports this module (checked below: no cycle)
CLI_USERS = {"granbench.api_commands": ("granbench.cli.export", "granbench.cli.main", "granbench.cli.options",
                                        "granbench.cli.report", "granbench.cli.sweep")}
# the order of the floors: an allowed import never points up
FLOOR = {"contract": 0, "runner": 1, "dem": 2, "mpm": 2, "compare": 2, "benchmarks": 3, "api": 4, "cli": 5}

# module → how many dynamic imports of a run-time name it may hold, and why
RUN_TIME_IMPORTS = {
    # By design: the worker process imports the solver module that the solver registry
    # (granbench.cases.runner.solvers: entry points "granbench.solvers", or the
    # $GRANBENCH_SOLVER_MODULE_* test seam) names at run time; that is how the runner runs dem/mpm
    # without importing them.
    "granbench.cases.runner.worker": (1, "the solver module named by the solver registry (granbench.cases.runner.solvers)"),
    # Every process reads the solver descriptors (name, numerics block, capability check, estimates):
    # the descriptor module each solver package registers (entry points "granbench.solvers").
    "granbench.cases.solvers": (1, "the descriptor modules named by the entry points (granbench.solvers)"),
}

DYNAMIC = {"import_module", "__import__", "find_spec"}


# ------------------------------------------------------------------ the checker
def module_name(path: Path, root: Path = ROOT) -> str:
    """The installed name of a file of the tree: ``cases/runner/pool.py`` → ``granbench.cases.runner.pool``."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(FOLDERS[parts[0]].split(".") + parts[1:])


def module_path(name: str, root: Path = ROOT) -> Path | None:
    """The file (module or package ``__init__``) behind an installed name, None if none."""
    parts = name.split(".")
    if parts[0] != "granbench":
        return None
    folder = "granbench"
    if len(parts) > 1 and parts[1] in OLD_NAMES:
        folder, parts = parts[1], parts[2:]
    else:
        parts = parts[1:]
    base = root.joinpath(folder, *parts)
    for p in (base.with_suffix(".py"), base / "__init__.py"):
        if p.is_file():
            return p
    return None


def module_exists(name: str, root: Path = ROOT) -> bool:
    return module_path(name, root) is not None


def names_project_module(s: str) -> bool:
    return bool(s) and all(p.isidentifier() for p in s.split(".")) \
        and s.split(".")[0] in ("granbench",) + OLD_NAMES


def layer(name: str) -> str | None:
    """The layer of a fully qualified module name; "old" for a bare old name; None: not the project's."""
    parts = name.split(".")
    if parts[0] in OLD_NAMES:
        return "old"
    if parts[0] != "granbench":
        return None
    sub = parts[1] if len(parts) > 1 else ""
    if sub == "cases":
        return "runner" if len(parts) > 2 and parts[2] == "runner" else "contract"
    if sub in ("dem", "mpm", "compare", "benchmarks", "cli"):
        return sub
    return "api"


def _resolve_from(node: ast.ImportFrom, mod: str, is_pkg: bool, root: Path) -> list[str]:
    """Fully qualified names a ``from … import …`` statement imports."""
    if node.level:
        pkg = mod.split(".") if is_pkg else mod.split(".")[:-1]
        if node.level - 1 > len(pkg) - 1:
            raise ValueError(f"{mod}: relative import beyond the top-level package (line {node.lineno})")
        pkg = pkg[:len(pkg) - (node.level - 1)]
        base = ".".join(pkg + ([node.module] if node.module else []))
    else:
        base = node.module or ""
    out = []
    for a in node.names:
        sub = f"{base}.{a.name}"
        out.append(sub if a.name != "*" and module_exists(sub, root) else base)
    return out


def _tables(tree: ast.Module) -> dict[str, list[str]]:
    """Module-level names bound to a dict/list/tuple/set holding string literals → those strings."""
    out = {}
    for node in tree.body:
        targets, value = [], None
        if isinstance(node, ast.Assign):
            targets, value = node.targets, node.value
        elif isinstance(node, ast.AnnAssign) and node.value is not None:
            targets, value = [node.target], node.value
        if isinstance(value, (ast.Dict, ast.List, ast.Tuple, ast.Set)):
            strings = [n.value for n in ast.walk(value) if isinstance(n, ast.Constant) and isinstance(n.value, str)]
            for t in targets:
                if isinstance(t, ast.Name):
                    out[t.id] = strings
    return out


def _table_of(expr, tables: dict, loop_vars: dict) -> str | None:
    """The table an expression reads: TABLE, TABLE[k], TABLE.get(k), or a loop variable over TABLE."""
    if isinstance(expr, ast.Name):
        return expr.id if expr.id in tables else loop_vars.get(expr.id)
    if isinstance(expr, ast.Subscript):
        return _table_of(expr.value, tables, {})
    if isinstance(expr, ast.Call) and isinstance(expr.func, ast.Attribute) and expr.func.attr == "get":
        return _table_of(expr.func.value, tables, {})
    return None


def _loop_vars(tree: ast.Module, tables: dict) -> dict[str, str]:
    """Names bound by ``for x in TABLE`` (or TABLE.values()/keys()/items(), comprehensions too) → TABLE."""
    out = {}
    for node in ast.walk(tree):
        if isinstance(node, (ast.For, ast.comprehension)):
            it = node.iter
            if isinstance(it, ast.Call) and isinstance(it.func, ast.Attribute) \
                    and it.func.attr in ("values", "keys", "items"):
                it = it.func.value
            if isinstance(it, ast.Name) and it.id in tables:
                for n in ast.walk(node.target):
                    if isinstance(n, ast.Name):
                        out[n.id] = it.id
    return out


def imports_of(path: Path, root: Path = ROOT) -> tuple[set[str], list[str]]:
    """(fully qualified modules the file imports, statically or dynamically;
    descriptions of its dynamic imports of a name computed at run time)."""
    mod, is_pkg = module_name(path, root), path.name == "__init__.py"
    tree = ast.parse(path.read_text(), filename=str(path))
    tables = _tables(tree)
    loop_vars = _loop_vars(tree, tables)
    found, run_time = set(), []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            found |= set(_resolve_from(node, mod, is_pkg, root))
        elif isinstance(node, ast.Call):
            fn = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", "")
            if fn not in DYNAMIC or not node.args:
                continue
            arg = node.args[0]
            if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                name = arg.value
                if name.startswith("."):  # relative to this module's package (package=__package__)
                    rest = name.lstrip(".")
                    pkg = mod.split(".") if is_pkg else mod.split(".")[:-1]
                    pkg = pkg[:len(pkg) - (len(name) - len(rest) - 1)]
                    name = ".".join(pkg + ([rest] if rest else []))
                found.add(name)
            elif (table := _table_of(arg, tables, loop_vars)) is not None:
                found |= {s for s in tables[table] if names_project_module(s)}
            else:
                run_time.append(f"{mod} line {node.lineno}: {fn}({ast.unparse(arg)}) imports a name computed "
                                f"at run time")
    return found, run_time


def violations(root: Path = ROOT) -> list[str]:
    """Every broken rule in the project tree at ``root``."""
    bad = []
    for top in FOLDERS:
        for path in sorted((root / top).rglob("*.py")):
            mod = module_name(path, root)
            own = layer(mod)
            found, run_time = imports_of(path, root)
            for name in sorted(found):
                other = layer(name)
                if own == "cli" and name in CLI_USERS:
                    bad.append(f"{mod} ({path.relative_to(root)}) imports {name}: it imports the command line "
                               "(CLI_USERS), so the command line must not import it")
                    continue
                if other is None or other in ALLOWED[own] or name in CLI_USERS.get(mod, ()):
                    continue
                if other == "old":
                    why = f"the bare name {name.split('.')[0]!r} is not ours (import granbench.{name})"
                elif other == "cli":
                    why = "nothing imports the command line"
                else:
                    why = f"{own} may import only {', '.join(sorted(ALLOWED[own]))}"
                bad.append(f"{mod} ({path.relative_to(root)}) imports {name}: {why}")
            allowed_n = RUN_TIME_IMPORTS.get(mod, (0, ""))[0] if root == ROOT else 0
            if len(run_time) > allowed_n:
                bad.extend(run_time)
    return bad


# ------------------------------------------------------------------ the real tree
@pytest.mark.parametrize("folder", list(FOLDERS))
def test_layers(folder):
    bad = [v for v in violations() if f" ({folder}/" in v]
    assert not bad, "import rule broken:\n  " + "\n  ".join(bad)


def test_no_allowed_arrow_points_up():
    """The rules themselves: every allowed import is to the same floor or one below."""
    for own, allowed in ALLOWED.items():
        for other in allowed:
            assert FLOOR[other] < FLOOR[own] or other == own, f"{own} may import {other}, a floor above"


def test_the_allow_list_is_used():
    """An allow-list entry that no longer matches anything goes (it would hide a future violation)."""
    for mod, (n, _) in RUN_TIME_IMPORTS.items():
        path = module_path(mod)
        assert path is not None and path.is_file(), f"RUN_TIME_IMPORTS names {mod}, which does not exist"
        assert len(imports_of(path)[1]) == n, f"{mod} no longer has {n} run-time import(s): update RUN_TIME_IMPORTS"


def test_the_console_script_is_the_cli():
    text = (ROOT / "pyproject.toml").read_text()
    assert 'granbench = "granbench.cli:main"' in text


# ------------------------------------------------------------------ planted violations
def _tree(tmp_path, files: dict) -> Path:
    base = {"cases/__init__.py": "", "cases/loader.py": "", "cases/results.py": "",
            "cases/runner/__init__.py": "", "cases/runner/targets.py": "from ..loader import x\n",
            "granbench/__init__.py": "", "granbench/api.py": "from granbench.cases.runner import targets\n",
            "granbench/cli/__init__.py": "",
            "granbench/cli/main.py": "from granbench.cases.runner import targets\nimport granbench.compare.metrics\n"
                                     "from .. import api\n",
            "dem/__init__.py": "", "dem/solver.py": "from granbench.cases.loader import load_case\n",
            "mpm/__init__.py": "", "mpm/solver.py": "from ..cases import results\n",
            "compare/__init__.py": "", "compare/metrics.py": "",
            "benchmarks/__init__.py": "", "benchmarks/dem_bed.py": "from granbench.dem import solver\n"}
    for rel, text in {**base, **files}.items():
        p = tmp_path / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return tmp_path


def test_a_clean_tree_passes(tmp_path):
    assert violations(_tree(tmp_path, {})) == []


def test_installed_names_of_the_folders(tmp_path):
    root = _tree(tmp_path, {})
    assert module_name(root / "cases/runner/targets.py", root) == "granbench.cases.runner.targets"
    assert module_name(root / "cases/__init__.py", root) == "granbench.cases"
    assert module_name(root / "granbench/cli/main.py", root) == "granbench.cli.main"
    assert module_name(root / "granbench/__init__.py", root) == "granbench"
    assert module_path("granbench.mpm.solver", root) == root / "mpm/solver.py"
    assert module_path("granbench.cli", root) == root / "granbench/cli/__init__.py"
    assert module_path("granbench.cases.nothing", root) is None
    # a solver's relative import of the contract resolves through granbench
    assert imports_of(root / "mpm/solver.py", root)[0] == {"granbench.cases.results"}


def test_bare_old_names_are_violations(tmp_path):
    root = _tree(tmp_path, {"dem/solver.py": "from cases.loader import load_case\n",
                            "granbench/cli/main.py": "import compare\n",
                            "compare/metrics.py": "import importlib\nimportlib.import_module('mpm.solver')\n"})
    bad = violations(root)
    assert len(bad) == 3, bad
    assert any(v.startswith("granbench.dem.solver ") and "imports cases.loader" in v
               and "the bare name 'cases' is not ours" in v for v in bad)
    assert any(v.startswith("granbench.cli.main ") and "imports compare:" in v for v in bad)
    assert any(v.startswith("granbench.compare.metrics ") and "imports mpm.solver" in v for v in bad)


def test_relative_import_from_the_contract_into_the_runner(tmp_path):
    root = _tree(tmp_path, {"cases/loader.py": "from .runner import targets\n"})
    [v] = violations(root)
    assert v.startswith("granbench.cases.loader ") and "imports granbench.cases.runner.targets" in v


def test_nothing_imports_the_command_line(tmp_path):
    root = _tree(tmp_path, {"granbench/api.py": "from .cli import main\n",
                            "cases/runner/targets.py": "import granbench.cli.main\n"})
    bad = violations(root)
    assert len(bad) == 2, bad
    assert all("imports granbench.cli.main" in v and "nothing imports the command line" in v for v in bad)


def test_nothing_below_imports_the_api(tmp_path):
    root = _tree(tmp_path, {"compare/metrics.py": "import granbench.api\n",
                            "cases/results.py": "from .. import api\n",
                            "dem/solver.py": "import granbench\n"})
    bad = violations(root)
    assert len(bad) == 3, bad
    assert any(v.startswith("granbench.compare.metrics ") and "imports granbench.api" in v for v in bad)
    assert any(v.startswith("granbench.cases.results ") and "imports granbench.api" in v for v in bad)
    assert any(v.startswith("granbench.dem.solver ") and "imports granbench:" in v for v in bad)


def test_dynamic_import_via_a_literal(tmp_path):
    root = _tree(tmp_path, {"dem/solver.py": "import importlib\nm = importlib.import_module('granbench.mpm.solver')\n",
                            "compare/metrics.py": "s = __import__('granbench.dem')\n",
                            "mpm/solver.py": "import importlib.util\nimportlib.util.find_spec('granbench.compare.metrics')\n"})
    bad = violations(root)
    assert len(bad) == 3
    assert any(v.startswith("granbench.dem.solver ") and "imports granbench.mpm.solver" in v for v in bad)
    assert any(v.startswith("granbench.compare.metrics ") and "imports granbench.dem:" in v for v in bad)
    assert any(v.startswith("granbench.mpm.solver ") and "imports granbench.compare.metrics" in v for v in bad)


def test_dynamic_import_via_a_table(tmp_path):
    root = _tree(tmp_path, {
        "cases/results.py": "import importlib\nMODS = {'report': 'granbench.compare.metrics', 'x': 'json'}\n"
                            "def f(k):\n    return importlib.import_module(MODS[k])\n",
        "granbench/cli/main.py": "from importlib import import_module\nBENCH = ('granbench.benchmarks.dem_bed',)\n"
                                 "for m in BENCH:\n    import_module(m)\n",
        "compare/metrics.py": "import importlib\nRUNNERS = ['granbench.cases.runner.pool']\n"
                              "def g():\n    return [importlib.import_module(n) for n in RUNNERS]\n"})
    bad = violations(root)
    assert len(bad) == 2, bad     # the cli may import benchmarks
    assert any(v.startswith("granbench.cases.results ") and "imports granbench.compare.metrics" in v for v in bad)
    assert any(v.startswith("granbench.compare.metrics ") and "imports granbench.cases.runner.pool" in v for v in bad)


def test_compare_importing_the_runner(tmp_path):
    root = _tree(tmp_path, {"compare/metrics.py": "from granbench.cases.runner import targets\n",
                            "compare/report.py": "def f():\n    from ..cases.runner.targets import Target\n"})
    bad = violations(root)
    assert len(bad) == 2 and all("imports granbench.cases.runner.targets" in v for v in bad), bad


def test_a_run_time_named_import_is_reported(tmp_path):
    root = _tree(tmp_path, {"cases/runner/targets.py": "import importlib, os\n"
                                                       "importlib.import_module(os.environ['M'])\n"})
    [v] = violations(root)
    assert "granbench.cases.runner.targets line 2" in v and "computed at run time" in v


def test_resolution_of_relative_imports(tmp_path):
    root = _tree(tmp_path, {"cases/runner/pool.py": "from . import targets\nfrom .. import loader\n"
                                                    "from ..results import X\nfrom . import nothing_here\n"})
    found, _ = imports_of(root / "cases/runner/pool.py", root)
    assert {"granbench.cases.runner.targets", "granbench.cases.loader", "granbench.cases.results",
            "granbench.cases.runner"} <= found
    found, _ = imports_of(root / "cases/runner/__init__.py", root)
    assert found == set()
    (root / "cases/runner/__init__.py").write_text("from .targets import T\nfrom ..loader import L\n")
    assert imports_of(root / "cases/runner/__init__.py", root)[0] == {"granbench.cases.runner.targets",
                                                                      "granbench.cases.loader"}


# ------------------------------------------------------------------ Taichi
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
