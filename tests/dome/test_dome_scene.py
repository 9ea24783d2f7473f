"""The synthetic scene renderer: geometry, highlights, lights, cameras and sensor helpers."""

import numpy as np
import pytest

from dome import scene as sc
from dome.scene import (
    Orthographic,
    Perspective,
    Scene,
    SphereSpec,
    add_noise,
    default_scene,
    hemisphere_directions,
    highlight_truth,
    jpeg_roundtrip,
    project,
    quantize,
    render,
    sphere_outline,
)


def _brightest(image, sphere, margin=0.95, center=None):
    """(row, col) of the brightest pixel inside a sphere's disc."""
    grey = image.mean(axis=2)
    rows, cols = np.mgrid[0 : grey.shape[0], 0 : grey.shape[1]]
    cr, cc = sphere.center if center is None else center
    inside = (rows - cr) ** 2 + (cols - cc) ** 2 < (margin * sphere.radius) ** 2
    flat = np.where(inside, grey, -1).argmax()
    return np.array(np.unravel_index(flat, grey.shape), float)


def test_render_shape_dtype_range_and_determinism():
    scene = default_scene(200, 150, seed=4)
    first = render(scene, (0.2, -0.3, 0.9))
    again = render(scene, (0.2, -0.3, 0.9))
    assert first.shape == (150, 200, 3) and first.dtype == np.float32
    assert np.isfinite(first).all() and first.min() >= 0.0
    assert np.array_equal(first, again)
    other_seed = render(default_scene(200, 150, seed=5), (0.2, -0.3, 0.9))
    assert not np.array_equal(first, other_seed)


def test_relief_has_colour_variation_and_shading():
    scene = default_scene(200, 150)
    image = render(scene, (0.0, 0.0, 1.0))
    r0, c0, r1, c1 = scene.relief
    relief = image[r0:r1, c0:c1]
    assert relief.reshape(-1, 3).std(axis=0).min() > 0.05  # colours vary
    chroma = relief.max(axis=2) - relief.min(axis=2)
    assert chroma.max() > 0.3
    raking_left = render(scene, (-0.9, 0.0, 0.3))
    raking_right = render(scene, (0.9, 0.0, 0.3))
    ratio = raking_left[r0:r1, c0:c1].mean(axis=2) / np.maximum(raking_right[r0:r1, c0:c1].mean(axis=2), 1e-6)
    assert ratio.max() > 1.5 and ratio.min() < 0.67  # slopes face different ways


def test_white_patch_is_lambertian_white():
    scene = default_scene(120, 90, spheres=0)
    r0, c0, r1, c1 = scene.white_patch
    for light in [(0, 0, 1), (0.6, 0, 0.8)]:
        image = render(scene, light, intensity=0.5)
        expected = 0.9 * 0.5 * np.asarray(light, float)[2] / np.linalg.norm(light)
        assert image[r0 + 1 : r1 - 1, c0 + 1 : c1 - 1] == pytest.approx(expected, abs=1e-5)


@pytest.mark.parametrize("material", ["chrome", "black"])
@pytest.mark.parametrize(
    "light", [(0.0, 0.0, 1.0), (0.5, 0.5, 0.707), (-0.8, 0.2, 0.56), (0.1, -0.9, 0.42)]
)
def test_orthographic_highlight_is_where_the_mirror_reflects_the_light(material, light):
    scene = Scene(240, 200, (SphereSpec((100.0, 120.0), 60.0, material),), light_size_deg=2.0)
    image = render(scene, light)
    truth = highlight_truth(scene, light)[0]
    normal = (truth.point_mm - sc.sphere_center_mm(scene, scene.spheres[0])) / (60 * scene.pixel_size_mm)
    expected = np.array([100 - 60 * normal[1], 120 + 60 * normal[0]])  # mirror rule, y up
    assert truth.position == pytest.approx(expected, abs=1e-9)
    assert truth.direction == pytest.approx(np.asarray(light) / np.linalg.norm(light), abs=1e-12)
    assert np.abs(_brightest(image, scene.spheres[0]) - truth.position).max() <= 1.0


def test_chrome_highlight_is_a_few_pixels_wide_and_clips_when_bright():
    scene = Scene(200, 200, (SphereSpec((100.0, 100.0), 80.0, "chrome"),), chrome_highlight=3.0)
    image = render(scene, (0.3, 0.2, 0.93)).mean(axis=2)
    bright = image > 1.0
    assert 4 <= bright.sum() <= 200
    rows, cols = np.nonzero(bright)
    assert np.ptp(rows) < 20 and np.ptp(cols) < 20
    # interior away from the highlight mirrors a dark dome; the rim mirrors the lit table
    assert image[100, 60] < 0.05
    assert image[100, 100 + 78] > 0.1


def test_point_light_matches_directional_at_dome_radius_and_falls_off():
    scene = Scene(101, 101, pixel_size_mm=0.5)
    directional = render(scene, (0, 0, 1))
    near = render(scene, (0.0, 0.0, scene.dome_radius_mm), kind="point")
    assert near[50, 50] == pytest.approx(directional[50, 50], rel=1e-6)
    side = render(scene, (-100.0, 0.0, 100.0), kind="point").mean(axis=2)
    assert side[50, 0] > side[50, 100] * 1.3  # nearer the light: brighter


@pytest.mark.parametrize("kind,light", [("directional", (0.4, 0.3, 0.866)), ("point", (80.0, -60.0, 150.0))])
def test_perspective_and_near_light_highlight_truth(kind, light):
    scene = default_scene(480, 360, light_size_deg=3.0)
    camera = Perspective(24.0, 36.0)
    image = render(scene, light, kind=kind, camera=camera)
    for sphere, truth in zip(scene.spheres, highlight_truth(scene, light, kind=kind, camera=camera)):
        outline = sphere_outline(scene, sphere, camera)
        found = _brightest(image, sphere, margin=0.8 * outline.axes[1] / sphere.radius, center=outline.center)
        assert np.abs(found - truth.position).max() <= 1.0
        # reflection law at the reflection point: the normal bisects camera and light directions
        centre = sc.sphere_center_mm(scene, sphere)
        normal = (truth.point_mm - centre) / np.linalg.norm(truth.point_mm - centre)
        view = camera.origin_mm(scene) - truth.point_mm
        view /= np.linalg.norm(view)
        assert np.cross(normal, view + truth.direction) == pytest.approx(np.zeros(3), abs=1e-9)
        if kind == "point":
            assert truth.direction == pytest.approx(
                (light - truth.point_mm) / np.linalg.norm(light - truth.point_mm), abs=1e-12
            )


def test_perspective_outline_is_an_ellipse_stretched_away_from_the_centre():
    scene = Scene(400, 300, (SphereSpec((75.0, 100.0), 25.0, "chrome"),), background_albedo=0.9)
    camera = Perspective(18.0, 36.0)
    outline = sphere_outline(scene, scene.spheres[0], camera)
    a, b = outline.axes
    assert a > b * 1.05 and b > 25.0
    # the major axis points toward the image centre (149.5, 199.5)
    radial = np.array([149.5 - outline.center[0], 199.5 - outline.center[1]])
    major = np.array([np.sin(outline.angle), np.cos(outline.angle)])  # (row, col)
    assert abs(major @ radial) / np.linalg.norm(radial) > 0.999
    # pixels just outside the outline show the plane, just inside show the sphere
    image = render(scene, (0, 0, 1), camera=camera).mean(axis=2)
    t = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    for scale, test in ((1.0 + 2.0 / b, lambda v: v == pytest.approx(0.9, abs=1e-5)), (1.0 - 3.0 / b, lambda v: v < 0.8)):
        ca, sa = np.cos(outline.angle), np.sin(outline.angle)
        col = outline.center[1] + scale * (a * np.cos(t) * ca - b * np.sin(t) * sa)
        row = outline.center[0] + scale * (a * np.cos(t) * sa + b * np.sin(t) * ca)
        for r, c in zip(np.rint(row).astype(int), np.rint(col).astype(int)):
            assert test(image[r, c])


def test_orthographic_outline_is_the_circle():
    scene = default_scene(160, 120)
    for sphere in scene.spheres:
        outline = sphere_outline(scene, sphere)
        assert outline.center == sphere.center and outline.axes == (sphere.radius, sphere.radius)


def test_banded_rendering_equals_cached_rendering(monkeypatch):
    scene = default_scene(150, 120, specular=0.2)
    light = (30.0, 40.0, 120.0)
    whole = render(scene, light, kind="point", camera=Perspective(30.0, 36.0))
    monkeypatch.setattr(sc.rendering, "_CACHE_PIXELS", 100)
    monkeypatch.setattr(sc.rendering, "_BAND_ROWS", 32)
    banded = render(scene, light, kind="point", camera=Perspective(30.0, 36.0))
    np.testing.assert_allclose(banded, whole, atol=1e-6)


def test_project_inverts_pixel_to_plane():
    scene = Scene(64, 48, pixel_size_mm=0.2)
    x, y = sc.pixel_to_plane(scene, 10.0, 20.0)
    assert project(scene, [x, y, 0.0]).tolist() == pytest.approx([10.0, 20.0])
    assert project(scene, [x, y, 0.0], Perspective(50, 36)).tolist() == pytest.approx([10.0, 20.0])


def test_hemisphere_directions_cover_the_dome():
    lights = hemisphere_directions(60, min_elevation_deg=15.0)
    assert np.allclose(np.linalg.norm(lights, axis=1), 1.0)
    assert lights[:, 2].min() >= np.sin(np.radians(15.0)) - 1e-12
    assert (lights[:, 0] > 0).sum() > 20 and (lights[:, 0] < 0).sum() > 20
    with pytest.raises(ValueError, match="count"):
        hemisphere_directions(0)


def test_noise_quantize_and_jpeg_helpers():
    image = render(default_scene(96, 64), (0.2, 0.1, 0.97))
    noisy = add_noise(image, 0.02, seed=7)
    assert noisy.dtype == np.float32
    assert (noisy - image).std() == pytest.approx(0.02, rel=0.1)
    assert np.array_equal(noisy, add_noise(image, 0.02, seed=7))
    assert quantize(image, bits=16).dtype == np.uint16
    jpeg = jpeg_roundtrip(image, quality=90)
    assert jpeg.shape == image.shape and jpeg.dtype == np.float32
    assert 0 < np.abs(jpeg - np.clip(image, 0, 1)).mean() < 0.02
    with pytest.raises(ValueError, match="bits"):
        quantize(image, bits=12)


def test_bad_arguments_are_named():
    scene = default_scene(64, 48)
    with pytest.raises(ValueError, match="material"):
        SphereSpec((1.0, 1.0), 3.0, "gold")
    with pytest.raises(ValueError, match="kind"):
        render(scene, (0, 0, 1), kind="spot")
    with pytest.raises(ValueError, match="light"):
        render(scene, (0, 0, 0))
    with pytest.raises(ValueError, match="spheres"):
        default_scene(64, 48, spheres=3)
    with pytest.raises(ValueError, match="intensity"):
        render(scene, (0, 0, 1), intensity=-1.0)
    assert isinstance(Orthographic().origin_mm(scene), type(None))


def _glossy(roughness, light, albedo=0.5, gloss=1.0):
    scene = Scene(120, 120, (SphereSpec((60.0, 60.0), 50.0, "glossy", roughness=roughness, albedo=albedo, gloss=gloss),),
                  light_size_deg=0.5)
    return scene, render(scene, light)[..., 0]


def test_glossy_sphere_is_diffuse_plus_a_lobe_that_lies_outside_the_mirror_point():
    light = np.array([0.55, 0.0, 0.835])
    light /= np.linalg.norm(light)
    scene, matte = _glossy(0.1, light, gloss=0.0)
    # diffuse alone: albedo * n.l at the disc centre
    assert matte[60, 60] == pytest.approx(0.5 * light[2], abs=0.01)
    truth = highlight_truth(scene, light)[0].position
    peaks = []
    rows, cols = np.mgrid[0:120, 0:120]
    inner = (rows - 60) ** 2 + (cols - 60) ** 2 < 40**2
    for roughness in (0.02, 0.1):
        _, image = _glossy(roughness, light)
        blob = inner & (sc.expose(image, exposure=1.2) >= 1.0)  # what a sensor clips
        peaks.append((float(cols[blob].mean()) - truth[1], int(blob.sum())))
    # a mirror-like lobe clips around the mirror point; a rough one with its diffuse part clips
    # in a wider blob that lies farther out, toward the light (the bias calib.lobe corrects)
    assert abs(peaks[0][0]) < 0.1 and peaks[1][0] > 0.1 and peaks[1][1] > 2 * peaks[0][1]
    with pytest.raises(ValueError, match="roughness"):
        SphereSpec((1.0, 1.0), 1.0, "glossy", roughness=0.0)


def test_lens_blur_and_exposure_with_tone_curves():
    spot = np.zeros((31, 31, 3), np.float32)
    spot[15, 15] = 1.0
    blurred = sc.lens_blur(spot, 2.0)
    assert blurred.sum() == pytest.approx(3.0, rel=1e-4) and blurred[15, 15, 0] < 0.05
    ramp = np.linspace(0.0, 2.0, 50)
    for curve in sc.TONE_CURVES:
        toned = sc.expose(ramp, curve=curve)
        assert toned.max() == 1.0 and np.all(np.diff(toned) >= 0), curve
        assert np.all(toned[ramp >= 1.0] == 1.0)  # saturated at full well
    assert sc.expose(np.array([0.5]), curve="srgb")[0] > 0.7  # the sRGB curve lifts mid-tones
    with pytest.raises(ValueError, match="curve"):
        sc.expose(ramp, curve="log")
