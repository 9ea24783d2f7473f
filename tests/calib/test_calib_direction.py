"""Highlight to direction: orthographic and perspective models against the renderer's geometry."""

import numpy as np
import pytest

from calib.combine import average_directions, intersect_rays
from calib.direction import Camera, fit_cone, highlight_direction, sphere_geometry, to_pixels
from calib.sphere import Sphere
from dome.scene import Perspective, Scene, SphereSpec, highlight_truth, sphere_center_mm, sphere_outline
from dome.scene import _silhouette_points


def _ellipse_sphere(outline):
    from calib.geometry import CurveFit

    fit = CurveFit(outline.center, outline.axes, outline.angle, 0.0, np.ones(1, bool))
    return Sphere(outline.center, float(np.sqrt(outline.axes[0] * outline.axes[1])), fit, 0.0, fit.points(180))


@pytest.mark.parametrize("light", [(0.0, 0.0, 1.0), (0.5, 0.4, 0.77), (-0.9, 0.1, 0.42), (0.2, -0.95, 0.24)])
def test_orthographic_direction_is_exact_on_the_mirror_highlight(light):
    scene = Scene(300, 200, (SphereSpec((90.0, 120.0), 50.0),), pixel_size_mm=1.0)
    truth = highlight_truth(scene, light)[0]
    geometry = sphere_geometry(Sphere((90.0, 120.0), 50.0), Camera(), (200, 300))
    direction, point = highlight_direction(geometry, truth.position, Camera(), (200, 300))
    assert direction == pytest.approx(np.asarray(light) / np.linalg.norm(light), abs=1e-9)
    assert point == pytest.approx(truth.point_mm, abs=1e-9)  # pixel size 1 mm


@pytest.mark.parametrize("kind,light", [("directional", (0.3, 0.5, 0.81)), ("point", (-120.0, 60.0, 180.0))])
def test_perspective_direction_from_the_silhouette_ellipse(kind, light):
    scene = Scene(600, 400, (SphereSpec((90.0, 110.0), 40.0), SphereSpec((300.0, 500.0), 40.0)), pixel_size_mm=0.2)
    lens = Perspective(24.0, 36.0)
    camera = Camera.from_lens(24.0, 36.0, 600)
    for spec, truth in zip(scene.spheres, highlight_truth(scene, light, kind=kind, camera=lens)):
        sphere = _ellipse_sphere(sphere_outline(scene, spec, lens))
        geometry = sphere_geometry(sphere, camera, (400, 600))
        assert geometry.center * 0.2 == pytest.approx(sphere_center_mm(scene, spec), abs=1e-6)
        assert geometry.radius * 0.2 == pytest.approx(8.0, abs=1e-6)
        direction, point = highlight_direction(geometry, truth.position, camera, (400, 600))
        assert direction == pytest.approx(truth.direction, abs=1e-7)
        assert point * 0.2 == pytest.approx(truth.point_mm, abs=1e-5)


def test_cone_fit_of_exact_silhouette_rays():
    scene = Scene(500, 400, (SphereSpec((60.0, 80.0), 35.0),), pixel_size_mm=1.0)
    lens = Perspective(20.0, 36.0)
    points = _silhouette_points(scene, scene.spheres[0], lens, 120)
    axis, half, rms = fit_cone(points, Camera.from_lens(20.0, 36.0, 500), (400, 500))
    origin = lens.origin_mm(scene)
    to_center = sphere_center_mm(scene, scene.spheres[0]) - origin
    assert axis == pytest.approx(to_center / np.linalg.norm(to_center), abs=1e-9)
    assert np.sin(half) == pytest.approx(35.0 / np.linalg.norm(to_center), abs=1e-9)
    assert rms < 1e-9


def test_a_ray_that_misses_the_sphere_gives_no_direction():
    geometry = sphere_geometry(Sphere((50.0, 50.0), 10.0), Camera(), (100, 100))
    assert highlight_direction(geometry, (50.0, 75.0), Camera(), (100, 100)) == (None, None)


def test_to_pixels_round_trip_and_camera_validation():
    camera = Camera(500.0)
    assert to_pixels([[0.0, 0.0, 0.0]], camera, (101, 201)).tolist() == [[50.0, 100.0]]
    with pytest.raises(ValueError, match="focal_px"):
        Camera(-1.0)
    with pytest.raises(ValueError, match="positive"):
        Camera.from_lens(0.0, 36.0, 100)


def test_intersect_rays_recovers_a_point_and_flags_parallel_rays():
    rng = np.random.default_rng(0)
    lights = rng.uniform([-200, -200, 80], [200, 200, 300], (20, 3))
    origins = np.stack([np.tile([-50.0, 10.0, 8.0], (20, 1)), np.tile([60.0, -5.0, 8.0], (20, 1)), np.tile([0.0, 70.0, 8.0], (20, 1))])
    rays = lights[None] - origins
    rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
    positions, residual, angle = intersect_rays(origins, rays)
    assert positions == pytest.approx(lights, abs=1e-6)
    assert residual.max() < 1e-6 and angle.min() > 1.0
    parallel = np.broadcast_to([0.0, 0.0, 1.0], rays.shape)
    positions, residual, angle = intersect_rays(origins, parallel)
    assert np.isnan(positions).all() and np.all(angle == 0)
    missing = rays.copy()
    missing[1:] = np.nan
    assert np.isnan(intersect_rays(origins, missing)[0]).all()


def test_average_directions_weights_and_nan():
    d = np.array([[[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], [[0.0, 1.0, 0.0], [np.nan] * 3]])
    mean, spread = average_directions(d, np.array([[3.0, 1.0], [1.0, 1.0]]))
    assert mean[0] == pytest.approx(np.array([3.0, 1.0, 0.0]) / np.sqrt(10))
    assert mean[1] == pytest.approx([0.0, 0.0, 1.0]) and spread[1] == 0.0
    assert spread[0] == pytest.approx(np.degrees(np.arctan2(3, 1)))
