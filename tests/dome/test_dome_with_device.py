"""Tests against a real dome: ``pytest tests/dome/test_dome_with_device.py --dome-port /dev/ttyACM0``.

Skipped without ``--dome-port``. They switch LEDs on at a low level for a fraction of a second,
pulse the shutter once (a camera on the cable takes one picture) and wait for the watchdog:
you should see LED 1 blink and then go dark by itself.
"""

import time

import pytest

from dome.driver import Dome
from dome.errors import DomeCommandError
from dome.protocol import Request
from dome.transport import SerialTransport

pytestmark = pytest.mark.device


def test_handshake_reports_a_dome(dome_port):
    with Dome.open(dome_port) as dome:
        info = dome.info
        assert info.protocol == 1 and info.n_leds >= 1 and info.model


def test_led_on_off_is_confirmed_by_status(dome_port):
    with Dome.open(dome_port) as dome:
        dome.all_off()
        dome.led_on(1, level=16)
        assert dome.status().lit == {1: 16}
        dome.led_off(1)
        assert dome.status().lit == {}


def test_shutter_counts_shots(dome_port):
    with Dome.open(dome_port) as dome:
        if "shutter" not in dome.info.capabilities:
            pytest.skip("this dome has no shutter cable")
        before = dome.status().shots
        assert dome.shutter(pulse_ms=50) == before + 1


def test_watchdog_switches_off_when_the_host_goes_silent(dome_port):
    with Dome.open(dome_port, watchdog_ms=300) as dome:
        trips = dome.status().trips
        dome.led_on(1, level=16)
        time.sleep(0.8)
        status = dome.status()
        assert status.lit == {} and status.trips == trips + 1
        dome.set_watchdog(5000)


def test_leaving_the_context_switches_all_off(dome_port):
    with Dome.open(dome_port) as dome:
        dome.led_on(1, level=16)
    with Dome.open(dome_port) as dome:
        assert dome.status().lit == {}


def test_firmware_refuses_out_of_range_arguments(dome_port):
    with Dome.open(dome_port) as dome:
        n = dome.info.n_leds
    link = SerialTransport(dome_port)
    try:
        link.write(b"77 ON %d 255\n" % (n + 1))
        deadline = time.monotonic() + 60  # an upper bound: the reply ends the wait
        while time.monotonic() < deadline:
            line = link.read_line(b"\n", timeout=0.5)
            if line and line.startswith(b"77 "):
                assert line.startswith(b"77 ERR 20 "), line
                break
        else:
            pytest.fail("no reply to an out-of-range ON")
    finally:
        link.close()
    assert DomeCommandError(20, "x").code == 20 and str(Request(77, "ON", (n + 1, 255))) == f"ON {n + 1} 255"
