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
        child.wait(timeout=60)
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
# no faults: every file comes; the frame timeout is only an upper bound (a loaded machine)
SETTINGS = CONFIG.capture_settings(frame_timeout_s=60.0, drain_s=0.9, expected_size=(64, 48))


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
    raw = _files(result.session_dir / "raw")  # raw/rejected/ too, when a loaded run set a frame aside
    again = simulate_capture(session_dir=result.session_dir)
    assert again.state == "complete" and again.counts["shots"] == 0
    assert _files(result.session_dir / "raw") == raw


def _files(folder):
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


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


@pytest.fixture(scope="module")
def killed_mid_record(tmp_path_factory):
    """A real session's journal as a kill mid-append of its last frame record leaves it.

    Returns ``(folder, prefix, record, led)``: the journal's bytes before that record, the
    record's line (newline included) and its LED; raw/ holds the frame (it is stored first).
    """
    result = simulate_capture(tmp_path_factory.mktemp("torn"), leds=3, size=(64, 48),
                              config=CONFIG, settings=SETTINGS)
    folder = result.session_dir
    data = (folder / "journal.jsonl").read_bytes()
    start = data.rindex(b'{"t"', 0, data.rindex(b'"event":"frame"'))
    end = data.index(b"\n", start) + 1
    led = json.loads(data[start:end])["led"]
    return folder, data[:start], data[start:end], led


def test_a_kill_at_every_byte_of_a_record_leaves_a_journal_that_opens_and_reads(
        tmp_path, killed_mid_record):
    from dome.session import Journal, journal_records

    source, prefix, record, led = killed_mid_record
    folder = tmp_path / "s"
    shutil.copytree(source, folder)
    before = [e["event"] for e in read_journal(source)][: prefix.count(b"\n")]
    for k in range(len(record) + 1):  # the kill lands after k bytes of the record
        for torn in folder.glob("journal.jsonl.torn-*"):
            torn.unlink()
        (folder / "journal.jsonl").write_bytes(prefix + record[:k])
        whole = k >= len(record) - 1  # the record is all there (its newline may be missing)
        with Journal(folder) as journal:
            journal.append("probe", k=k)
        data = (folder / "journal.jsonl").read_bytes()
        assert data.endswith(b"\n") and data.startswith(prefix), k
        events = [e for _, e in journal_records(folder)]  # every line a record, none skipped
        assert len(events) == data.count(b"\n"), k
        names = [e["event"] for e in events]
        torn_files = sorted(folder.glob("journal.jsonl.torn-*"))
        if whole or k == 0:
            assert torn_files == [] and names == before + ["frame"] * whole + ["probe"], k
        else:
            assert [p.name for p in torn_files] == ["journal.jsonl.torn-1"], k
            assert torn_files[0].read_bytes() == record[:k], k  # the torn bytes are kept
            assert names == before + ["journal-repaired", "probe"], k
            assert events[-2]["torn_file"] == "journal.jsonl.torn-1" and events[-2]["bytes"] == k
        progress = session_progress(folder)
        assert (led in progress.done) == whole and (led in progress.unjournaled) == (not whole), k
        assert progress.missing == [] and progress.changed == {}


@pytest.mark.parametrize("where", ["start", "one byte", "middle", "all but the newline", "whole"])
def test_a_session_killed_mid_record_resumes(tmp_path, killed_mid_record, where):
    source, prefix, record, led = killed_mid_record
    k = {"start": 0, "one byte": 1, "middle": len(record) // 2,
         "all but the newline": len(record) - 1, "whole": len(record)}[where]
    folder = tmp_path / "s"
    shutil.copytree(source, folder)
    (folder / "journal.jsonl").write_bytes(prefix + record[:k])
    frames = {p.name: p.read_bytes() for p in (folder / "raw").glob("led-*")}
    result = simulate_capture(session_dir=folder)
    assert result.state == "complete" and result.counts["shots"] == 0 and result.captured == []
    assert {p.name: p.read_bytes() for p in (folder / "raw").glob("led-*")} == frames
    events = read_journal(folder)  # reads cleanly after the resume
    adopted = [e["led"] for e in events if e["event"] == "frame" and e.get("adopted")]
    assert adopted == ([] if k >= len(record) - 1 else [led])
    torn = sorted(p.name for p in folder.glob("journal.jsonl.torn-*"))
    assert torn == ([] if k in (0, len(record) - 1, len(record)) else ["journal.jsonl.torn-1"])
    if torn:
        assert (folder / torn[0]).read_bytes() == record[:k]
    assert simulate_capture(session_dir=folder).state == "complete"  # and again
    assert read_journal(folder)[-1]["event"] == "run-end"
