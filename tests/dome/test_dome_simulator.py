"""The firmware simulator on a real pty, driven by the real driver through pyserial.

No test here depends on the machine's speed: each waits for an event (a stale reply seen, the
cable out, the watchdog tripped), and the driver's timeouts either define the behaviour under
test (a reply later than the timeout is resent) with retries enough for a loaded machine, or are
generous upper bounds.
"""

import os

import pytest

from dome.driver import Dome
from dome.errors import DomeDisconnectedError, DomeResetError
from dome.simulator import Simulator
from dome.testing import wait_until

#: Resends before a timeout error: a starved simulator thread still answers within them.
RETRIES = 50


def test_the_device_path_is_a_real_tty():
    with Simulator(leds=4) as path:
        target = os.path.realpath(path)
        fd = os.open(path, os.O_RDWR | os.O_NOCTTY)
        try:
            assert os.isatty(fd) and target.startswith("/dev/")
        finally:
            os.close(fd)
    assert not os.path.exists(path)


def test_commands_reach_the_firmware_and_exit_switches_off():
    sim = Simulator(leds=12)
    with sim as path:
        with Dome.open(path, timeout=5.0, ready_timeout=60) as dome:
            assert (dome.info.model, dome.info.n_leds) == ("RTIDOME-SIM", 12)
            assert "shutter" in dome.info.capabilities
            dome.led_on(7, level=33)
            dome.led_on(2)
            assert dome.status().lit == {2: 255, 7: 33}
            assert sim.firmware.lit == {2: 255, 7: 33}
        assert sim.firmware.lit == {}


@pytest.mark.parametrize("kind", ["drop-reply", "garbage", "slow-reply"])
def test_lost_noisy_or_late_replies_never_fire_twice(kind):
    shots = []
    sim = Simulator(leds=4, on_shutter=lambda lit, ms: shots.append(lit), slow_s=0.5)
    events = []
    with sim as path:
        with Dome.open(path, timeout=0.2, retries=RETRIES, ready_timeout=60,
                       on_exchange=lambda e, l: events.append(e)) as dome:
            dome.led_on(1)
            for _ in range(4):  # garbage may leave the reply intact: inject a few times
                sim.inject(kind)
                dome.shutter(pulse_ms=10)
            if kind == "slow-reply":  # the late replies still in the line are skipped as stale
                wait_until(lambda: dome.ping() or "stale" in events, what="a stale late reply")
            status = dome.status()
    assert len(shots) == 4 and status.shots == 4
    assert sim.counts() == {kind: 4}
    if kind != "garbage":
        assert events.count("sent") > events.count("reply")  # some lines were resent


def test_reset_mid_run_is_seen_and_recovered():
    sim = Simulator(leds=4, boot_s=0.1)
    with sim as path:
        with Dome.open(path, timeout=0.2, retries=RETRIES, ready_timeout=60) as dome:
            dome.set_watchdog(1500)
            dome.led_on(3)
            sim.inject("reset")
            with pytest.raises(DomeResetError):  # the banner comes while ON 4 is resent
                dome.led_on(4)
            assert dome.resets == 1
            dome.recover(timeout=60)
            status = dome.status()
            assert status.lit == {} and status.watchdog_ms == 1500  # re-applied by the driver


def test_the_reset_command_reboots():
    sim = Simulator(leds=4, boot_s=0.1)
    with sim as path:
        with Dome.open(path, timeout=5.0, ready_timeout=60) as dome:
            dome.led_on(2)
            assert dome.reset(ready_timeout=60).n_leds == 4
            assert dome.status().lit == {} and sim.firmware.boots == 2


def test_pulled_cable_and_back_on_the_same_path():
    sim = Simulator(leds=4)
    with sim as path:
        with Dome.open(path, timeout=0.2, retries=RETRIES, ready_timeout=60) as dome:
            dome.led_on(1)
            sim.unplug(3600)  # out until replug()
            wait_until(lambda: not sim.plugged, what="the cable pulled")
            with pytest.raises(DomeDisconnectedError):
                dome.ping()
            assert not os.path.exists(path)  # the device node is gone while unplugged
            sim.replug()
            dome.reconnect(timeout=60)
            assert os.path.exists(path)
            assert dome.status().lit == {}  # a power cycle: everything off
            dome.led_on(2)


def test_unplug_fault_drawn_from_the_plan():
    sim = Simulator(leds=4, faults=["unplug"], rates={"unplug": 1.0}, limits={"unplug": 1}, unplug_s=0.2)
    with sim as path:
        with Dome.open(path, timeout=0.2, retries=RETRIES, ready_timeout=60) as dome:
            dome.recover(timeout=60)
            dome.ping()
    assert sim.counts() == {"unplug": 1}


def test_watchdog_over_the_pty():
    sim = Simulator(leds=4)
    with sim as path:
        with Dome.open(path, timeout=5.0, ready_timeout=60, watchdog_ms=200) as dome:
            dome.led_on(4)
            wait_until(lambda: sim.firmware.trips, what="the watchdog to trip")  # host silent
            status = dome.status()
    assert status.lit == {} and status.trips == 1


def test_dead_led_takes_commands_but_gives_no_light():
    light = []
    sim = Simulator(leds=8, faults=["dead-led"], seed=5, on_shutter=lambda lit, ms: light.append(lit))
    (dead,) = sim.dead_leds
    with sim as path:
        with Dome.open(path, timeout=5.0, ready_timeout=60) as dome:
            dome.led_on(dead)
            dome.shutter(pulse_ms=5)
            assert dome.status().lit == {dead: 255}
    assert light == [{}]


def test_bad_simulator_arguments():
    with pytest.raises(ValueError, match="faults must be among"):
        Simulator(faults=["fire"])
    with pytest.raises(ValueError, match="dead_leds"):
        Simulator(leds=4, dead_leds=[9])
    with pytest.raises(ValueError, match="kind"):
        Simulator().inject("dead-led")


def test_folders_of_killed_simulators_are_cleared_by_the_next_one(tmp_path):
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = Path(tempfile.mkdtemp(prefix="rtiflow-dome-"))
    (stale / "owner.pid").write_text(f"{dead.pid}\n")
    alive = Path(tempfile.mkdtemp(prefix="rtiflow-dome-"))
    (alive / "owner.pid").write_text(f"{os.getpid()}\n")
    try:
        with Simulator(leds=2):
            assert not stale.exists() and alive.exists()
    finally:
        import shutil

        shutil.rmtree(alive, ignore_errors=True)
        shutil.rmtree(stale, ignore_errors=True)
