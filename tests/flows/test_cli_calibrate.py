"""``rtiflow calibrate`` on folders of real image files."""

import json

import cv2
import numpy as np
import pytest

from formats.lp import read_lp
from calib.profile import profile_versions, read_profile
from dome.scene import default_scene, hemisphere_directions, quantize, render
from flows.cli import main

LIGHTS = hemisphere_directions(10, min_elevation_deg=30)


@pytest.fixture(scope="module")
def shots(tmp_path_factory):
    """A folder of 16-bit PNGs named by LED index (written in shuffled order) and the scene."""
    folder = tmp_path_factory.mktemp("capture") / "developed"
    folder.mkdir()
    scene = default_scene(400, 300)
    for index in np.random.default_rng(0).permutation(len(LIGHTS)):
        image = quantize(render(scene, LIGHTS[index]), bits=16)
        cv2.imwrite(str(folder / f"led-{index + 1:03d}.png"), image[..., ::-1])
    return folder, scene


def _angles(a, b):
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=1), -1, 1)))


def test_calibrate_writes_lp_json_and_contact_sheet(shots, tmp_path, capsys):
    folder, scene = shots
    lp = tmp_path / "lights.lp"
    code = main(["calibrate", str(folder), "-o", str(lp), "--profile-out", str(tmp_path / "dome.json"),
                 "--dome-out", str(tmp_path / "lights.dome"), "--image-width-mm", "60", "--dome-diameter-mm", "500"])
    assert code == 0
    lights = read_lp(lp)
    assert [n.rsplit("/", 1)[-1] for n in lights.names] == [f"led-{i:03d}.png" for i in range(1, 11)]
    assert lights.names[0].endswith("developed/led-001.png")  # relative to the .lp's folder
    assert (tmp_path / lights.names[0]).exists()
    assert _angles(lights.directions, LIGHTS).max() < 0.5
    document = json.loads((tmp_path / "calib.json").read_text())
    assert document["summary"]["valid"] == 10 and len(document["spheres"]) == 2
    sheet = cv2.imread(str(tmp_path / "calib-contact.png"))
    assert sheet is not None and sheet.shape[0] > 100
    profile = read_profile(tmp_path / "dome.json")
    assert profile.version == 1 and profile.leds.tolist() == list(range(1, 11)) and profile.dome_diameter_mm == 500
    assert json.loads((tmp_path / "lights.dome").read_text())["domeDiameter"] == 500
    out = capsys.readouterr().out
    assert "calibrated 10 of 10 images from 2 sphere(s)" in out
    # a second calibration adds a version and keeps the first
    assert main(["calibrate", str(folder), "-o", str(lp), "--profile-out", str(tmp_path / "dome.json")]) == 0
    assert profile_versions(tmp_path / "dome.json") == [1, 2]


def test_user_sphere_override(shots, tmp_path):
    folder, scene = shots
    row, col = scene.spheres[0].center
    radius = scene.spheres[0].radius
    sphere = f"{col + 1.5},{row - 1.0},{radius + 1.0}"  # a rough click: x, y, r
    assert main(["calibrate", str(folder), "-o", str(tmp_path / "one.lp"), "--sphere", sphere]) == 0
    document = json.loads((tmp_path / "calib.json").read_text())
    assert len(document["spheres"]) == 1 and document["spheres"][0]["source"] == "user-refined"
    assert document["spheres"][0]["center_xy"] == pytest.approx([col, row], abs=0.2)  # [x, y]


def test_no_sphere_is_one_line_and_exit_code_2(tmp_path, capsys):
    folder = tmp_path / "empty-scene"
    folder.mkdir()
    scene = default_scene(200, 150, spheres=0)
    for i, light in enumerate(LIGHTS[:6]):
        cv2.imwrite(str(folder / f"led-{i:03d}.png"), quantize(render(scene, light))[..., ::-1])
    lp = tmp_path / "out" / "lights.lp"
    assert main(["calibrate", str(folder), "-o", str(lp)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rtiflow calibrate: error: no sphere found")
    assert not lp.exists() and not (tmp_path / "out" / "calib.json").exists()


@pytest.mark.parametrize(
    "extra,message",
    [
        (["--focal-mm", "35"], "both --focal-mm and --sensor-width-mm"),
        (["--sphere", "4,100,12"], "cut by the frame"),
    ],
)
def test_bad_options_fail_before_writing(shots, tmp_path, capsys, extra, message):
    folder, _ = shots
    assert main(["calibrate", str(folder), "-o", str(tmp_path / "x.lp"), *extra]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x.lp").exists()


def test_a_broken_profile_stops_the_run_before_any_work(shots, tmp_path, capsys):
    folder, _ = shots
    broken = tmp_path / "dome.json"
    broken.write_text("{oops")
    assert main(["calibrate", str(folder), "-o", str(tmp_path / "x.lp"), "--profile-out", str(broken)]) == 2
    assert "not valid JSON" in capsys.readouterr().err and broken.read_text() == "{oops"
    assert not (tmp_path / "x.lp").exists()


def test_argument_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as info:
        main(["calibrate", "somewhere", "-o", "x.lp", "--sphere", "1,2"])
    assert info.value.code == 2 and "X,Y,R" in capsys.readouterr().err
