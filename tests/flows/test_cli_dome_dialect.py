"""``rtiflow dome ping --dialect`` and ``rtiflow capture --simulate --dialect`` as an operator runs them.

Each dome is its dialect's firmware simulator on a real pty, in this process; the command line
is the real one (``flows.cli.main``).
"""

from pathlib import Path

import pytest

from dome.simulator import Simulator
from flows.cli import main as rtiflow


@pytest.mark.parametrize("dialect, model", [("rti-v1", "RTI v1.0"), ("usbio24", "USB I/O 24R1")])
def test_ping_identifies_a_dome_of_another_dialect(dialect, model, capsys):
    with Simulator(leds=8, dialect=dialect, boot_s=0.05) as path:
        code = rtiflow(["dome", "ping", "--dialect", dialect, "--port", path])
    out, err = capsys.readouterr()
    assert code == 0 and out.startswith(f"{model} firmware") and f"dialect {dialect}" in out


def test_ping_with_the_wrong_dialect_is_one_error_line_naming_the_port(capsys):
    with Simulator(leds=8, boot_s=0.05) as path:  # an rtidome answers nothing to "?"
        code = rtiflow(["dome", "ping", "--dialect", "usbio24", "--port", path])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and path in err and "handshake" in err


def test_a_dome_without_a_shutter_cable_needs_a_trigger_command(tmp_path, capsys):
    profile = tmp_path / "profile.json"
    assert rtiflow(["dome", "simulate", "--leds", "4", "--profile-out", str(profile),
                    "--duration", "0.01"]) == 0
    hot = tmp_path / "hot"
    hot.mkdir()
    with Simulator(leds=4, dialect="usbio24", boot_s=0.05) as path:
        code = rtiflow(["capture", "--port", path, "--dialect", "usbio24", "--profile",
                        str(profile), "--hot-folder", str(hot), "--out", str(tmp_path / "caps")])
    err = capsys.readouterr().err
    assert code == 2 and "--trigger-command" in err and "no shutter cable" in err
    assert not (tmp_path / "caps").exists()  # nothing half-made


def test_a_simulated_capture_in_the_relay_boards_dialect(tmp_path, capsys):
    code = rtiflow(["capture", "--simulate", "--dialect", "usbio24", "--leds", "3", "--size",
                    "64x48", "--faults", "reset,missed-shot", "--seed", "2", "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    folder = Path(out.strip())
    assert code == 0 and "complete; 3 frames" in err
    assert sorted(p.name for p in (folder / "raw").glob("led-*")) == \
        ["led-001.dng", "led-002.dng", "led-003.dng"]
