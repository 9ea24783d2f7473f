"""Safety of the flows that drive a dome: one owner at a time, careful retries, lights off.

- :func:`dome_lock` holds the one slot of Prefect's global concurrency limit ``dome`` while a
  flow run talks to the dome; a second run waits for it, up to ``timeout_s``, then fails with
  :class:`flows.errors.DomeBusyError` naming the runs that hold the dome. The holder's pid is written to
  ``$PREFECT_HOME/dome-owner.json``: a local Prefect server keeps its leases in memory, so a
  process killed while it held the dome would leave the slot taken for good; the next run on
  the same machine sees that the owner is dead and frees the slot (:func:`release_stale_slot`).
- :func:`retry_transient` is the ``retry_condition_fn`` of the hardware tasks: it allows a retry
  only for :class:`dome.errors.DomeConnectionError` (timeouts, a port that went away, a firmware
  reset) — never for bad data, a refused command or a broken session folder.
- :func:`switch_dome_off` is the ``on_failure`` / ``on_crashed`` hook of the capture flows: it
  reopens the dome port named in the run's ``port`` parameter and switches every LED off — for
  when the driver could not do it itself on its way out (it tries, when it closes). A hard kill
  skips hooks; the firmware's watchdog covers that case.

Examples
--------
>>> from prefect.states import Failed
>>> from dome.errors import DomeTimeoutError, DomeCommandError
>>> retry_transient(None, None, Failed(data=DomeTimeoutError("no reply to ON 3")))
True
>>> retry_transient(None, None, Failed(data=DomeCommandError(20, "led 49 out of range")))
False
>>> retry_transient(None, None, Failed(data=ValueError("bad frame")))
False
"""

from __future__ import annotations

import contextlib
import inspect
import json
import logging
import os
import socket
import time
from pathlib import Path
from collections.abc import Iterator
from typing import Any

from dome.errors import DomeConnectionError
from flows.errors import DomeBusyError
from flows.runtime import DOME_LIMIT, ensure_dome_limit
from formats.durable import write_text

__all__ = [
    "DomeBusyError",
    "TRANSIENT_ERRORS",
    "dome_lock",
    "release_stale_slot",
    "retry_transient",
    "switch_dome_off",
]

#: Exceptions worth retrying: the same command may succeed a moment later.
TRANSIENT_ERRORS: tuple[type[BaseException], ...] = (DomeConnectionError,)

#: Flows that take the dome.
DOME_FLOWS = ("capture-session",)

#: Seconds a lease on the dome survives without renewal (a killed process frees the dome then).
LEASE_S = 60.0

_log = logging.getLogger("rtiflow.safety")


def retry_transient(task: Any, task_run: Any, state: Any) -> bool:
    """``retry_condition_fn``: retry only when the task failed with a transient dome error."""
    try:
        error = state.result(raise_on_failure=False)
    except Exception:  # noqa: BLE001 - a result that cannot be read is no transient error
        error = getattr(state, "data", None)
    if inspect.iscoroutine(error):  # called where an event loop runs: Prefect hands a coroutine
        error.close()
        error = getattr(state, "data", None)
    return isinstance(error, TRANSIENT_ERRORS)


@contextlib.contextmanager
def dome_lock(*, timeout_s: float | None = None, name: str = DOME_LIMIT) -> Iterator[None]:
    """Hold the dome's concurrency slot for the block; wait at most ``timeout_s`` for it.

    Parameters
    ----------
    timeout_s : float, optional
        Seconds to wait for another run to release the dome; None waits as long as it takes.
    name : str
        Name of the global concurrency limit (one slot).

    Raises
    ------
    DomeBusyError
        The slot did not free up within ``timeout_s``.
    """
    if timeout_s is not None and timeout_s < 0:
        raise ValueError(f"timeout_s must be >= 0 or None, got {timeout_s}")
    from prefect.concurrency.sync import concurrency

    ensure_dome_limit(name)
    release_stale_slot(name)
    with contextlib.ExitStack() as stack:
        try:
            stack.enter_context(
                concurrency(
                    name, occupy=1, timeout_seconds=timeout_s, strict=True, lease_duration=LEASE_S
                )
            )
        except TimeoutError:
            holders = _recorded_owner(name) or _running_dome_runs()
            who = f" (held by {', '.join(holders)})" if holders else ""
            raise DomeBusyError(
                f"the dome is in use by another run{who}; waited {timeout_s:g} s — "
                "try again when it has finished"
            ) from None
        owner = _owner_file(name)
        _write_owner(owner)
        stack.callback(_remove_owner, owner)
        yield


def _owner_file(name: str) -> Path:
    from prefect.settings import PREFECT_HOME

    return Path(PREFECT_HOME.value()) / f"{name}-owner.json"


def _write_owner(path: Path) -> None:
    from prefect.context import FlowRunContext

    ctx = FlowRunContext.get()
    record = {"pid": os.getpid(), "host": socket.gethostname(), "since": time.time(),
              "flow_run": ctx.flow_run.name if ctx and ctx.flow_run else None}
    write_text(path, json.dumps(record))


def _remove_owner(path: Path) -> None:
    try:
        if json.loads(path.read_text(encoding="utf-8")).get("pid") == os.getpid():
            path.unlink()
    except (OSError, ValueError):
        pass


def _alive(pid) -> bool:
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except (PermissionError, TypeError, ValueError):
        return True
    return True


def release_stale_slot(name: str = DOME_LIMIT) -> bool:
    """Free the dome's slot if its recorded owner is a dead process of this machine.

    Returns True when a slot was freed. A slot held from another machine, or by a live
    process, is left alone.
    """
    path = _owner_file(name)
    try:
        owner = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    if owner.get("host") != socket.gethostname() or _alive(owner.get("pid")):
        return False
    from prefect.client.orchestration import get_client
    from prefect.client.schemas.actions import GlobalConcurrencyLimitUpdate

    with get_client(sync_client=True) as client:
        limit = client.read_global_concurrency_limit_by_name(name)
        if limit.active_slots:
            client.update_global_concurrency_limit(name, GlobalConcurrencyLimitUpdate(active_slots=0))
    path.unlink(missing_ok=True)
    _log.warning("freed the %s slot of process %s (%s), which died holding it",
                 name, owner.get("pid"), owner.get("flow_run") or "unknown run")
    return True


def _recorded_owner(name: str) -> list[str]:
    """The holder named in the owner file, as ``["flow run 'x' (pid N)"]`` (or [])."""
    try:
        owner = json.loads(_owner_file(name).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    run = f"flow run {owner['flow_run']!r}" if owner.get("flow_run") else "a run"
    return [f"{run} (pid {owner.get('pid')} on {owner.get('host')})"]


def _running_dome_runs() -> list[str]:
    """Names of the other capture runs now running or paused (best effort, for the message)."""
    try:
        from prefect.client.orchestration import get_client
        from prefect.client.schemas.filters import (
            FlowFilter,
            FlowFilterName,
            FlowRunFilter,
            FlowRunFilterState,
            FlowRunFilterStateType,
        )
        from prefect.client.schemas.objects import StateType
        from prefect.context import FlowRunContext

        ctx = FlowRunContext.get()
        own = ctx.flow_run.id if ctx and ctx.flow_run else None
        types = FlowRunFilterStateType(any_=[StateType.RUNNING, StateType.PAUSED])
        with get_client(sync_client=True) as client:
            runs = client.read_flow_runs(
                flow_filter=FlowFilter(name=FlowFilterName(any_=list(DOME_FLOWS))),
                flow_run_filter=FlowRunFilter(state=FlowRunFilterState(type=types)),
                limit=10,
            )
        return [f"flow run {run.name!r}" for run in runs if run.id != own]
    except Exception:  # noqa: BLE001 - the message is a courtesy
        return []


def switch_dome_off(flow: Any, flow_run: Any, state: Any) -> None:
    """``on_failure`` / ``on_crashed`` hook: switch all LEDs of the run's dome off.

    The port comes from the flow run's ``port`` parameter, or the ``port`` of a settings
    parameter (``capture.port``); runs without one (simulated domes, gone with their process)
    are skipped. The hook never raises: it logs what it could
    not do.
    """
    port = _find_port(getattr(flow_run, "parameters", None) or {})
    if not port:
        return
    try:
        from dome.driver import Dome

        with Dome.open(port) as dome:
            dome.all_off()
        _log.warning("dome on %s switched off after the run ended %s", port, _state_name(state))
    except Exception as exc:  # noqa: BLE001 - a hook must not mask the run's own error
        _log.error("could not switch the dome on %s off: %s", port, exc)


def _find_port(parameters: dict) -> str | None:
    """The ``port`` parameter of a run, at the top level or inside a settings parameter."""
    if parameters.get("port"):
        return str(parameters["port"])
    for value in parameters.values():
        if isinstance(value, dict) and value.get("port"):
            return str(value["port"])
        if getattr(value, "port", None):
            return str(value.port)
    return None


def _state_name(state: Any) -> str:
    name = getattr(state, "name", None) or "badly"
    return name.lower()
