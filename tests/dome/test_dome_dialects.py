"""The open controllers' dialects: each codec against its own firmware simulator on a real pty.

Every test talks to the simulator through the real driver and pyserial, and waits for events
(a reply, the LED state the simulated firmware holds, a file), never for time. Sessions are
small (few LEDs, 160x120) and end with one verified frame per LED, checked from the image.
"""

import json

import pytest

from dome.capture import simulate_capture
from dome.driver import Dome
from dome.errors import DomeResetError
from dome.simulator import Simulator
from dome.testing import check_simulated_session, wait_until

DIALECTS = ["rtipy", "rti-v1", "usbio24"]
#: Resends before a timeout error: a starved simulator thread still answers within them.
RETRIES = 50
#: rtipy's sketch reads a command after 1 s of silence; its model here after 0.2 s (the host
#: still allows the real second: it only waits for the echo, which then comes sooner)
OPTIONS = {"rtipy": {"read_timeout_s": 0.2}}
MODELS = {"rtipy": "RTIPy", "rti-v1": "RTI v1.0", "usbio24": "USB I/O 24R1"}


@pytest.mark.parametrize("dialect", DIALECTS)
def test_each_codec_drives_its_own_firmware(dialect):
    sim = Simulator(leds=8, dialect=dialect, boot_s=0.05, dialect_options=OPTIONS.get(dialect))
    with sim as path, Dome.open(path, codec=dialect, timeout=0.3, retries=RETRIES,
                                ready_timeout=60) as dome:
        assert dome.info.model == MODELS[dialect]
        assert ("shutter" in dome.capabilities) == (dialect == "rti-v1")
        dome.led_on(5)
        assert sim.emitting() == {5: 255}  # set when the driver's ON returns: acknowledged
        dome.led_off(5)
        if dialect == "rtipy":  # no OFF: the LED goes off by itself after its hold
            wait_until(lambda: not sim.emitting(), what="the LED's hold to end")
        assert sim.emitting() == {}
        if dialect == "rti-v1":
            dome.led_on(2)
            assert dome.shutter() == -1 and sim.firmware.shots == 1  # replied after the pulse


def test_rti_v1_boots_with_every_led_on_and_the_recovery_switches_them_off():
    sim = Simulator(leds=8, dialect="rti-v1", boot_s=0.1)
    with sim as path, Dome.open(path, codec="rti-v1", timeout=0.3, retries=RETRIES,
                                ready_timeout=60) as dome:
        assert sim.emitting() == {}  # the handshake is <0>: the boot's lights are off again
        sim.inject("reset")
        with pytest.raises(DomeResetError):  # the banner comes while <3,4> is resent
            dome.led_on(4)
        wait_until(lambda: len(sim.emitting()) == 8, what="the sketch's boot lighting every LED")
        dome.recover(timeout=60)
        dome.all_off()
        assert sim.emitting() == {}


def test_rtipy_glues_commands_sent_within_its_read_timeout():
    sim = Simulator(leds=8, dialect="rtipy", boot_s=0.0, dialect_options={"read_timeout_s": 0.2})
    with sim as path, Dome.open(path, codec="rtipy", timeout=0.3, retries=RETRIES,
                                ready_timeout=60) as dome:
        dome._transport.write(b"T,4,0,1T,5,0,1")  # two commands at once, as a careless host
        wait_until(lambda: sim.emitting(), what="the first LED")
        assert sim.emitting() == {2: 255}  # column 4, row 0: the second command is lost
        wait_until(lambda: not sim.emitting(), what="the LED's hold to end")
        dome.led_on(3)  # the driver waits for the echo, then leaves the firmware alone
        assert sim.emitting() == {3: 255}


@pytest.mark.parametrize("dialect", DIALECTS)
def test_a_session_with_mixed_faults_ends_with_one_verified_frame_per_led(tmp_path, dialect):
    leds = {"rtipy": 3, "rti-v1": 4}.get(dialect, 6)  # rtipy: ~1.3 s an LED, rti-v1: 0.55 s a shot
    # the link's faults, each in the dialect's own way, and a missed shot (the camera's other
    # faults are the same for every dialect: tests/dome/test_dome_sequencer.py)
    faults = ["drop-reply", "garbage", "reset", "unplug", "missed-shot"]
    result = simulate_capture(tmp_path, leds=leds, size=(160, 120), faults=faults, seed=3,
                              dialect=dialect, dialect_options=OPTIONS.get(dialect),
                              rates={"drop-reply": 0.15, "garbage": 0.15, "reset": 0.08,
                                     "unplug": 0.05, "missed-shot": 0.2})
    assert result.state == "complete", result.summary()
    assert sorted(result.frames) == list(range(1, leds + 1)) and not result.dead
    checks = check_simulated_session(result.session_dir)
    assert [c.led for c in checks if c.identified != c.led or c.error_px > 1.5] == []
    data = json.loads((result.session_dir / "session.json").read_text())
    assert data["settings"]["simulate"]["dialect"] == dialect
    assert sum(v for k, v in result.counts.items() if k.startswith("fault:")) >= 1
