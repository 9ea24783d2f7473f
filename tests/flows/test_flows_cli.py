"""``rtiflow batch`` and ``rtiflow recalibrate`` as commands, against the Prefect test server."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time

import pytest
from prefect.client.orchestration import get_client
from prefect.deployments import run_deployment

from dome.capture import simulate_capture

pytestmark = pytest.mark.usefixtures("prefect_server")

MAIN = "import sys; from flows.cli import main; sys.exit(main())"


def rtiflow(*args, cwd, timeout=300, env=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", MAIN, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=env or os.environ.copy())


@pytest.fixture(scope="module")
def captures(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli-captures")
    for n in range(2):
        simulate_capture(root, leds=12, size=(160, 120), seed=50 + n, session_id=f"cli-{n}")
    return root


def test_batch_twice_publishes_then_does_nothing(captures, tmp_path, prefect_server):
    site = tmp_path / "site"
    first = rtiflow("batch", str(captures), str(site), "--method", "ptm", "--api-url", prefect_server,
                    cwd=tmp_path)
    assert first.returncode == 0, first.stderr[-2000:]
    assert "2 published, 0 up to date" in first.stdout
    # the wall time is the whole command's: Prefect's start-up and shutdown are in it, and named
    took = re.search(r"in ([\d.]+) s \(Prefect start-up ([\d.]+) s, the pass ([\d.]+) s, "
                     r"Prefect shutdown ([\d.]+) s\)", first.stdout)
    assert took, first.stdout
    total, *parts = (float(v) for v in took.groups())
    assert total >= sum(parts) - 0.2  # each figure is rounded to 0.1 s
    second = rtiflow("batch", str(captures), str(site), "--method", "ptm", "--api-url", prefect_server,
                     cwd=tmp_path)
    assert second.returncode == 0 and "0 published, 2 up to date" in second.stdout
    assert second.stderr == ""


def test_serve_without_a_server_says_how_to_start_one(captures, tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "PREFECT_API_URL"}
    result = rtiflow("batch", str(captures), str(tmp_path / "site"), "--serve", cwd=tmp_path, env=env)
    assert result.returncode == 2
    assert "prefect server start" in result.stderr and "--api-url" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_bad_cron_is_refused(captures, tmp_path, prefect_server):
    result = rtiflow("batch", str(captures), str(tmp_path / "site"), "--serve", "--cron", "0 2 * *",
                     "--api-url", prefect_server, cwd=tmp_path)
    assert result.returncode == 2 and "not a cron expression" in result.stderr


def test_served_batch_runs_when_the_deployment_is_triggered(captures, tmp_path, prefect_server):
    site = tmp_path / "served-site"
    command = [sys.executable, "-c", MAIN, "batch", str(captures), str(site), "--method", "ptm",
               "--serve", "--cron", "0 2 * * *", "--name", "test-nightly", "--api-url", prefect_server]
    server = subprocess.Popen(command, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                              text=True)
    try:
        deployment = None
        deadline = time.monotonic() + 90
        while deployment is None:
            assert server.poll() is None, server.stderr.read()[-2000:]
            assert time.monotonic() < deadline, "the deployment never appeared"
            with get_client(sync_client=True) as client:
                try:
                    deployment = client.read_deployment_by_name("rtiflow-batch/test-nightly")
                except Exception:  # noqa: BLE001 - not there yet
                    time.sleep(0.5)
        assert [s.schedule.cron for s in deployment.schedules] == ["0 2 * * *"]
        run = run_deployment("rtiflow-batch/test-nightly", timeout=240, poll_interval=1)
        assert run.state.is_completed(), run.state.message
        assert (site / "cli-0" / "index.html").exists() and (site / "cli-1" / "index.html").exists()
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(30)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()
