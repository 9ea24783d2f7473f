"""capture_session on a dome reached through its serial port, as in the lab.

The dome is the pty firmware simulator and the camera the simulated one writing DNGs into a hot
folder, wired by the shutter cable — but the flow sees only a serial device path, a hot folder
and a dome profile, exactly what a real dome gives it.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from calib.profile import DomeProfile, add_profile_version
from dome.camera import SimulatedCamera, simulated_leds
from dome.errors import CaptureError
from dome.simulator import Simulator
from flows.capture_flow import capture_session
from flows.settings import CaptureSpec, PipelineSettings

pytestmark = pytest.mark.usefixtures("prefect_server")

LEDS = 12


@pytest.fixture
def lab(tmp_path):
    """A dome profile, a hot folder; yields a function that starts dome + camera."""
    positions = simulated_leds(LEDS)
    directions = np.array([positions[i] for i in range(1, LEDS + 1)])
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    profile = tmp_path / "lab-dome.json"
    add_profile_version(profile, DomeProfile(leds=list(range(1, LEDS + 1)), directions=directions))
    hot = tmp_path / "tether"
    hot.mkdir()
    started = []

    def start(**camera_options):
        camera = SimulatedCamera(hot, leds=positions, size=(160, 120), seed=3, **camera_options)
        simulator = Simulator(leds=LEDS, on_shutter=camera.trigger)
        camera.start()
        simulator.start()
        started.extend([simulator, camera])
        return simulator

    yield profile, hot, start
    for part in started:
        part.stop()


def test_session_on_a_serial_dome_with_profile_lights(lab, tmp_path):
    profile, hot, start = lab
    simulator = start()
    spec = CaptureSpec(simulate=False, port=simulator.path, hot_folder=str(hot), profile=str(profile),
                       object_name="coin 17", operator="ana")
    settings = PipelineSettings(method="ptm", lights="profile", profile=str(profile))
    summary = capture_session(str(tmp_path / "captures"), str(tmp_path / "site"), spec, settings,
                              session_id="lab-1")
    session = tmp_path / "captures" / "lab-1"
    assert summary["frames"] == LEDS and summary["lights_source"] == "profile"
    data = json.loads((session / "session.json").read_text())
    assert data["object"] == "coin 17" and data["profile"]["version"] == 1
    assert json.loads((session / "lights.json").read_text())["version"] == 1
    assert simulator.firmware.lit == {}
    metadata = json.loads((tmp_path / "site" / "lab-1" / "metadata.json").read_text())
    assert "coin 17" in json.dumps(metadata)


def test_a_camera_that_never_fires_fails_the_run_with_the_dome_dark(lab, tmp_path):
    profile, hot, start = lab
    simulator = start(faults=["missed-shot"], rates={"missed-shot": 1.0})
    spec = CaptureSpec(simulate=False, port=simulator.path, hot_folder=str(hot), profile=str(profile),
                       frame_timeout_s=0.4)
    with pytest.raises(CaptureError, match="no usable frame"):
        capture_session(str(tmp_path / "captures"), str(tmp_path / "site"), spec,
                        PipelineSettings(method="ptm"), session_id="lab-2")
    assert simulator.firmware.lit == {}
    assert not (tmp_path / "site" / "lab-2").exists()
