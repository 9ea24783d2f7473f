"""recalibrate: new lights for a capture or a dome profile, republished, old versions kept."""

from __future__ import annotations

import json

import numpy as np
import pytest

from formats.lp import read_lp
from calib.profile import DomeProfile, add_profile_version, profile_versions
from dome.camera import simulated_leds
from dome.capture import simulate_capture
from flows.batch import process_pending
from flows.fingerprint import pending
from flows.recalibrate import recalibrate
from flows.settings import PipelineSettings

pytestmark = pytest.mark.usefixtures("prefect_server")

LEDS = 12


def versions(site, name) -> list[str]:
    return sorted(p.name for p in (site / "_versions" / name).iterdir())


def test_recalibrating_a_capture_keeps_the_old_lights_and_page(tmp_path):
    captures, site = tmp_path / "captures", tmp_path / "site"
    settings = PipelineSettings(method="ptm")
    simulate_capture(captures, leds=LEDS, size=(160, 120), seed=31, session_id="coin")
    process_pending(str(captures), str(site), settings)
    session = captures / "coin"
    old_lights = (session / "lights.lp").read_text()

    truth = json.loads((session / "simulator.json").read_text())
    by_hand = [(*s["center_rc"], s["radius_px"]) for s in truth["spheres"]]
    result = recalibrate(str(session), spheres=by_hand)

    assert result["republished"] == {"coin": str(site / "coin" / "index.html")}
    change = result["light_change"]  # the same spheres, found or given: the lights barely move
    assert change["count"] == len(read_lp(session / "lights.lp").names) and change["worst"].startswith("led-")
    assert 0 <= change["mean_deg"] <= change["max_deg"] < 1.0
    assert (session / "calib-history" / "001" / "lights.lp").read_text() == old_lights
    calib = json.loads((session / "calib.json").read_text())
    assert all("user" in s["source"] for s in calib["spheres"])
    assert versions(site, "coin") == ["v0001", "v0002"]
    # the new record matches: a batch pass with the same settings has nothing to do
    assert [c.reason for c in pending(captures, settings, site_dir=site)] == ["up to date"]


def test_recalibrating_a_profile_republishes_its_users(tmp_path):
    captures, site = tmp_path / "captures", tmp_path / "site"
    profile = tmp_path / "dome.json"
    positions = simulated_leds(LEDS)
    nominal = np.array([positions[i] for i in range(1, LEDS + 1)])
    nominal /= np.linalg.norm(nominal, axis=1, keepdims=True)
    add_profile_version(profile, DomeProfile(leds=list(range(1, LEDS + 1)), directions=nominal),
                        label="nominal geometry")
    settings = PipelineSettings(method="ptm", lights="profile", profile=str(profile))
    simulate_capture(captures, leds=LEDS, size=(160, 120), seed=41, session_id="vase")
    process_pending(str(captures), str(site), settings)
    assert json.loads((captures / "vase" / "lights.json").read_text())["version"] == 1

    calibration = simulate_capture(tmp_path / "calibration", leds=LEDS, size=(160, 120), seed=42,
                                   session_id="spheres").session_dir
    result = recalibrate(str(calibration), profile=str(profile), captures=str(captures))

    assert result["lights"]["version"] == 2 and profile_versions(profile) == [1, 2]
    assert sorted(result["republished"]) == ["vase"]
    record = json.loads((captures / "vase" / "lights.json").read_text())
    assert record["version"] == 2
    assert versions(site, "vase") == ["v0001", "v0002"]
    new = read_lp(captures / "vase" / "lights.lp").directions
    assert not np.allclose(new, nominal[: len(new)])  # the lights really changed
    change = result["light_change"]  # LED by LED, version 1 (nominal) against version 2 (measured)
    assert change["count"] == result["lights"]["leds"] and change["worst"].startswith("LED ")
    assert 0 < change["mean_deg"] <= change["max_deg"]
    assert [c.reason for c in pending(captures, settings, site_dir=site)] == ["up to date"]
