"""Controller-driven runs: the rti-v1 sketch's ``<5,ms>`` on its pty simulator, files matched by image.

Every session is the real pty simulator running the sketch's run on its own timer, the
simulated camera writing real DNGs into the hot folder, and :class:`dome.autorun.ControllerRun`
matching them. The faults come from the seed; what each test expects is computed from the same
hash the simulator draws from (:func:`dome.schedule.uniform`), never read back from the run.
Frames are checked against the ground truth from their image (the sphere highlights). Nothing
waits for a fixed time, and no assertion is about speed.
"""

import json

import pytest

from dome.autorun_sim import simulate_controller_run
from dome.schedule import uniform
from dome.testing import check_simulated_session
from flows.cli import main

LEDS, SIZE, EXPOSURE_MS = 8, (160, 120), 20


def _journal(folder) -> list[dict]:
    return [json.loads(line) for line in (folder / "journal.jsonl").read_text().splitlines()]


def _all_frames_show_their_led(result) -> None:
    assert sorted(result.frames) == list(range(1, LEDS + 1)), result.summary()
    checks = check_simulated_session(result.session_dir)
    assert len(checks) == LEDS
    assert [(c.led, c.identified) for c in checks if c.identified != c.led or c.error_px > 1.5] == []


def test_files_arriving_out_of_order_still_go_to_their_leds(tmp_path):
    result = simulate_controller_run(tmp_path, leds=LEDS, size=SIZE, seed=5, faults=["reorder"],
                                     exposure_ms=EXPOSURE_MS)
    assert result.state == "complete", result.summary()
    _all_frames_show_their_led(result)
    frames = [e for e in _journal(result.session_dir) if e["event"] == "frame"]
    # the transfer really shuffled them: by arrival alone some frame would have the wrong LED
    assert any(e["arrival"] != e["slot"] for e in frames), [(e["led"], e["arrival"]) for e in frames]
    assert result.counts["reordered"] >= 1 and result.counts["reshoots"] == 0


def test_a_missed_shot_is_detected_and_its_led_reshot_alone(tmp_path):
    seed, rate = 2, 0.3
    # the camera draws per shot, keyed by the light and how often it was shot (dome.camera)
    missed = [led for led in range(1, LEDS + 1)
              if uniform(seed, "missed-shot", f"shot|lit={led}:255", 1) < rate]
    assert missed, "pick a seed that misses a shot"
    result = simulate_controller_run(tmp_path, leds=LEDS, size=SIZE, seed=seed,
                                     faults=["missed-shot"], rates={"missed-shot": rate},
                                     exposure_ms=EXPOSURE_MS)
    assert result.state == "complete", result.summary()
    _all_frames_show_their_led(result)
    journal = _journal(result.session_dir)
    reshot = sorted({e["led"] for e in journal if e["event"] == "shot" and e.get("mode") == "reshoot"})
    assert reshot == missed
    sent = [e["line"] for e in journal if e["event"] == "cmd" and e["kind"] == "sent"]
    for led in missed:  # each alone: <3,n> then <6>
        i = sent.index(f"<3,{led - 1}>")
        assert sent[i + 1] == "<6>"
    kept = {e["led"]: e["matched"] for e in journal if e["event"] == "frame"}
    assert {led for led, how in kept.items() if how == "reshoot"} == set(missed)
    assert sent.count("<5,20>") == 1  # the run itself is never sent twice


def test_an_extra_frame_is_reported_and_never_used(tmp_path):
    seed, rate = 6, 0.3
    doubled = [slot + 1 for slot in range(LEDS) if uniform(seed, "double-shot", 1, slot) < rate]
    assert doubled, "pick a seed that doubles a shot"
    result = simulate_controller_run(tmp_path, leds=LEDS, size=SIZE, seed=seed,
                                     faults=["double-shot"], rates={"double-shot": rate},
                                     exposure_ms=EXPOSURE_MS)
    assert result.state == "complete", result.summary()
    _all_frames_show_their_led(result)
    assert result.counts["extras"] == len(doubled) and result.counts["reshoots"] == 0
    extras = [e for e in _journal(result.session_dir) if e["event"] == "file-extra"]
    assert sorted(e["led"] for e in extras) == doubled
    for e in extras:  # set aside, not a frame: its bytes are no kept frame's
        assert (result.session_dir / e["quarantined"]).is_file()
        assert e["sha256"] not in {r["sha256"] for r in _journal(result.session_dir)
                                   if r["event"] == "frame"}


@pytest.mark.parametrize("argv, option", [
    (["--dialect", "rtipy"], "--controller-run"),
    (["--dialect", "rti-v1", "--run-exposure-ms", "40000"], "--run-exposure-ms"),
    (["--dialect", "rti-v1", "--faults", "reorder,bogus"], "--faults"),
])
def test_a_bad_controller_run_option_is_one_line_and_exit_2(tmp_path, capsys, argv, option):
    code = main(["capture", "--simulate", "--controller-run", "--out", str(tmp_path), *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and option in err[0], err
    assert not list(tmp_path.iterdir())  # refused before anything was made


def test_the_command_line_runs_a_controller_run_on_the_simulator(tmp_path, capsys):
    code = main(["capture", "--simulate", "--dialect", "rti-v1", "--controller-run", "--leds",
                 str(LEDS), "--run-exposure-ms", str(EXPOSURE_MS), "--faults", "jitter,reorder",
                 "--seed", "3", "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    folder = tmp_path / out.strip().splitlines()[0].split("/")[-1]
    assert code == 0, err
    assert err.strip().splitlines()[-1].startswith(f"controller run: {LEDS} of {LEDS} LEDs verified")
    data = json.loads((folder / "session.json").read_text())
    assert data["state"] == "complete" and data["settings"]["controller_run"]["faults"] == [
        "jitter", "reorder"]
    assert [c.led for c in check_simulated_session(folder) if c.identified != c.led] == []
