"""Recovery that always recovers, and fault schedules fixed by the seed (issue 15, part 1).

The faults that used to end a run with exit 2 were link errors of the keepalive PINGs the
sequencer sends while it waits for the camera: a pulled cable (pyserial's "device reports
readiness to read but returned no data", or EIO) and a reset banner while that PING was
pending. Each test here puts the fault exactly there, on the real pty simulator, and waits for
events, never for time.
"""

import pytest

from dome.camera import SimulatedCamera, simulated_leds
from dome.driver import Dome
from dome.errors import DomeDisconnectedError
from dome.recovery import LinkRecovery
from dome.schedule import FaultSchedule
from dome.session import Journal, new_session, read_journal
from dome.settings import CaptureSettings
from dome.simulator import Simulator
from dome.testing import wait_until

#: Resends before a timeout error: a starved simulator thread still answers within them.
RETRIES = 50


class Host(LinkRecovery):
    """The sequencer's link side on its own: a dome, settings, counts and a journal."""

    def __init__(self, dome, folder, **settings):
        self.dome = dome
        self.settings = CaptureSettings(reconnect_timeout_s=60.0, **settings)
        self.counts = {"recoveries": 0}
        self._journal = Journal(folder)
        self._lit_led = None


@pytest.mark.parametrize("kind", ["reset", "unplug"])
def test_a_fault_on_a_keepalive_ping_is_recovered_and_the_led_switched_on_again(tmp_path, kind):
    folder = new_session(tmp_path, leds=[1, 2, 3, 4])
    sim = Simulator(leds=4, boot_s=0.05, unplug_s=0.1)
    with sim as path, Dome.open(path, timeout=0.2, retries=RETRIES, ready_timeout=60) as dome:
        host = Host(dome, folder)
        dome.led_on(3, level=200)
        host._lit_led = 3
        sim.inject(kind)  # lands on the keepalive's PING
        host._keepalive()
        assert sim.counts() == {kind: 1}
        assert sim.firmware.lit == {3: 255}  # on again, at the run's level
        host._journal.close()
    events = [e["event"] for e in read_journal(folder)]
    assert events.count("link-error") == 1 and events.count("link-recovered") == 1


def test_a_cable_pulled_right_after_a_recovery_is_recovered_too(tmp_path):
    folder = new_session(tmp_path, leds=[1, 2])
    sim = Simulator(leds=2, boot_s=0.05, unplug_s=0.1)
    with sim as path, Dome.open(path, timeout=1.0, retries=RETRIES, ready_timeout=60) as dome:
        host = Host(dome, folder)
        for kind in ("reset", "none", "unplug"):  # PING: reset; HELLO: fine; ALLOFF: pulled
            sim.inject(kind)
        host._keepalive()
        assert sim.counts() == {"reset": 1, "unplug": 1} and sim.plugged
        host._journal.close()
    events = [e["event"] for e in read_journal(folder)]
    assert events.count("link-error") == 2 and events.count("link-recovered") == 1


def test_a_port_gone_for_longer_than_the_patience_is_final(tmp_path):
    folder = new_session(tmp_path, leds=[1, 2])
    sim = Simulator(leds=2)
    with sim as path, Dome.open(path, timeout=0.2, retries=RETRIES, ready_timeout=60) as dome:
        host = Host(dome, folder)
        host.settings = CaptureSettings(reconnect_timeout_s=0.3)
        sim.unplug(3600)
        wait_until(lambda: not sim.plugged, what="the simulator to pull the cable")  # its thread does it
        try:
            with pytest.raises(DomeDisconnectedError, match="gave up after 0.3 s"):
                host._keepalive()
        finally:
            host._journal.close()
            sim.replug()


def first_tries(log):
    return [(f["fault"], f["event"]) for f in log if f["event"].endswith("|try=0")]


def drive(seed):
    """A fixed command sequence; return the faults of the first tries (timing cannot touch them)."""
    sim = Simulator(leds=6, faults=["drop-reply", "garbage", "slow-reply"], seed=seed,
                    rates={"drop-reply": 0.2, "garbage": 0.2, "slow-reply": 0.1}, slow_s=0.3)
    with sim as path, Dome.open(path, timeout=0.2, retries=RETRIES, ready_timeout=60) as dome:
        for led in range(1, 5):
            dome.led_on(led)
            dome.shutter(pulse_ms=1)
            dome.led_off(led)
    return first_tries(sim.fault_log)


def test_the_same_seed_gives_the_dome_the_same_faults():
    first, again, other = drive(3), drive(3), drive(4)
    assert first and first == again
    assert other != first


def test_the_same_seed_gives_the_camera_the_same_faults(tmp_path):
    def shoot(seed, folder):
        rates = {"missed-shot": 0.3, "duplicate": 0.3, "late-file": 0.2}
        with SimulatedCamera(folder, leds=simulated_leds(4), size=(32, 32), seed=seed,
                             faults=list(rates), rates=rates, delay_s=(0, 0), late_s=0) as cam:
            for led in (1, 2, 2, 3, 4, 4, 1):
                cam.trigger({led: 255}, 1)
            cam.wait_idle(timeout=60)
        return [(f["fault"], f["shot"]) for f in cam.fault_log]

    first = shoot(5, tmp_path / "a")
    assert first and first == shoot(5, tmp_path / "b")


def test_a_schedule_draws_each_event_on_its_own():
    rates = {"reset": 0.3, "unplug": 0.3}
    events = [f"ON {i} 255|lit=|try=0" for i in range(40)]
    plain = FaultSchedule(1, rates).draws(events)
    shuffled = FaultSchedule(1, rates)
    shuffled.draws(["PING|lit=|try=0"] * 7)  # keepalives in between change nothing
    assert shuffled.draws(events) == plain and any(plain)
