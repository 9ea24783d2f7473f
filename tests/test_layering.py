"""The layering rules of ``docs/architecture.md`` ("Layers"), checked on the source.

1. ``formats`` (the on-disk contracts) imports no other rtiflow package and not prefect.
2. ``dome``, ``calib``, ``encode`` and ``publish`` import ``formats`` and no other rtiflow
   package, and never prefect.
3. Nothing imports ``flows`` (benchmarks included).

Imports are found in ``import`` and ``from ... import`` statements anywhere in a module (inside
functions too) and in string imports: ``importlib.import_module("encode.x")``,
``import_module(...)`` and ``__import__("encode")`` with a literal name.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONTRACTS = "formats"
LIBRARIES = ("dome", "calib", "encode", "publish")
PROJECT = (CONTRACTS, *LIBRARIES, "flows")
ORCHESTRATION = {"prefect", "prefect_dask"}
STRING_IMPORTERS = {"import_module", "__import__"}


def _string_import(node: ast.Call) -> str | None:
    """Return the module name of ``import_module("x")`` / ``__import__("x")``, else None."""
    func = node.func
    name = func.id if isinstance(func, ast.Name) else func.attr if isinstance(func, ast.Attribute) else None
    if name not in STRING_IMPORTERS or not node.args:
        return None
    first = node.args[0]
    if isinstance(first, ast.Constant) and isinstance(first.value, str):
        return first.value
    if isinstance(first, ast.JoinedStr) and first.values and isinstance(first.values[0], ast.Constant):
        return str(first.values[0].value)  # f"flows.commands.{name}": its literal head
    return None


def imported_top_levels(path: Path) -> set[str]:
    """Return the top-level module names that ``path`` imports (absolute and string imports)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
        elif isinstance(node, ast.Call):
            target = _string_import(node)
            if target:
                names.add(target.split(".")[0])
    return names


def python_files(package: str, root: Path = ROOT) -> list[Path]:
    return sorted((root / package).rglob("*.py"))


def allowed_for(package: str) -> set[str]:
    """The rtiflow packages ``package`` may import (itself included)."""
    if package == CONTRACTS:
        return {CONTRACTS}
    return {CONTRACTS, package}


def offenders(package: str, root: Path = ROOT) -> list[str]:
    forbidden = (set(PROJECT) | ORCHESTRATION) - allowed_for(package)
    found = []
    for path in python_files(package, root):
        bad = imported_top_levels(path) & forbidden
        if bad:
            found.append(f"{path.relative_to(root)} imports {sorted(bad)}")
    return found


@pytest.mark.parametrize("package", (CONTRACTS, *LIBRARIES))
def test_package_imports_only_the_layers_below_it(package):
    assert python_files(package), f"package {package} has no modules"
    found = offenders(package)
    assert not found, "layering rule broken:\n" + "\n".join(found)


def test_nothing_imports_flows():
    found = [
        str(path.relative_to(ROOT))
        for package in (CONTRACTS, *LIBRARIES, "benchmarks")
        for path in python_files(package)
        if "flows" in imported_top_levels(path)
    ]
    assert not found, "these modules import flows: " + ", ".join(found)


def test_checker_sees_every_kind_of_import(tmp_path):
    """The checker itself must notice offending imports (guards against a vacuous test)."""
    sample = tmp_path / "bad.py"
    sample.write_text(
        "import prefect\n"
        "from encode.bundle import read_bundle\n"
        "from . import x\n"
        "import importlib\n"
        "def later():\n"
        "    from calib import io\n"
        "    importlib.import_module('publish.site')\n"
        "    __import__('dome')\n"
        "    importlib.import_module(f'flows.commands.{x}')\n"
    )
    assert imported_top_levels(sample) == {"prefect", "encode", "importlib", "calib", "publish", "dome", "flows"}


def test_the_contracts_package_may_not_import_a_library(tmp_path):
    """In a tree of its own: formats importing a library offends, a library importing formats not."""
    (tmp_path / "formats").mkdir()
    (tmp_path / "formats" / "lp.py").write_text("from calib.errors import CalibrationError\n")
    (tmp_path / "encode").mkdir()
    (tmp_path / "encode" / "bundle.py").write_text("from formats.bundle import BundleInfo\n")
    assert offenders("formats", tmp_path) == ["formats/lp.py imports ['calib']"]
    assert offenders("encode", tmp_path) == []
