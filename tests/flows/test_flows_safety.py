"""The safety machinery on a real Prefect server: dome lock, retry taxonomy, lights-off hooks."""

from __future__ import annotations

import threading
import time

import pytest
from prefect import flow, task

from dome.driver import Dome
from dome.errors import DomeCommandError, DomeTimeoutError
from dome.simulator import Simulator
from dome.transport import SerialTransport
from flows.safety import (
    DomeBusyError,
    dome_lock,
    retry_transient,
    switch_dome_off,
)

ATTEMPTS: dict[str, int] = {}
#: Upper bound of every wait here: generous for a loaded machine, never reached by a passing test.
LONG_S = 120

pytestmark = pytest.mark.usefixtures("prefect_server")


@task(retries=3, retry_delay_seconds=0, retry_condition_fn=retry_transient)
def flaky(kind: str, fail_times: int) -> int:
    ATTEMPTS[kind] = ATTEMPTS.get(kind, 0) + 1
    if ATTEMPTS[kind] <= fail_times:
        if kind == "transient":
            raise DomeTimeoutError("no reply to ON 3 within 0.5 s")
        if kind == "refused":
            raise DomeCommandError(20, "led 49 out of range 1..48", command="ON 49 255")
        raise ValueError("frame led-003.dng is black: bad data")
    return ATTEMPTS[kind]


@flow
def run_flaky(kind: str, fail_times: int) -> int:
    return flaky(kind, fail_times)


def test_transient_dome_errors_are_retried():
    ATTEMPTS.clear()
    assert run_flaky("transient", 2) == 3


@pytest.mark.parametrize("kind", ["refused", "bad-data"])
def test_other_errors_are_not_retried(kind):
    ATTEMPTS.clear()
    with pytest.raises((DomeCommandError, ValueError)):
        run_flaky(kind, 1)
    assert ATTEMPTS[kind] == 1


@flow
def hold_dome(held: threading.Event, release: threading.Event) -> str:
    with dome_lock(timeout_s=LONG_S):
        held.set()
        release.wait(LONG_S)
    return "done"


@flow
def want_dome(timeout_s: float) -> float:
    with dome_lock(timeout_s=timeout_s):
        return time.monotonic()


def test_second_run_fails_clearly_while_the_dome_is_held():
    held, release = threading.Event(), threading.Event()
    holder = threading.Thread(target=hold_dome, args=(held, release))
    holder.start()
    try:
        assert held.wait(LONG_S)
        with pytest.raises(DomeBusyError, match="dome is in use by another run") as info:
            want_dome(1.0)  # held until release is set: busy however long the wait
        assert "held by flow run" in str(info.value) and "(pid" in str(info.value)
    finally:
        release.set()
        holder.join(LONG_S)
    # free again: the next run gets it
    assert want_dome(LONG_S) > 0


@flow
def want_dome_after_seeing_it_busy(tried: threading.Event) -> float:
    with pytest.raises(DomeBusyError):  # the slot is taken right now...
        with dome_lock(timeout_s=1.0):
            pass
    tried.set()  # ... so the holder may let go: this run must wait for that
    with dome_lock(timeout_s=LONG_S):
        return time.monotonic()


def test_second_run_waits_for_the_dome():
    held, release, tried = threading.Event(), threading.Event(), threading.Event()
    holder = threading.Thread(target=hold_dome, args=(held, release))
    holder.start()
    assert held.wait(LONG_S)
    released_at = []

    def let_go():  # on an event (the second run found the dome busy), not after a time
        assert tried.wait(LONG_S)
        released_at.append(time.monotonic())
        release.set()

    releaser = threading.Thread(target=let_go)
    releaser.start()
    got_it_at = want_dome_after_seeing_it_busy(tried)
    holder.join(LONG_S)
    releaser.join(LONG_S)
    assert released_at and got_it_at >= released_at[0]


@flow(on_failure=[switch_dome_off], on_crashed=[switch_dome_off])
def light_then_die(port: str, led: int, crash: bool) -> None:
    # An LED is lit and the port let go without switching it off (the way a driver that lost
    # the link on its way out leaves the dome), then the run fails or crashes.
    transport = SerialTransport(port)
    dome = Dome(transport, timeout=5.0)
    dome.handshake(ready_timeout=LONG_S)
    dome.set_watchdog(600_000)  # so that only a hook, never the firmware, switches the LED off
    dome.led_on(led, level=200)
    transport.close()
    if crash:
        raise KeyboardInterrupt  # Prefect marks the run Crashed
    raise ValueError("frame led-005.dng is black: bad data")


@pytest.mark.parametrize("crash", [False, True], ids=["on_failure", "on_crashed"])
def test_hooks_switch_the_dome_off(crash):
    simulator = Simulator(leds=16)
    simulator.start()
    try:
        with pytest.raises(KeyboardInterrupt if crash else ValueError):
            light_then_die(simulator.path, 5, crash)
        assert simulator.firmware.lit == {}
        assert simulator.firmware.trips == 0  # the hook did it, not the firmware's watchdog
    finally:
        simulator.stop()


def no_hook(flow, flow_run, state) -> None:
    """A hook that does nothing (``with_options`` keeps the old hooks when given [])."""


def test_without_the_hook_the_led_stays_lit():
    """Guard against a vacuous test: the same run without hooks leaves LED 5 on."""
    simulator = Simulator(leds=16)
    simulator.start()
    try:
        with pytest.raises(ValueError):
            light_then_die.with_options(on_failure=[no_hook], on_crashed=[no_hook])(
                simulator.path, 5, False
            )
        assert simulator.firmware.lit == {5: 200}
    finally:
        simulator.stop()


def test_hook_without_a_port_does_nothing():
    class Run:
        parameters = {"captures": "x"}

    switch_dome_off(None, Run(), None)  # no port: nothing to open, nothing raised
