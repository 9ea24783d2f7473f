"""``rtiflow capture``, ``rtiflow dome`` and ``rtiflow develop`` as an operator runs them."""

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from calib.profile import DomeProfile, add_profile_version
from flows.cli import main as rtiflow

ROOT = Path(__file__).resolve().parents[2]


def test_simulated_capture_then_develop(tmp_path, capsys):
    code = rtiflow(["capture", "--simulate", "--leds", "8", "--size", "64x48", "--dark",
                    "--faults", "drop-reply,duplicate,dead-led", "--seed", "3", "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    folder = Path(out.strip())
    assert code == 0 and folder.parent == tmp_path
    truth = json.loads((folder / "simulator.json").read_text())
    (dead,) = truth["dead_leds"]
    assert f"DEAD LEDs (no light, not kept): {dead}" in err and "complete" in err
    assert sorted(p.name for p in (folder / "raw").glob("led-*.dng")) == \
        [f"led-{i:03d}.dng" for i in range(1, 9) if i != dead]
    assert rtiflow(["develop", str(folder)]) == 0
    out, err = capsys.readouterr()
    assert out.strip() == str(folder / "developed") and "dark frame subtracted" in err
    assert len(list((folder / "developed").glob("led-*.png"))) == 7
    assert rtiflow(["capture", "--simulate", "--resume", str(folder)]) == 0  # nothing left to do
    assert "0 this run" in capsys.readouterr().err


@pytest.fixture
def simulated_dome(tmp_path):
    """``rtiflow dome simulate`` in a child process with its camera: (port, hot folder, profile)."""
    hot, profile = tmp_path / "hot", tmp_path / "profile.json"
    hot.mkdir()
    child = subprocess.Popen(
        [sys.executable, "-m", "flows", "dome", "simulate", "--leds", "6", "--hot-folder", str(hot),
         "--size", "160x120", "--profile-out", str(profile), "--duration", "3600"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    port = child.stdout.readline().strip()
    try:
        assert port, child.stderr.read()
        yield port, hot, profile
    finally:
        child.send_signal(signal.SIGTERM)
        _, err = child.communicate(timeout=120)  # an upper bound: it stops at once on SIGTERM
    assert child.returncode == 0 and "simulated dome stopped" in err
    assert not Path(port).exists()


def test_dome_commands_and_a_capture_on_the_port(simulated_dome, tmp_path, capsys):
    port, hot, profile = simulated_dome
    assert rtiflow(["dome", "ping", "--port", port]) == 0
    assert "RTIDOME-SIM firmware 1.0.0, 6 LEDs" in capsys.readouterr().out
    assert rtiflow(["dome", "on", "2", "--port", port, "--level", "30", "--hold", "0.2"]) == 0
    assert rtiflow(["dome", "off", "--port", port]) == 0
    assert rtiflow(["dome", "on", "7", "--port", port]) == 2
    assert "LED must be in 1..6" in capsys.readouterr().err
    out_dir = tmp_path / "captures"
    code = rtiflow(["capture", "--port", port, "--profile", str(profile), "--hot-folder", str(hot),
                    "--out", str(out_dir), "--dark", "--pulse-ms", "20", "--frame-timeout", "3",
                    "--object", "test tile", "--operator", "ci"])
    out, err = capsys.readouterr()
    assert code == 0, err
    folder = Path(out.strip())
    session = json.loads((folder / "session.json").read_text())
    assert session["state"] == "complete" and session["object"] == "test tile"
    assert session["settings"]["port"] == port and session["profile"]["version"] == 1
    assert session["leds"] == [1, 2, 3, 4, 5, 6]
    assert sorted(p.name for p in (folder / "raw").iterdir()) == \
        ["dark.dng"] + [f"led-{i:03d}.dng" for i in range(1, 7)]


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def write_profile(path: Path, leds) -> Path:
    """A calib dome profile (docs/dome-profile.md) with LEDs ``leds`` at the zenith."""
    add_profile_version(path, DomeProfile(leds=list(leds), directions=[[0, 0, 1]] * len(leds)))
    return path


@pytest.mark.parametrize("profile, message", [
    (None, "no such file"),
    ("{broken", "not valid JSON"),
    ('{"leds": [1, 2]}', "not a dome profile"),
])
def test_bad_profile_is_one_line_and_exit_2(tmp_path, capsys, profile, message):
    path = tmp_path / "profile.json"
    if profile is not None:
        path.write_text(profile)
    out = tmp_path / "captures"
    code = rtiflow(["capture", "--port", "loop://", "--profile", str(path), "--hot-folder",
                    str(tmp_path), "--out", str(out)])
    assert code == 2
    line = one_error_line(capsys)
    assert line.startswith("rtiflow capture: error: ") and message in line and str(path) in line
    assert not out.exists()  # nothing made


@pytest.mark.parametrize("port, message", [
    ("/dev/ttyNOSUCHDOME", "cannot open dome port /dev/ttyNOSUCHDOME"),
    ("loop://", "no dome answers the handshake on loop://"),
])
def test_unreachable_or_silent_port_is_one_line_and_exit_2(tmp_path, capsys, port, message):
    profile = write_profile(tmp_path / "p.json", [1, 2])
    out = tmp_path / "captures"
    code = rtiflow(["capture", "--port", port, "--profile", str(profile),
                    "--hot-folder", str(tmp_path), "--out", str(out)])
    assert code == 2 and message in one_error_line(capsys)
    assert not out.exists()


def test_profile_with_more_leds_than_the_dome(simulated_dome, tmp_path, capsys):
    port, hot, _ = simulated_dome
    big = write_profile(tmp_path / "big.json", [1, 2, 9])
    code = rtiflow(["capture", "--port", port, "--profile", str(big),
                    "--hot-folder", str(hot), "--out", str(tmp_path / "c")])
    assert code == 2 and "uses LED 9 but the dome" in one_error_line(capsys)
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize("args, message", [
    (["capture", "--simulate", "--faults", "meteor", "--out", "x"], "unknown kind meteor"),
    (["capture", "--simulate", "--size", "big", "--out", "x"], "--size: must be WIDTHxHEIGHT"),
    (["capture", "--port", "loop://"], "a capture needs --profile, --hot-folder, --out"),
    (["capture", "--resume", "/nonexistent/session"], "not a capture session folder"),
    (["develop", "/nonexistent/session"], "not a capture session folder"),
    (["develop", ".", "--wb", "1,x,1"], "--wb: must be numbers"),
    (["develop", ".", "--wb", "nan,1,1"], "--wb: must be 3 or 4 finite numbers"),
    (["develop", ".", "--wb", "inf,1,1"], "--wb: must be 3 or 4 finite numbers"),
    (["capture", "--simulate", "--session-id", "../x", "--out", "x"], "--session-id: must be one plain"),
    (["capture", "--simulate", "--size", "100000x100000", "--out", "x"], "--size: must be at most"),
    (["capture", "--simulate", "--leds", "0", "--out", "x"], "--leds: must be in 1..9999"),
    (["capture", "--port", "loop://", "--frame-timeout", "inf"], "--frame-timeout: "),
    (["dome", "on", "1", "--port", "loop://", "--hold", "inf"], "--hold: must be"),
])
def test_bad_arguments_are_one_line_and_exit_2(args, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert rtiflow(args) == 2 and message in one_error_line(capsys)
    assert list(tmp_path.iterdir()) == []  # checked before anything is made
