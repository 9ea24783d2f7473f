"""The fault matrix: whole sessions on the pty simulator and the simulated camera.

Every session must end with exactly one correct frame per LED — correct as proven by the image
itself: the highlights on both chrome spheres sit where the LED's position in simulator.json
puts them, and nearer to that LED's prediction than to any other LED's. A dead LED is the one
exception: named, never kept. Sizes are small (12 LEDs, 160x120); the bigger matrix is in
benchmarks/bench_dome_faults.py.
"""

import collections
import dataclasses
import json

import pytest

from dome.capture import ALL_FAULTS, SimulationConfig, simulate_capture
from dome.session import load_session, read_journal
from dome.testing import check_simulated_session

LEDS = 12
CONFIG = SimulationConfig(camera_delay_s=(0.03, 0.08), late_s=0.6, boot_s=0.1, slow_s=0.4,
                          unplug_s=0.3, reply_timeout_s=0.15, settle_s=0.05)
# a late file comes at most ~0.7 s after its shot; drain_s leaves a margin above that
SETTINGS = CONFIG.capture_settings(frame_timeout_s=0.5, drain_s=1.0, expected_size=(160, 120))
#: Rates high enough that each fault alone shows up in a 12-LED session.
RATES = {"drop-reply": 0.12, "garbage": 0.12, "slow-reply": 0.08, "reset": 0.05, "unplug": 0.04,
         "missed-shot": 0.15, "duplicate": 0.25, "late-file": 0.15, "truncated": 0.15}


def run(tmp_path, faults, seed, *, dark=False, rates=RATES):
    return simulate_capture(tmp_path, leds=LEDS, size=(160, 120), faults=faults, seed=seed,
                            rates=rates, dark=dark, config=CONFIG, settings=SETTINGS)


def check_session(result):
    """Assert the session holds exactly one correct frame per live LED; return the counts."""
    folder = result.session_dir
    truth = json.loads((folder / "simulator.json").read_text())
    dead = truth["dead_leds"]
    assert result.state == "complete", result.summary()
    assert result.dead == dead and result.missing == []
    assert sorted(result.frames) == [i for i in range(1, LEDS + 1) if i not in dead]
    checks = check_simulated_session(folder)
    assert [c.led for c in checks] == sorted(result.frames)
    wrong = [c for c in checks if c.identified != c.led or c.error_px > 1.5]
    assert not wrong, f"frames that do not show their LED: {wrong}"
    events = read_journal(folder)
    kept = [e for e in events if e["event"] == "frame"]
    assert sorted(e["led"] for e in kept) == sorted(result.frames)  # once each, none twice
    assert len({e["sha256"] for e in kept}) == len(kept)
    assert sorted(p.name for p in (folder / "raw").glob("led-*")) == \
        [f"led-{i:03d}.dng" for i in sorted(result.frames)]
    data = load_session(folder)
    assert data["state"] == "complete" and data["dead_leds"] == dead
    assert [f["led"] for f in data["frames"]] == sorted(result.frames)
    sent = [e["line"] for e in events if e["event"] == "cmd" and e["kind"] == "sent"]
    assert sent and all(line.split()[1] in ("HELLO", "WATCHDOG", "ON", "OFF", "ALLOFF", "SHUTTER",
                                            "STATUS", "PING") for line in sent)
    return collections.Counter({k: v for k, v in result.counts.items()})


@pytest.mark.parametrize("fault", ALL_FAULTS)
def test_each_fault_alone(tmp_path, fault):
    result = run(tmp_path, [fault], seed=11)
    counts = check_session(result)
    if fault == "dead-led":
        assert len(result.dead) == 1 and f"DEAD LEDs (no light, not kept): {result.dead[0]}" in result.summary()
        evidence = sorted(p.name for p in (result.session_dir / "raw" / "rejected").iterdir())
        assert evidence == [f"led-{result.dead[0]:03d}.dark-1.dng", f"led-{result.dead[0]:03d}.dark-2.dng"]
    else:
        assert counts[f"fault:{fault}"] >= 1, f"{fault} never happened: {dict(counts)}"
    if fault in ("duplicate",):
        assert counts["duplicates"] >= 1
    if fault in ("truncated",):
        assert counts["rejected"] >= 1
    if fault in ("missed-shot", "late-file"):
        assert counts["reshoots"] >= 1


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_all_faults_mixed(tmp_path, seed):
    result = run(tmp_path, list(ALL_FAULTS), seed=seed, dark=True, rates=None)  # default rates
    counts = check_session(result)
    assert result.dark_frame == "raw/dark.dng"
    dark = [e for e in read_journal(result.session_dir) if e["event"] == "dark-frame"]
    assert len(dark) == 1 and dark[0]["signal"] < SETTINGS.min_signal
    injected = sum(v for k, v in counts.items() if k.startswith("fault:"))
    assert injected >= 5, dict(counts)


def test_a_session_without_faults_shoots_each_led_once(tmp_path):
    # no fault: every file and every reply comes, however loaded the machine; the frame and reply
    # timeouts and the watchdog are only bounds (a starved simulator thread must not look like a fault)
    patient = CONFIG.capture_settings(frame_timeout_s=60.0, drain_s=1.0, expected_size=(160, 120),
                                      watchdog_ms=30000)
    result = simulate_capture(tmp_path, leds=LEDS, size=(160, 120), seed=0,
                              config=dataclasses.replace(CONFIG, reply_timeout_s=10.0), settings=patient)
    counts = check_session(result)
    assert counts["shots"] == LEDS and counts["reshoots"] == counts["recoveries"] == 0
    events = read_journal(result.session_dir)
    shutters = [e for e in events if e["event"] == "cmd" and e["kind"] == "sent" and " SHUTTER " in e["line"]]
    assert len(shutters) == LEDS
    # every frame is journaled between its LED's ON and OFF
    order = [(e["event"], e.get("line", e.get("led"))) for e in events if e["event"] in ("cmd", "frame")]
    for led in range(1, LEDS + 1):
        on = next(i for i, (k, v) in enumerate(order) if k == "cmd" and isinstance(v, str) and v.endswith(f" ON {led} 255"))
        off = next(i for i, (k, v) in enumerate(order) if k == "cmd" and isinstance(v, str) and v.endswith(f" OFF {led}"))
        frame = next(i for i, (k, v) in enumerate(order) if k == "frame" and v == led)
        assert on < frame < off


def test_a_camera_slower_than_the_frame_timeout_never_mislabels_a_frame(tmp_path):
    # every file comes 0.3-0.9 s after its shot, the sequencer is told to wait only 0.25 s: it
    # reshoots, and the late files of those reshoots must never be taken for the next LED's
    slow = SimulationConfig(camera_delay_s=(0.3, 0.9), boot_s=0.1, reply_timeout_s=0.15,
                            settle_s=0.05)
    settings = slow.capture_settings(frame_timeout_s=0.25, drain_s=0.3, expected_size=(160, 120))
    result = simulate_capture(tmp_path, leds=LEDS, size=(160, 120), seed=5, config=slow,
                              settings=settings)
    counts = check_session(result)  # every kept frame's highlights are its own LED's
    assert counts["reshoots"] > 0 and counts["extras"] > 0, dict(counts)
    events = read_journal(result.session_dir)
    extras = [e for e in events if e["event"] == "file-extra"]
    assert len(extras) == counts["extras"]
    quarantined = sorted(p.name for p in (result.session_dir / "raw" / "rejected").iterdir())
    assert quarantined == sorted(e["quarantined"].rsplit("/", 1)[1] for e in extras)
    # each late file showed the LED it was journaled under, not the one shot next
    for e in extras:
        assert e["quarantined"].split("/")[-1].startswith(f"led-{e['led']:03d}.late-")


def test_the_simulation_waits_longer_for_a_camera_that_renders_slowly(tmp_path):
    result = simulate_capture(tmp_path, leds=2, size=(320, 240), seed=1)
    recorded = load_session(result.session_dir)["settings"]
    render_s = recorded["render_s"]
    assert render_s > 0
    capture = recorded["capture"]
    assert capture["frame_timeout_s"] >= 0.7 + 2 * render_s - 5e-3  # both rounded to ms
    assert capture["drain_s"] >= 1.6 + 2 * render_s - 5e-3
    assert result.state == "complete"  # (whether a reshoot was needed depends on the machine's load)


@pytest.mark.parametrize("kwargs, message", [
    ({"size": (100000, 100000)}, "at most 8192 a side"),
    ({"size": (4096, 4096)}, "4194304 pixels"),
    ({"size": (63, 48)}, "even and at least 32x32"),
    ({"leds": 0}, "leds must be an integer in 1..9999"),
    ({"seed": -1}, "seed must be an integer in 0.."),
    ({"faults": ["meteor"]}, "faults must be among"),
    ({"rates": {"garbage": float("nan")}}, "rates must map fault kinds to probabilities"),
    ({"rates": {"garbage": 2.0}}, "rates must map"),
])
def test_bad_simulation_options_make_nothing(tmp_path, kwargs, message):
    with pytest.raises(ValueError, match=message):
        simulate_capture(tmp_path / "captures", **kwargs)
    assert not (tmp_path / "captures").exists()


@pytest.mark.parametrize("field, value", [("late_s", float("nan")), ("slow_s", float("inf")),
                                          ("boot_s", -1.0), ("reply_timeout_s", 0.0),
                                          ("camera_delay_s", (0.5, 0.1)), ("settle_s", "0.1")])
def test_simulation_timings_are_finite_and_in_range(field, value):
    with pytest.raises(ValueError, match=field):
        SimulationConfig(**{field: value})
    with pytest.raises(ValueError, match="unknown key 'meteor'"):
        SimulationConfig.from_json({"meteor": 1})
    assert SimulationConfig.from_json({"camera_delay_s": [0.1, 0.2]}).camera_delay_s == (0.1, 0.2)
