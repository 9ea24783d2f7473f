"""Finding the highlight in one frame: sub-pixel, clipped blobs, noise, JPEG, failures as values."""

import numpy as np
import pytest

from calib.highlight import FailedHighlight, Highlight, find_highlight
from calib.sphere import Sphere
from dome.scene import Scene, SphereSpec, add_noise, highlight_truth, jpeg_roundtrip, render

SPHERE = Sphere((60.0, 60.0), 45.0)
ROWS, COLS = np.mgrid[0:120, 0:120]


def _spot(r, c, peak=0.8, width=2.0, floor=0.03):
    return (floor + peak * np.exp(-((ROWS - r) ** 2 + (COLS - c) ** 2) / (2 * width**2))).astype(np.float32)


@pytest.mark.parametrize("r,c", [(50.3, 71.8), (66.0, 45.25), (60.5, 60.5), (30.1, 58.9)])
def test_subpixel_position_of_a_smooth_spot(r, c):
    found = find_highlight(_spot(r, c), SPHERE)
    assert isinstance(found, Highlight) and found
    assert found.position == pytest.approx((r, c), abs=0.02)
    assert not found.saturated
    assert found.radius_fraction == pytest.approx(np.hypot(r - 60, c - 60) / 45, abs=1e-3)


def test_clipped_spot_gives_the_centroid_of_the_clipped_blob():
    frame = np.minimum(_spot(48.4, 70.7, peak=6.0, width=2.5), 1.0)
    found = find_highlight(frame, SPHERE)
    assert found.saturated and found.peak == pytest.approx(1.0)
    assert found.position == pytest.approx((48.4, 70.7), abs=0.02)
    assert found.area > 20


def test_noise_and_jpeg_keep_the_position_within_a_tenth_of_a_pixel():
    clean = np.minimum(_spot(52.3, 66.6, peak=2.0, width=2.0), 1.0)
    noisy = jpeg_roundtrip(add_noise(clean, 0.01, seed=3), quality=90)
    found = find_highlight(noisy, SPHERE)
    assert found.position == pytest.approx((52.3, 66.6), abs=0.1)
    assert 0 < found.sigma < 0.1


def test_rendered_chrome_and_black_spheres():
    for material in ("chrome", "black"):
        scene = Scene(160, 160, (SphereSpec((80.0, 80.0), 60.0, material),))
        light = np.array([0.35, -0.25, 0.9])
        frame = render(scene, light).max(axis=2)
        truth = highlight_truth(scene, light)[0]
        found = find_highlight(frame, Sphere((80.0, 80.0), 60.0))
        assert found.position == pytest.approx(tuple(truth.position), abs=0.05), material


def test_a_frame_in_shadow_is_a_failed_value_with_a_reason():
    found = find_highlight(np.full((120, 120), 0.03, np.float32), SPHERE)
    assert isinstance(found, FailedHighlight) and not found
    assert "no highlight" in found.reason and "shadow" in found.reason


def test_rim_reflections_are_rejected():
    found = find_highlight(_spot(60.0, 60.0 + 0.97 * 45), SPHERE)
    assert not found and "rim" in found.reason


def test_a_weaker_secondary_reflection_is_ignored_and_a_twin_is_ambiguous():
    primary = _spot(50.0, 70.0, peak=0.9)
    secondary = primary + _spot(75.0, 45.0, peak=0.3, floor=0.0)
    found = find_highlight(secondary, SPHERE)
    assert found.position == pytest.approx((50.0, 70.0), abs=0.05)
    twins = primary + _spot(75.0, 45.0, peak=0.9, floor=0.0)
    ambiguous = find_highlight(twins, SPHERE)
    assert not ambiguous and "two highlights" in ambiguous.reason


def test_static_reflections_in_the_median_are_not_highlights():
    static = _spot(70.0, 50.0, peak=0.7)  # e.g. a window mirrored in every frame
    frame = np.maximum(static, _spot(45.0, 66.0, peak=0.6))
    found = find_highlight(frame, SPHERE, median=static)
    assert found.position == pytest.approx((45.0, 66.0), abs=0.05)
    assert not find_highlight(static, SPHERE, median=static)


def test_bad_arguments():
    with pytest.raises(ValueError, match="max_radius"):
        find_highlight(_spot(60, 60), SPHERE, max_radius=1.5)
    with pytest.raises(ValueError, match="2-D"):
        find_highlight(np.zeros((10, 10, 3)), SPHERE)


def test_spots_that_mirror_the_table_are_not_lights():
    from calib.direction import Camera, sphere_geometry, upward_mask

    geometry = sphere_geometry(SPHERE, Camera(), (120, 120))
    upward = upward_mask(geometry, (120, 120), (0, 0), Camera(), (120, 120))
    # orthographic: the mirror sees above the plane inside 1/sqrt(2) of the radius
    assert upward[60, 60 + 30] and not upward[60, 60 + 33] and not upward[0, 0]
    table = _spot(60.0, 60.0 + 36.0, peak=0.9, width=3.0)  # a bright patch of table, near the horizon
    found = find_highlight(table + _spot(50.0, 55.0, peak=0.5, floor=0.0), SPHERE, upward=upward)
    assert found.position == pytest.approx((50.0, 55.0), abs=0.05)
    alone = find_highlight(table, SPHERE, upward=upward)
    assert not alone and "table" in alone.reason
