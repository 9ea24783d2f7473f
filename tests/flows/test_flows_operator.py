"""Operator pauses and the dome lock of capture_session, resumed programmatically."""

from __future__ import annotations

import threading

import pytest
from prefect.client.orchestration import get_client

from flows.capture_flow import capture_session
from flows.errors import OperatorStoppedError
from flows.operator import OperatorDesk
from flows.safety import DomeBusyError
from flows.settings import CaptureSpec, PipelineSettings

pytestmark = pytest.mark.usefixtures("prefect_server")

SPEC = CaptureSpec(leds=12, size=(160, 120), seed=5)
SETTINGS = PipelineSettings(method="ptm")
YES = {"object_placed": True, "spheres_checked": True, "note": "coin on the stage"}


def state_names(run_id) -> list[str]:
    with get_client(sync_client=True) as client:
        return [s.name for s in client.read_flow_run_states(run_id)]


def test_interactive_session_pauses_until_resumed(tmp_path):
    asked = []

    def answer(run):
        asked.append(run.name)
        return YES

    with OperatorDesk("capture-op-1", answer, poll_s=0.3) as desk:
        summary = capture_session(str(tmp_path / "c"), str(tmp_path / "s"), SPEC, SETTINGS,
                                  session_id="op-1", interactive=True)
    assert asked == ["capture-op-1"] and desk.error is None
    assert summary["frames"] == 12
    assert "Paused" in state_names(desk.resumed[0])  # it really waited in the PAUSED state
    assert summary["timings"]["operator"] > 0


def test_operator_can_stop_the_session_before_any_light(tmp_path):
    def answer(run):
        return {"object_placed": False, "spheres_checked": True, "note": "object not ready"}

    with OperatorDesk("capture-op-2", answer, poll_s=0.3):
        with pytest.raises(OperatorStoppedError, match="operator stopped it before the capture.*object not ready"):
            capture_session(str(tmp_path / "c"), str(tmp_path / "s"), SPEC, SETTINGS,
                            session_id="op-2", interactive=True)
    assert not (tmp_path / "c" / "op-2").exists()  # nothing was shot


def test_second_session_fails_clearly_while_the_first_holds_the_dome(tmp_path):
    captures, site = str(tmp_path / "c"), str(tmp_path / "s")
    other_failed = threading.Event()
    results = {}

    def answer(run):
        other_failed.wait(120)  # the first session holds the dome while it waits for the operator
        return YES

    def first():
        results["first"] = capture_session(captures, site, SPEC, SETTINGS, session_id="op-a",
                                           interactive=True)

    with OperatorDesk("capture-op-a", answer, poll_s=0.3) as desk:
        thread = threading.Thread(target=first)
        thread.start()
        while not desk.resumed and not _paused("capture-op-a"):
            thread.join(0.3)
        with pytest.raises(DomeBusyError, match=r"in use by another run \(held by flow run 'capture-op-a'"):
            capture_session(captures, site, SPEC, SETTINGS, session_id="op-b", dome_wait_s=1.0)
        other_failed.set()
        thread.join(180)
    assert results["first"]["frames"] == 12
    assert not (tmp_path / "c" / "op-b").exists()


def _paused(name: str) -> bool:
    from flows.operator import paused_runs

    return bool(paused_runs(name=name))
