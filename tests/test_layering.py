"""The layering rules of DESIGN §1, checked on the source.

1. dome, calib, encode and publish never import each other, and never import prefect.
2. Nothing imports flows.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LIBRARIES = ("dome", "calib", "encode", "publish")
FORBIDDEN_FOR_LIBRARIES = {"prefect", "prefect_dask", "flows", *LIBRARIES}


def imported_top_levels(path: Path) -> set[str]:
    """Return the top-level module names that ``path`` imports (absolute imports only)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def python_files(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


@pytest.mark.parametrize("package", LIBRARIES)
def test_library_imports_no_sibling_and_no_prefect(package):
    files = python_files(package)
    assert files, f"package {package} has no modules"
    offenders = []
    for path in files:
        bad = imported_top_levels(path) & (FORBIDDEN_FOR_LIBRARIES - {package})
        if bad:
            offenders.append(f"{path.relative_to(ROOT)} imports {sorted(bad)}")
    assert not offenders, "layering rule broken:\n" + "\n".join(offenders)


def test_nothing_imports_flows():
    offenders = [
        str(path.relative_to(ROOT))
        for package in (*LIBRARIES, "benchmarks")
        for path in python_files(package)
        if "flows" in imported_top_levels(path)
    ]
    assert not offenders, "these modules import flows: " + ", ".join(offenders)


def test_checker_sees_a_violation(tmp_path):
    """The checker itself must notice an offending import (guards against a vacuous test)."""
    sample = tmp_path / "bad.py"
    sample.write_text("import prefect\nfrom encode.bundle import read_bundle\nfrom . import x\n")
    assert imported_top_levels(sample) == {"prefect", "encode"}
