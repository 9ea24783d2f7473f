"""A capture session killed in the middle of the capture, then run again: it resumes."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from dome.session import read_journal
from flows.capture_flow import capture_session
from flows.settings import CaptureSpec, PipelineSettings

pytestmark = pytest.mark.usefixtures("prefect_server")

SPEC = CaptureSpec(leds=16, size=(256, 192), seed=7)
SETTINGS = PipelineSettings(method="ptm")

SCRIPT = textwrap.dedent(
    """
    import sys
    from flows.capture_flow import capture_session
    from flows.settings import CaptureSpec, PipelineSettings
    spec = CaptureSpec.model_validate_json(sys.argv[3])
    capture_session(sys.argv[1], sys.argv[2], spec, PipelineSettings(method="ptm"),
                    session_id="crash-1")
    """
)


def digests(folder) -> dict[str, tuple[int, str]]:
    return {p.name: (p.stat().st_ino, hashlib.sha256(p.read_bytes()).hexdigest())
            for p in sorted((folder / "raw").glob("led-*"))}


def test_killed_capture_resumes_at_the_first_missing_led(tmp_path):
    captures, site = tmp_path / "captures", tmp_path / "site"
    raw = captures / "crash-1" / "raw"
    # a separate process runs the flow against the same Prefect server (PREFECT_API_URL is in
    # the environment); it is killed hard once a few frames are in
    child = subprocess.Popen([sys.executable, "-c", SCRIPT, str(captures), str(site), SPEC.model_dump_json()],
                             env=os.environ.copy(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while len(list(raw.glob("led-*.dng"))) < 4:
        assert child.poll() is None, child.stderr.read().decode()[-2000:]
        assert time.monotonic() < deadline, "the child captured no frames in time"
        time.sleep(0.05)
    child.send_signal(signal.SIGKILL)
    child.wait(30)
    before = digests(captures / "crash-1")
    assert 4 <= len(before) < 16

    # run again: the dome slot of the dead process is freed, the capture resumes, and the rest
    # of the pipeline runs
    summary = capture_session(str(captures), str(site), SPEC, SETTINGS, session_id="crash-1")
    after = digests(captures / "crash-1")
    assert summary["frames"] == 16 and len(after) == 16
    assert {name: after[name] for name in before} == before  # kept frames untouched
    starts = [e for e in read_journal(captures / "crash-1") if e.get("event") == "run-start"]
    assert len(starts) == 2 and starts[1]["resumed"] is True
    assert sorted(starts[1]["done"]) == sorted(int(n[4:7]) for n in before)
    assert (site / "crash-1" / "index.html").exists()
    assert json.loads((captures / "crash-1" / "session.json").read_text())["state"] == "complete"
