"""Pytest configuration shared by the tests and the doctests of every package."""

import sys
from pathlib import Path

collect_ignore = ["flows/__main__.py", "benchmarks"]

# Test helpers shared across test folders (tests run in importlib mode, with no package imports).
for _helpers in ("encode", "hostile"):
    sys.path.insert(0, str(Path(__file__).resolve().parent / "tests" / _helpers))


def pytest_addoption(parser):
    parser.addoption(
        "--dome-port",
        default=None,
        help="serial port of a real dome; enables the tests marked 'device'",
    )
