"""The whole calibration against synthetic ground truth, and its failure modes."""

import numpy as np
import pytest

from calib import Camera, calibrate
from calib.errors import CalibrationError, SphereNotFoundError, TooFewLightsError
from dome.scene import Perspective, add_noise, default_scene, hemisphere_directions, highlight_truth, jpeg_roundtrip
from dome.scene import quantize, render


def angles_deg(a, b):
    """Angle between rows of two (N, 3) arrays, degrees."""
    cos = np.sum(a * b, axis=1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


@pytest.mark.parametrize("spheres", [1, 2])
def test_directional_lights_orthographic(synthetic, spheres):
    scene, lights, frames = synthetic(spheres=spheres)
    cal = calibrate(frames)
    assert len(cal.spheres) == spheres and cal.valid.all()
    error = angles_deg(cal.directions, lights)
    assert error.mean() < 0.15 and error.max() < 0.35
    assert set(cal.direction_sources) == {"mean"}  # parallel rays: no position
    if spheres == 2:
        assert np.nanmax(cal.spread_deg) < 0.5


def test_near_lights_perspective_two_spheres_give_positions(synthetic):
    scene, lights, frames = synthetic(kind="point", focal=35.0)
    cal = calibrate(frames, camera=Camera.from_lens(35.0, 36.0, scene.width), pixel_size_mm=scene.pixel_size_mm)
    assert cal.valid.all()
    error_mm = np.linalg.norm(cal.positions_mm - lights, axis=1)
    assert np.nanmax(error_mm) < 0.03 * scene.dome_radius_mm
    # the .lp direction looks from the image centre toward the light
    assert angles_deg(cal.directions, lights).max() < 0.6
    # each sphere's own direction is the one seen from its reflection point
    lens = Perspective(35.0, 36.0)
    for s in range(2):
        truth = np.array([highlight_truth(scene, p, kind="point", camera=lens)[s].direction for p in lights])
        assert angles_deg(cal.sphere_directions[s], truth).mean() < 0.2
    assert np.nanmax(cal.position_residuals) * scene.pixel_size_mm < 2.0


def test_elliptical_spheres_under_a_known_wide_lens(synthetic):
    scene, lights, frames = synthetic(focal=28.0)
    cal = calibrate(frames, camera=Camera.from_lens(28.0, 36.0, scene.width))
    assert all(s.elliptical for s in cal.spheres) and not cal.warnings
    assert angles_deg(cal.directions, lights).mean() < 0.25
    # without the lens the orthographic model is wrong here, and says so
    guessed = calibrate(frames)
    assert len(guessed.warnings) == 2 and "elliptical" in guessed.warnings[0]


def test_noise_and_jpeg_frames(synthetic):
    scene, lights, frames = synthetic()
    noisy = [quantize(jpeg_roundtrip(add_noise(f, 0.01, seed=i), quality=90)) for i, f in enumerate(frames)]
    cal = calibrate(noisy)
    assert cal.valid.all()
    error = angles_deg(cal.directions, lights)
    assert error.mean() < 0.4 and error.max() < 1.0


def test_sixteen_bit_frames_and_progress():
    scene = default_scene(320, 240)
    lights = hemisphere_directions(8, min_elevation_deg=30)
    frames = [quantize(render(scene, light, intensity=0.9), bits=16) for light in lights]
    seen = []
    cal = calibrate(frames, names=[f"led-{i:03d}.png" for i in range(8)], progress=lambda d, t: seen.append((d, t)))
    assert seen[-1] == (16, 16) and [d for d, _ in seen] == list(range(1, 17))
    assert cal.names[3] == "led-003.png"
    assert angles_deg(cal.directions, lights).max() < 0.6


def test_a_dark_frame_and_an_occluded_sphere_are_rejected_not_fatal(synthetic):
    scene, lights, frames = synthetic()
    frames = list(frames)
    frames[3] = np.zeros_like(frames[3])  # the LED did not fire
    occluded = frames[5].copy()
    r, c = map(int, scene.spheres[0].center)
    occluded[r - 40 : r + 40, c - 40 : c + 40] = 0.02  # a hand in front of the left sphere
    frames[5] = occluded
    names = [f"img{i:02d}.png" for i in range(len(frames))]
    cal = calibrate(frames, names=names, spheres=[(*s.center, s.radius) for s in scene.spheres])
    assert not cal.valid[3] and "no highlight" in cal.rejected["img03.png"]
    assert cal.valid[5] and not cal.highlights[5][0] and cal.highlights[5][1]
    others = np.delete(np.arange(len(frames)), 3)
    assert angles_deg(cal.directions[others], lights[others]).max() < 0.35
    names_lp, vectors = cal.lp_entries()
    assert "img03.png" not in names_lp and len(vectors) == len(frames) - 1


def test_too_few_lights_is_an_error(synthetic):
    scene, _, frames = synthetic()
    dark = [np.zeros_like(f) for f in frames[:-2]] + list(frames[-2:])
    with pytest.raises(TooFewLightsError, match=r"only 2 of 12 frames"):
        calibrate(dark, spheres=[(*scene.spheres[0].center, scene.spheres[0].radius)])


def test_all_frames_dark_and_no_sphere_are_clear_errors(synthetic):
    _, _, frames = synthetic()
    with pytest.raises(SphereNotFoundError, match="dark"):
        calibrate([np.zeros_like(f) for f in frames])
    _, _, relief_only = synthetic(spheres=0)
    with pytest.raises(SphereNotFoundError, match="no sphere found"):
        calibrate(relief_only)


def test_a_given_sphere_cut_by_the_frame(synthetic):
    _, _, frames = synthetic()
    with pytest.raises(SphereNotFoundError, match="cut by the frame"):
        calibrate(frames, spheres=[(100.0, 20.0, 40.0)])


def test_frames_of_different_sizes(synthetic):
    _, _, frames = synthetic()
    with pytest.raises(CalibrationError, match="one size"):
        calibrate(list(frames[:3]) + [frames[3][:-1]])


def test_white_patch_gives_light_gains():
    scene = default_scene(320, 240)
    lights = hemisphere_directions(6, min_elevation_deg=30)
    strength = np.array([1.0, 0.8, 1.2, 1.0, 0.9, 1.1])
    frames = [render(scene, light, intensity=k) for light, k in zip(lights, strength)]
    r0, c0, r1, c1 = scene.white_patch
    cal = calibrate(frames, white_patch=(r0 + 2, c0 + 2, r1 - 2, c1 - 2))
    assert cal.gains == pytest.approx(strength / np.median(strength), rel=0.01)


def test_bad_arguments(synthetic):
    _, _, frames = synthetic()
    with pytest.raises(ValueError, match="names"):
        calibrate(frames, names=["a"])
    with pytest.raises(ValueError, match="spheres"):
        calibrate(frames, spheres=[(1, 2)])
    with pytest.raises(ValueError, match="min_lights"):
        calibrate(frames, min_lights=0)
    with pytest.raises(CalibrationError, match="no frames"):
        calibrate([])
    with pytest.raises(ValueError, match="needs pixel_size_mm"):
        calibrate(frames, dome_radius_mm=250.0)
    with pytest.raises(ValueError, match="pixel_size_mm must be a positive"):
        calibrate(frames, pixel_size_mm=-1.0)


def test_one_sphere_and_a_known_dome_radius_place_near_lights_on_the_dome(synthetic):
    scene, lights, frames = synthetic(spheres=1, kind="point", focal=35.0)
    camera = Camera.from_lens(35.0, 36.0, scene.width)
    at_sphere = calibrate(frames, camera=camera)
    on_dome = calibrate(frames, camera=camera, pixel_size_mm=scene.pixel_size_mm, dome_radius_mm=scene.dome_radius_mm)
    assert set(on_dome.direction_sources) == {"dome"} and set(at_sphere.direction_sources) == {"mean"}
    # seen from one sphere a near light is several degrees off the centre's direction; on the dome it is not
    assert angles_deg(at_sphere.directions, lights).mean() > 3.0
    assert angles_deg(on_dome.directions, lights).max() < 0.6
