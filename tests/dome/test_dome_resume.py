"""Crash and resume: kill -9 at a random step, then --resume shoots exactly what is missing."""

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dome.capture import SimulationConfig, resume_session, simulate_capture
from dome.errors import CaptureError
from dome.session import read_journal, session_progress
from dome.testing import check_simulated_session
from flows.cli import main as rtiflow

ROOT = Path(__file__).resolve().parents[2]
LEDS = 12


def journal_lines(folder: Path) -> int:
    try:
        return (folder / "journal.jsonl").read_bytes().count(b"\n")
    except FileNotFoundError:
        return 0


def kill_mid_capture(out: Path, kill_after_lines: int, *, faults: str = "") -> Path:
    """Start ``rtiflow capture --simulate`` in a child process; SIGKILL it at a journal line."""
    cmd = [sys.executable, "-m", "flows", "capture", "--simulate", "--leds", str(LEDS),
           "--size", "160x120", "--seed", "4", "--dark", "--out", str(out)]
    if faults:
        cmd += ["--faults", faults]
    child = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    try:
        folder = Path(child.stdout.readline().decode().strip())  # printed as soon as it exists
        deadline = time.monotonic() + 60
        while journal_lines(folder) < kill_after_lines and child.poll() is None:
            assert time.monotonic() < deadline, "the child capture made no progress"
            time.sleep(0.005)
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.wait(timeout=10)
        child.stdout.close()
    for event in read_journal(folder):  # the killed child could not remove its pty folder
        if event["event"] == "run-start":
            shutil.rmtree(Path(event["port"]).parent, ignore_errors=True)
    return folder


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_kill_at_a_random_step_then_resume(tmp_path, seed, capsys):
    kill_at = random.Random(seed).randint(8, 140)  # a clean 12-LED run writes about 170 lines
    folder = kill_mid_capture(tmp_path, kill_at, faults="drop-reply,missed-shot" if seed == 3 else "")
    before = session_progress(folder)
    assert json.loads((folder / "session.json").read_text())["state"] in ("new", "capturing")
    assert rtiflow(["capture", "--simulate", "--resume", str(folder)]) == 0
    assert capsys.readouterr().out.strip() == str(folder)
    events = read_journal(folder)
    kept = [e["led"] for e in events if e["event"] == "frame"]
    assert sorted(kept) == list(range(1, LEDS + 1)), f"killed after {kill_at} lines: {kept}"  # once each
    starts = [i for i, e in enumerate(events) if e["event"] == "run-start"]
    assert len(starts) == 2 and events[starts[1]]["done"] == sorted(before.done)
    resumed_on = {int(e["line"].split()[2]) for e in events[starts[1]:]
                  if e["event"] == "cmd" and e["kind"] == "sent" and " ON " in e["line"]}
    assert not resumed_on & set(before.done), "a frame kept before the kill was shot again"
    checks = check_simulated_session(folder)
    assert len(checks) == LEDS and all(c.identified == c.led and c.error_px <= 1.5 for c in checks)
    assert (folder / "raw" / "dark.dng").exists() and not list((folder / "raw").glob(".*"))
    assert json.loads((folder / "session.json").read_text())["state"] == "complete"


CONFIG = SimulationConfig(camera_delay_s=(0.03, 0.06), reply_timeout_s=0.15, settle_s=0.05)
SETTINGS = CONFIG.capture_settings(frame_timeout_s=0.5, drain_s=0.9, expected_size=(64, 48))


def test_crash_between_rename_and_journal_adopts_the_frame(tmp_path):
    result = simulate_capture(tmp_path, leds=5, size=(64, 48), config=CONFIG, settings=SETTINGS)
    folder = result.session_dir
    lines = (folder / "journal.jsonl").read_text().splitlines()
    last_frame = max(i for i, line in enumerate(lines) if '"event":"frame"' in line)
    (folder / "journal.jsonl").write_text("\n".join(lines[:last_frame]) + "\n")  # the crash
    progress = session_progress(folder)
    assert list(progress.unjournaled) == [5] and progress.missing == []
    again = simulate_capture(session_dir=folder)
    assert again.state == "complete" and again.captured == [] and again.counts["shots"] == 0
    adopted = [e for e in read_journal(folder) if e["event"] == "frame" and e.get("adopted")]
    assert [e["led"] for e in adopted] == [5]


def test_resuming_a_complete_session_shoots_nothing_and_keeps_every_byte(tmp_path):
    result = simulate_capture(tmp_path, leds=4, size=(64, 48), config=CONFIG, settings=SETTINGS)
    raw = {p.name: p.read_bytes() for p in (result.session_dir / "raw").iterdir()}
    again = simulate_capture(session_dir=result.session_dir)
    assert again.state == "complete" and again.counts["shots"] == 0
    assert {p.name: p.read_bytes() for p in (result.session_dir / "raw").iterdir()} == raw


def test_a_kept_frame_is_never_overwritten(tmp_path):
    from dome.sequencer import CaptureSequencer
    from dome.testing import expected_exchange

    result = simulate_capture(tmp_path, leds=2, size=(64, 48), config=CONFIG, settings=SETTINGS)
    (tmp_path / "hot2").mkdir()
    with expected_exchange([], n_leds=2) as dome:
        sequencer = CaptureSequencer(dome, tmp_path / "hot2", result.session_dir)
        with pytest.raises(CaptureError, match="never overwritten"):
            sequencer._store("led-001.dng", b"other bytes")
    assert (result.session_dir / "raw" / "led-001.dng").read_bytes() != b"other bytes"
    assert not list((result.session_dir / "raw").glob(".*"))


def raw_mean(path) -> float:
    import rawpy

    with rawpy.imread(str(path)) as raw:
        black = np.asarray(raw.black_level_per_channel, float)[raw.raw_colors_visible]
        return float((raw.raw_image_visible - black).mean())


def test_frames_shot_after_a_resume_match_a_fresh_sessions(tmp_path):
    fresh = simulate_capture(tmp_path / "a", leds=4, size=(96, 64), seed=7)
    resumed = simulate_capture(tmp_path / "b", leds=4, size=(96, 64), seed=7)
    assert fresh.state == resumed.state == "complete"
    for led in (3, 4):  # as if the first run had stopped after LED 2
        (resumed.session_dir / "raw" / f"led-{led:03d}.dng").unlink()
    again = resume_session(resumed.session_dir)
    assert again.state == "complete" and again.captured == [3, 4]
    truth = json.loads((resumed.session_dir / "simulator.json").read_text())
    for led in (1, 2, 3, 4):
        a = raw_mean(fresh.session_dir / "raw" / f"led-{led:03d}.dng")
        b = raw_mean(resumed.session_dir / "raw" / f"led-{led:03d}.dng")
        assert abs(b / a - 1) < 1e-3, (led, b / a)  # noise only; was 0.7 % dimmer
    assert truth["seed"] == 7
    checks = check_simulated_session(resumed.session_dir)
    assert all(c.identified == c.led for c in checks)
