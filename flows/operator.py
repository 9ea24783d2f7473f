"""Operator steps of a capture session: pause the flow run until a person answers.

Inside a flow, :func:`ask_operator` pauses the run with Prefect's ``pause_flow_run`` and waits
for a :class:`SetupCheck` form (object placed, spheres checked). Anyone may answer it: the
Prefect UI of a real server, ``prefect.flow_runs.resume_flow_run(run_id, run_input={...})``
from another process, or :class:`OperatorDesk`, which the ``--interactive`` command line runs
in a thread beside the flow: it notices the paused run, asks on the terminal and resumes it.

:class:`SetupCheck` is a Prefect ``RunInput`` form, made on first use (:mod:`flows.deferred`):
importing this module does not import Prefect.

Examples
--------
>>> setup_ready(object_placed=True, spheres_checked=True)
True
>>> setup_ready(object_placed=True, spheres_checked=False)
False
>>> parse_answer("")
True
>>> parse_answer("n")
False
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from uuid import UUID

from flows.deferred import deferred

__all__ = ["OperatorDesk", "SetupCheck", "ask_operator", "paused_runs", "parse_answer", "setup_ready"]


def setup_ready(*, object_placed: bool, spheres_checked: bool) -> bool:
    """True when the capture may start: the object is placed and the spheres are checked."""
    return bool(object_placed and spheres_checked)


def _define() -> dict:
    from prefect.input import RunInput

    class SetupCheck(RunInput):
        """What the operator confirms before the lights start: the form of the paused run."""

        object_placed: bool = True
        spheres_checked: bool = True
        note: str = ""

        @property
        def ready(self) -> bool:
            """True when the capture may start."""
            return setup_ready(object_placed=self.object_placed, spheres_checked=self.spheres_checked)

    SetupCheck.__module__ = __name__
    SetupCheck.__qualname__ = "SetupCheck"
    return {"SetupCheck": SetupCheck}


__getattr__ = deferred(globals(), ("SetupCheck",), _define)


def ask_operator(*, key: str = "setup", timeout_s: int = 3600, poll_s: int = 2) -> SetupCheck:
    """Pause the current flow run until the operator submits a :class:`SetupCheck`.

    Parameters
    ----------
    key : str
        Key of the pause (one per question within a run).
    timeout_s : int
        Seconds to wait; the run fails when nobody answers in time.
    poll_s : int
        Seconds between Prefect's checks for the answer.
    """
    if timeout_s < 1 or poll_s < 1:
        raise ValueError(f"timeout_s and poll_s must be >= 1, got {timeout_s}, {poll_s}")
    from prefect.flow_runs import pause_flow_run

    form = __getattr__("SetupCheck")  # this module's deferred RunInput class
    return pause_flow_run(wait_for_input=form, timeout=timeout_s, poll_interval=poll_s, key=key)


def parse_answer(text: str) -> bool:
    """Read a yes/no terminal answer; empty means yes."""
    return text.strip().lower() in ("", "y", "yes", "o", "ok")


def paused_runs(*, name: str | None = None) -> list:
    """Flow runs that wait in the PAUSED state (optionally only the one called ``name``)."""
    from prefect.client.orchestration import get_client
    from prefect.client.schemas.filters import (
        FlowRunFilter,
        FlowRunFilterName,
        FlowRunFilterState,
        FlowRunFilterStateName,
    )

    state = FlowRunFilterState(name=FlowRunFilterStateName(any_=["Paused"]))
    run_filter = FlowRunFilter(state=state)
    if name is not None:
        run_filter = FlowRunFilter(state=state, name=FlowRunFilterName(any_=[name]))
    with get_client(sync_client=True) as client:
        return client.read_flow_runs(flow_run_filter=run_filter, limit=20)


class OperatorDesk:
    """Answer the pauses of one flow run from this process, in a background thread.

    Parameters
    ----------
    run_name : str
        Name of the flow run to watch (the flows name their runs after the session).
    answer : callable
        ``answer(run) -> dict`` returns the :class:`SetupCheck` fields for a paused run; the
        command line asks on the terminal, tests answer directly.
    poll_s : float
        Seconds between looks for a paused run.
    """

    def __init__(self, run_name: str, answer: Callable[[object], dict], *, poll_s: float = 0.5):
        if poll_s <= 0:
            raise ValueError(f"poll_s must be positive, got {poll_s}")
        self.run_name = run_name
        self.answer = answer
        self.poll_s = poll_s
        self.resumed: list[UUID] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, name="rtiflow-operator", daemon=True)
        self.error: BaseException | None = None

    def __enter__(self) -> OperatorDesk:
        self._thread.start()
        return self

    def __exit__(self, *exc_info) -> None:
        self._stop.set()
        self._thread.join(timeout=10)

    def _watch(self) -> None:
        from prefect.flow_runs import resume_flow_run

        answered: set[tuple[UUID, str]] = set()
        while not self._stop.is_set():
            try:
                for run in paused_runs(name=self.run_name):
                    pause_key = getattr(run.state.state_details, "pause_key", None) or ""
                    if (run.id, pause_key) in answered:
                        continue
                    fields = self.answer(run)
                    resume_flow_run(run.id, run_input=fields)
                    answered.add((run.id, pause_key))
                    self.resumed.append(run.id)
            except Exception as exc:  # noqa: BLE001 - reported to the caller, watching goes on
                self.error = exc
            time.sleep(self.poll_s)
