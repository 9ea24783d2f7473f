"""The simulated camera: real DNGs that LibRaw reads back, the lit scene in them, its faults."""

import json
import time

import numpy as np
import pytest
import rawpy

from dome import scene
from dome.camera import SimulatedCamera, simulated_leds, simulated_scene
from dome.dng import encode_dng, mosaic_rggb, tiff_complete
from dome.testing import find_highlights

LEDS = simulated_leds(12)


def test_dng_round_trips_through_libraw(tmp_path):
    cam = SimulatedCamera(tmp_path, leds=LEDS, size=(96, 64))
    mosaic = cam.render_raw({3: 255}, shot=1)
    path = tmp_path / "x.dng"
    path.write_bytes(encode_dng(mosaic, black=256, white=4095, neutral=(0.5, 1.0, 0.8), model="T1"))
    with rawpy.imread(str(path)) as raw:
        assert np.array_equal(raw.raw_image_visible, mosaic)
        assert raw.raw_pattern.tolist() == [[0, 1], [3, 2]] and raw.color_desc == b"RGBG"
        assert list(raw.black_level_per_channel) == [256] * 4 and raw.white_level == 4095
        assert np.allclose(raw.camera_whitebalance[:3], [2.0, 1.0, 1.25], atol=1e-4)


def test_dng_arguments_checked():
    with pytest.raises(ValueError, match="uint16"):
        encode_dng(np.zeros((4, 4)), black=0, white=10)
    with pytest.raises(ValueError, match="black"):
        encode_dng(np.zeros((4, 4), np.uint16), black=10, white=10)
    with pytest.raises(ValueError, match="even"):
        mosaic_rggb(np.zeros((3, 4, 3)))


def test_the_frame_shows_the_lit_led(tmp_path):
    cam = SimulatedCamera(tmp_path, leds=LEDS, size=(160, 120), noise=False)
    truth = cam.ground_truth()
    sc = simulated_scene(160, 120)
    for led in (1, 6, 12):
        path = tmp_path / f"led{led}.dng"
        path.write_bytes(encode_dng(cam.render_raw({led: 255}), black=256, white=4095, neutral=cam.neutral))
        expected = [h.position for h in scene.highlight_truth(sc, LEDS[led], kind="point")]
        assert np.abs(find_highlights(path, truth) - expected).max() <= 1.0
    dark = cam.render_raw({}).astype(float) - cam.black
    lit = cam.render_raw({4: 255}).astype(float) - cam.black
    assert dark.mean() < 0.05 * lit.mean() and lit.mean() > 0.1 * (cam.white - cam.black)
    half = cam.render_raw({4: 127}).astype(float) - cam.black - dark
    assert abs((lit - dark).sum() / half.sum() - 255 / 127) < 0.01


def test_shots_become_files_after_a_delay(tmp_path):
    with SimulatedCamera(tmp_path, leds=LEDS, size=(64, 48), delay_s=(0.05, 0.05)) as cam:
        shot_at = time.time()
        cam.trigger({1: 255}, 10)
        cam.trigger({2: 255}, 10)
        files = cam.wait_idle(timeout=60)
    assert [p.name for p in files] == ["IMG_0001.DNG", "IMG_0002.DNG"]
    # not at once: the camera takes its time (10 ms pulse, then 50 ms), however fast the machine
    assert all(p.stat().st_mtime >= shot_at + 0.06 - 0.01 for p in files)  # coarse mtimes
    assert all(tiff_complete(p.read_bytes()) for p in files)
    again = SimulatedCamera(tmp_path, leds=LEDS, size=(64, 48))
    assert again._counter == 2  # a restarted camera continues the numbering: no file replaced


@pytest.mark.parametrize("fault, check", [
    ("missed-shot", lambda files, cam: files == []),
    ("duplicate", lambda files, cam: [p.name for p in files] == ["IMG_0001.DNG", "IMG_0001_1.DNG"]
     and files[0].read_bytes() == files[1].read_bytes()),
    ("truncated", lambda files, cam: not tiff_complete(files[0].read_bytes())),
    ("late-file", lambda files, cam: len(files) == 1),
])
def test_camera_faults(tmp_path, fault, check):
    with SimulatedCamera(tmp_path, leds=LEDS, size=(64, 48), faults=[fault], rates={fault: 1.0},
                         late_s=0.3) as cam:
        cam.trigger({1: 255}, 5)
        files = cam.wait_idle(timeout=60)
    assert check(files, cam), files
    assert [e["fault"] for e in cam.fault_log] == [fault]


def test_ground_truth_file(tmp_path):
    cam = SimulatedCamera(tmp_path / "hot", leds=LEDS, size=(160, 120))
    path = cam.write_ground_truth(tmp_path, dead_leds=[3])
    truth = json.loads(path.read_text())
    assert truth["image_size"] == [160, 120] and truth["dead_leds"] == [3]
    assert [led["index"] for led in truth["leds"]] == list(range(1, 13))
    assert all(abs(np.linalg.norm(led["position_mm"]) - truth["dome_radius_mm"]) < 1e-3
               for led in truth["leds"])
    assert min(led["position_mm"][2] for led in truth["leds"]) > 0  # all above the object
    (a, b) = truth["spheres"]
    assert a["center_px"] == [a["center_rc"][1], a["center_rc"][0]] and a["radius_px"] == 18.0
    assert a["material"] == b["material"] == "chrome"


def test_bad_camera_arguments(tmp_path):
    with pytest.raises(ValueError, match="faults"):
        SimulatedCamera(tmp_path, leds=LEDS, faults=["jam"])
    with pytest.raises(ValueError, match="size"):
        SimulatedCamera(tmp_path, leds=LEDS, size=(63, 48))
    with pytest.raises(ValueError, match="leds"):
        SimulatedCamera(tmp_path, leds={})
    with pytest.raises(ValueError, match="position"):
        SimulatedCamera(tmp_path, leds=LEDS, size=(64, 48)).radiance({99: 255})
