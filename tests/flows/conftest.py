"""One Prefect test server for all the flow tests.

PREFECT_HOME goes to a temporary folder before Prefect is imported, and one session-scoped
``prefect_test_harness`` (a real Prefect server in a subprocess, SQLite in a temporary folder)
serves every flow test: it takes 10-20 s to start on a small machine, so it starts once, and
only for the modules that ask for it (``pytestmark = pytest.mark.usefixtures("prefect_server")``)
— the command-line tests of the libraries that live in tests/flows do not pay for it. Its URL is exported to the environment so that Dask workers and ``rtiflow`` subprocesses
started by the tests use it too instead of starting servers of their own.
"""

from __future__ import annotations

import atexit
import os
import shutil
import sys
import tempfile
from pathlib import Path

import pytest

_HOME = Path(tempfile.mkdtemp(prefix="rtiflow-prefect-home-"))
atexit.register(shutil.rmtree, _HOME, ignore_errors=True)
if "prefect" not in sys.modules:
    os.environ["PREFECT_HOME"] = str(_HOME)
os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")


@pytest.fixture(scope="session")
def prefect_server():
    """Start the Prefect test server once; yield its API URL."""
    from prefect.settings import (
        PREFECT_HOME,
        PREFECT_RESULTS_LOCAL_STORAGE_PATH,
        temporary_settings,
    )
    from prefect.testing.utilities import prefect_test_harness

    from flows import runtime

    saved = os.environ.get("PREFECT_API_URL")
    updates = {PREFECT_HOME: _HOME, PREFECT_RESULTS_LOCAL_STORAGE_PATH: _HOME / "storage"}
    with temporary_settings(updates=updates), prefect_test_harness(server_startup_timeout=120):
        url = runtime.export_api_url()
        runtime.ensure_dome_limit()
        yield url
    if saved is None:
        os.environ.pop("PREFECT_API_URL", None)
    else:
        os.environ["PREFECT_API_URL"] = saved
