"""The adapter registry is the harness's one list of solvers, and the adapters its only path to a solver."""
import ast
import subprocess
import sys
from pathlib import Path

from comparisons.adapters import REGISTRY
from comparisons.adapters.base import Adapter
from comparisons.scene import SOLVER_TABLES, full_schema

ROOT = Path(__file__).resolve().parent.parent
HARNESS = ROOT / "comparisons"
SOLVER_PACKAGES = {a.code_package for a in REGISTRY.values()}


def _modules():
    return sorted(p for p in HARNESS.rglob("*.py"))


def _string_constants(node) -> set[str]:
    items = node.keys if isinstance(node, ast.Dict) else node.elts
    return {i.value for i in items if isinstance(i, ast.Constant) and isinstance(i.value, str)}


def test_no_harness_module_lists_the_solvers_but_the_registry():
    """A literal tuple, list, set or dict naming two or more solvers is a second list of solvers; only the
    registry's module may hold one (it holds the adapters themselves, not their names)."""
    names = set(REGISTRY)
    found = []
    for path in _modules():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.Tuple, ast.List, ast.Set, ast.Dict)) and len(_string_constants(node) & names) >= 2:
                found.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert found == []


def test_only_the_adapters_import_a_solver_package():
    """sph, swe and openfoam_cases are imported by comparisons/adapters/ alone (type-checking imports too)."""
    found = []
    for path in _modules():
        if path.parent.name == "adapters":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            module = node.module if isinstance(node, ast.ImportFrom) else None
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else [module or ""]
            if any(n.split(".")[0] in SOLVER_PACKAGES for n in names):
                found.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert found == []


def test_every_adapter_is_complete_and_its_settings_are_its_scene_table():
    for name, adapter in REGISTRY.items():
        assert isinstance(adapter, Adapter) and adapter.name == name
        for attr in ("label", "colour", "settings_class", "code_package", "resolution_key"):
            assert getattr(adapter, attr), (name, attr)
        assert SOLVER_TABLES[name] is adapter.settings_class
        assert adapter.resolution_key.split(".")[1] in full_schema()[name]
        assert (ROOT / adapter.code_package / "__init__.py").exists()


def test_commands_that_run_no_solver_import_no_numerical_library():
    """`dambreak keys` and `--help` load neither numba nor pandas, scipy, matplotlib, dask or foamlib (those take
    seconds together); the import set, not a timing, is what this asserts."""
    code = ("import sys; from comparisons import cli; heavy = {'numba', 'pandas', 'scipy', 'matplotlib', "
            "'dask', 'distributed', 'foamlib'}; print(sorted(heavy & {m.split('.')[0] for m in sys.modules}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]"
