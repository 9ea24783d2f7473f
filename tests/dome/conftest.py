"""Fixtures of the dome tests: the opt-in real dome, and a leak check after every test.

The leak check fails a test that leaves a simulator or camera thread running, a simulator's
device folder on disk, or more open file descriptors (ptys) than it found.
"""

from __future__ import annotations

import os
import threading
import time

import pytest

from dome import simulator


@pytest.fixture
def dome_port(request):
    """The serial port of a real dome (``--dome-port``); the test is skipped without one."""
    port = request.config.getoption("--dome-port")
    if not port:
        pytest.skip("needs a real dome: run pytest with --dome-port DEVICE")
    return port


def _open_fds() -> int:
    return len(os.listdir("/proc/self/fd")) if os.path.isdir("/proc/self/fd") else 0


def _ours() -> list[str]:
    return [t.name for t in threading.enumerate() if t.name.startswith("rtiflow-")]


@pytest.fixture(autouse=True)
def no_leaks():
    """Fail the test if it leaves threads, pty folders or file descriptors behind."""
    running_before = set(simulator.RUNNING)
    fds_before = _open_fds()
    yield
    deadline = time.monotonic() + 60.0  # an upper bound: a clean test passes at once
    while (_ours() or _open_fds() > fds_before) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert not _ours(), f"threads left running: {_ours()}"
    left = simulator.RUNNING - running_before
    assert not left, f"simulators never stopped: {sorted(left)}"
    assert _open_fds() <= fds_before, f"file descriptors leaked: {fds_before} -> {_open_fds()}"
