"""Finding spheres automatically and fitting their silhouettes."""

import numpy as np
import pytest

from calib.frames import as_grey
from calib.errors import SphereNotFoundError
from calib.sphere import Sphere, find_spheres, fit_silhouette, good_fit, refine_sphere
from dome.scene import Perspective, Scene, SphereSpec, hemisphere_directions, render, sphere_outline


def _grey(frames):
    return np.array([as_grey(f) for f in frames])


@pytest.mark.parametrize("spheres", [1, 2])
def test_find_spheres_in_the_default_scene(synthetic, spheres):
    scene, _, frames = synthetic(spheres=spheres)
    found = find_spheres(_grey(frames))
    assert len(found) == spheres
    for sphere, spec in zip(found, scene.spheres):  # both sorted left to right
        assert sphere.center == pytest.approx(spec.center, abs=0.15)
        assert sphere.radius == pytest.approx(spec.radius, abs=0.15)
        assert sphere.rms < 0.3 and sphere.source == "auto"


def test_elliptical_silhouette_under_a_wide_lens(synthetic):
    scene, _, frames = synthetic(width=480, height=360, focal=28.0)
    found = find_spheres(_grey(frames))
    assert len(found) == 2
    for sphere, spec in zip(found, scene.spheres):
        truth = sphere_outline(scene, spec, Perspective(28.0, 36.0))
        assert sphere.elliptical
        assert sphere.ellipse.axes == pytest.approx(truth.axes, abs=0.3)
        assert sphere.ellipse.center == pytest.approx(truth.center, abs=0.3)
        assert np.cos(2 * (sphere.ellipse.angle - truth.angle)) > 0.99


def test_refine_a_rough_guess_to_subpixel():
    scene, _, frames = _one_sphere_stack()
    grey = _grey(frames)
    spec = scene.spheres[0]
    guess = (spec.center[0] + 3, spec.center[1] - 2)
    on_maximum = refine_sphere(grey.max(axis=0), guess, spec.radius * 1.08)
    assert on_maximum.center == pytest.approx(spec.center, abs=0.3)
    # each frame's own edges beat the maximum image, which mixes frames along the rim
    fitted = fit_silhouette(grey.max(axis=0), np.median(grey, axis=0), guess, spec.radius * 1.08, frames=grey)
    assert fitted.center == pytest.approx(spec.center, abs=0.03)
    assert fitted.radius == pytest.approx(spec.radius, abs=0.03)
    assert good_fit(fitted, spec.radius)


def _one_sphere_stack():
    scene = Scene(200, 160, (SphereSpec((80.0, 100.0), 40.0, "chrome"),), relief=None)
    lights = hemisphere_directions(8)
    return scene, lights, [render(scene, light) for light in lights]


def test_no_sphere_in_a_relief_only_scene(synthetic):
    _, _, frames = synthetic(spheres=0)
    with pytest.raises(SphereNotFoundError, match="no sphere found"):
        find_spheres(_grey(frames))


def test_dark_frames_are_named_in_the_error():
    frames = np.full((6, 60, 80), 0.01, np.float32)
    with pytest.raises(SphereNotFoundError, match="dark"):
        find_spheres(frames)


@pytest.mark.parametrize("col", [20.0, 35.0])
def test_a_sphere_cut_by_the_frame_is_a_clear_error(col):
    from calib import calibrate

    scene = Scene(200, 150, (SphereSpec((75.0, col), 40.0, "chrome"),))
    frames = [render(scene, light) for light in hemisphere_directions(10)]
    with pytest.raises(SphereNotFoundError, match="cut by the frame"):
        calibrate(frames)


def test_sphere_helpers():
    sphere = Sphere((50.0, 60.0), 20.0)
    assert sphere.box((100, 100), margin=1.0) == (27, 37, 74, 84)
    assert sphere.inside_frame((100, 100)) and not sphere.inside_frame((60, 100))
    moved = sphere.shifted(-10, 5)
    assert moved.center == (40.0, 65.0)


def test_wide_lens_near_lights_sphere_with_the_table_mirrored_on_its_rim():
    """24 mm lens, near LEDs down to 20 deg: the chrome sphere mirrors the lit table as bright
    spots near its rim; each frame's highlight (its strongest spot) still leads to the sphere."""
    from dataclasses import replace

    from dome.scene import add_noise, default_scene, jpeg_roundtrip, quantize

    width, height = 800, 600
    scene = default_scene(width, height, pixel_size_mm=120.0 / width)
    r = 0.08 * height
    scene = replace(scene, spheres=(SphereSpec((0.42 * height, 0.2 * width), r, "chrome"),
                                    SphereSpec((0.58 * height, 0.8 * width), r, "black")))
    lens = Perspective(24.0, 36.0)
    lights = hemisphere_directions(16, min_elevation_deg=20.0) * scene.dome_radius_mm
    frames = [render(scene, light, kind="point", camera=lens) for light in lights]
    frames = [quantize(jpeg_roundtrip(add_noise(f, 0.004, seed=i, shot=0.004 * 0.02), quality=90)) for i, f in enumerate(frames)]
    found = find_spheres(_grey(frames))
    assert len(found) == 2
    for sphere, spec in zip(found, scene.spheres):
        truth = sphere_outline(scene, spec, lens)
        assert sphere.elliptical
        assert sphere.ellipse.center == pytest.approx(truth.center, abs=0.5)
        assert sphere.ellipse.axes == pytest.approx(truth.axes, abs=0.5)
