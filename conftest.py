"""Pytest configuration shared by the tests and the doctests of every package."""

collect_ignore = ["flows/__main__.py", "benchmarks"]


def pytest_addoption(parser):
    parser.addoption(
        "--dome-port",
        default=None,
        help="serial port of a real dome; enables the tests marked 'device'",
    )
