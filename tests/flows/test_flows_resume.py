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


def journaled_frames(folder) -> list[int]:
    try:
        return [e["led"] for e in read_journal(folder) if e.get("event") == "frame"]
    except FileNotFoundError:  # pragma: no cover - read_journal returns [] for a missing file
        return []


def test_killed_capture_resumes_at_the_first_missing_led(tmp_path):
    captures, site = tmp_path / "captures", tmp_path / "site"
    folder = captures / "crash-1"
    # a separate process runs the flow against the same Prefect server (PREFECT_API_URL is in
    # the environment); it is killed hard once its journal records 4 kept frames (an event, not
    # a time: the kill may land anywhere after that, even mid-append of a journal line)
    child = subprocess.Popen([sys.executable, "-c", SCRIPT, str(captures), str(site), SPEC.model_dump_json()],
                             env=os.environ.copy(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 600  # an upper bound for a starved machine, not a margin
        while len(journaled_frames(folder)) < 4:
            assert child.poll() is None, child.stderr.read().decode()[-2000:]
            assert time.monotonic() < deadline, "the child captured no frames in time"
            time.sleep(0.01)
        child.send_signal(signal.SIGKILL)
    finally:
        child.wait(60)
        child.stderr.close()
    before = digests(folder)
    journaled = set(journaled_frames(folder))  # a frame stored but not yet journaled is adopted
    assert 4 <= len(journaled) <= len(before) < 16

    # run again: the dome slot of the dead process is freed, the capture resumes, and the rest
    # of the pipeline runs
    summary = capture_session(str(captures), str(site), SPEC, SETTINGS, session_id="crash-1")
    after = digests(folder)
    assert summary["frames"] == 16 and len(after) == 16
    assert {name: after[name] for name in before} == before  # kept frames untouched
    events = read_journal(folder)  # the whole journal reads, torn line or not
    starts = [e for e in events if e.get("event") == "run-start"]
    assert len(starts) == 2 and starts[1]["resumed"] is True
    assert sorted(starts[1]["done"]) == sorted(journaled)
    adopted = sorted(e["led"] for e in events if e.get("event") == "frame" and e.get("adopted"))
    assert adopted == sorted(int(n[4:7]) for n in before if int(n[4:7]) not in journaled)
    for torn in folder.glob("journal.jsonl.torn-*"):  # a line cut by the kill: kept aside
        assert any(e.get("torn_file") == torn.name for e in events)
    assert (site / "crash-1" / "index.html").exists()
    assert json.loads((folder / "session.json").read_text())["state"] == "complete"
