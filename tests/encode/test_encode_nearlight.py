"""Near lights: the stack corrected to the nominal directions and the centre's intensity, then fitted."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dome.scene import hemisphere_directions, render
from dome.scene.model import Scene, default_scene
from encode.encoder import encode_images, holdout_indices
from encode.errors import InputError
from encode.nearlight import NearLights, correct_stack, light_geometry, plane_points
from encode.render import render as render_bundle
from encode.stack import PixelStack
from formats.colour import srgb_encode

DIRECTIONS = hemisphere_directions(24, min_elevation_deg=25.0)
RADIUS = 150.0  # a small dome: the directions change by up to 14° across the frame


def srgb8(image):
    return np.rint(srgb_encode(np.clip(image, 0, 1)) * 255).astype(np.uint8)


def write(folder, images):
    paths = []
    for i, image in enumerate(images):
        paths.append(folder / f"led-{i:02d}.png")
        cv2.imwrite(str(paths[-1]), srgb8(image)[..., ::-1])
    return paths


def test_geometry_of_a_pixel():
    near = NearLights(np.array([[0.0, 0.0, 100.0]]), pixel_size_mm=1.0)
    centre = plane_points([1], [2], width=5, height=3, pixel_size_mm=1.0)
    np.testing.assert_allclose(centre, [[0.0, 0.0, 0.0]])
    directions, gain = light_geometry(near, plane_points([0], [4], width=5, height=3, pixel_size_mm=1.0))
    np.testing.assert_allclose(directions[0, 0], np.array([-2.0, -1.0, 100.0]) / np.sqrt(10005.0))
    assert gain[0, 0] == pytest.approx(10005.0 / 10000.0)


def test_a_flat_plane_under_point_lights_becomes_uniform(tmp_path):
    """Lambertian plane, albedo 0.5: after the correction every pixel of an image equals the centre's."""
    scene = Scene(81, 61, pixel_size_mm=1.0, dome_radius_mm=RADIUS, background_albedo=0.5)
    positions = RADIUS * DIRECTIONS
    images = [srgb8(render(scene, p, kind="point")) for p in positions]
    spread = max(int(im.max()) - int(im.min()) for im in images)
    assert spread > 15, "the test needs lights near enough to change the plane's brightness"
    with PixelStack(tmp_path, count=len(images), height=61, width=81, band_rows=16) as stack:
        for i, image in enumerate(images):
            stack.write_image(i, image)
        correct_stack(stack, NearLights(positions, 1.0))
        for b in range(len(stack.bands)):
            data = stack.read_band(b).astype(int)  # (N, 3, npix)
            expected = srgb8(0.5 * DIRECTIONS[:, 2])[:, None, None]  # the plane under the nominal light
            assert np.abs(data - expected).max() <= 2


def test_near_model_recovers_the_directional_object(tmp_path):
    scene = default_scene(120, 90, spheres=0, pixel_size_mm=0.6, dome_radius_mm=RADIUS)
    positions = RADIUS * DIRECTIONS
    paths = write(tmp_path, [render(scene, p, kind="point") for p in positions])
    held = holdout_indices(len(DIRECTIONS), 6)
    truth = {i: srgb8(render(scene, DIRECTIONS[i])).astype(float) for i in held}

    def held_psnr(bundle):
        mse = [np.mean((np.clip(render_bundle(bundle, DIRECTIONS[i]), 0, 255) - truth[i]) ** 2) for i in held]
        return float(np.mean(10 * np.log10(255.0**2 / np.array(mse))))

    directional = encode_images(paths, positions, method="hsh", holdout=6, quality=95)
    near = encode_images(paths, positions, method="hsh", holdout=6, quality=95, light_model="near", pixel_size_mm=0.6)
    assert held_psnr(near) > held_psnr(directional) + 8
    assert held_psnr(near) > 38
    model = near.info.extra["light_model"]
    assert model["model"] == "near" and model["pixel_size_mm"] == 0.6 and near.info.pixel_size_mm == 0.6
    np.testing.assert_allclose(near.info.lights, DIRECTIONS[np.setdiff1d(np.arange(24), held)], atol=1e-9)


def test_lights_below_the_plane_are_refused():
    with pytest.raises(InputError, match="light 2 is at z = -5 mm"):
        NearLights(np.array([[0.0, 0.0, 100.0], [10.0, 0.0, -5.0]]), pixel_size_mm=0.5)
