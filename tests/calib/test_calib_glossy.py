"""Glossy spheres: the lobe-corrected highlight, the shading cue, their combination, calib.json."""

import json

import numpy as np
import pytest

from calib import calibrate, calibration_document, read_calib_document
from calib.errors import CalibrationFileError, SphereNotFoundError
from calib.report import spread_verdict
from dome.scene import Scene, SphereSpec, add_noise, expose, lens_blur, quantize, render


def _angles(a, b):
    cos = np.sum(a * b, axis=-1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(b, axis=-1)
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


def _lights():
    out = []
    for elevation, azimuth in ((30, 20), (40, 140), (50, 260), (60, 80), (70, 200), (35, 320)):
        e, a = np.radians(elevation), np.radians(azimuth)
        out.append([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    return np.array(out)


@pytest.fixture(scope="module")
def glossy():
    scene = Scene(170, 150, (SphereSpec((75.0, 85.0), 60.0, "glossy", roughness=0.1, albedo=0.5),), light_size_deg=0.5)
    lights = _lights()
    frames = [quantize(add_noise(expose(lens_blur(render(scene, light), 0.8), exposure=0.9), 0.002, seed=i), bits=16)
              for i, light in enumerate(lights)]
    cal = calibrate(frames, spheres=[(75.0, 85.0, 60.0)], refine=False)
    return scene, lights, cal


def test_the_centroid_puts_glossy_lights_too_low_and_the_lobe_fit_corrects_it(glossy):
    _, lights, cal = glossy
    cues = cal.cues
    assert cal.valid.all()
    low = np.degrees(np.arcsin(cues.centroid[0][:, 2]) - np.arcsin(lights[:, 2]))
    assert np.all(low < 0) and low.mean() < -0.2  # the bias the issue saw on real spheres
    assert _angles(cues.highlight[0], lights).mean() < 0.1
    assert np.all(np.abs(cues.roughness[0] - 0.1) < 0.03)  # the lobe's width is measured
    assert _angles(cal.directions, lights).mean() < 0.15


def test_the_shading_cue_is_independent_and_weighted_by_its_measured_error(glossy):
    _, lights, cal = glossy
    cues = cal.cues
    shading = _angles(cues.shading[0], lights)
    assert np.isfinite(shading).all() and shading.mean() < 1.5
    sigma = cues.shading_sigma_deg[0]
    assert np.all(sigma > 0) and np.all(cues.sigma_deg[0] <= np.minimum(sigma, cues.highlight_sigma_deg[0]) + 1e-9)


def test_the_combination_is_never_worse_than_the_better_cue(glossy):
    _, lights, cal = glossy
    cues = cal.cues
    highlight, shading = _angles(cues.highlight[0], lights), _angles(cues.shading[0], lights)
    # the shading errs alike over the whole disc (0.3-0.7 deg here), which its jackknife misses:
    # its error counts that bias, measured against the highlight, so it cannot pull the lobe off
    assert shading.mean() > 2 * highlight.mean()
    assert np.all(cues.shading_sigma_deg[0] >= 0.5 * shading)
    assert _angles(cal.sphere_directions[0], lights).mean() <= highlight.mean() + 0.005


def test_a_mirror_gets_no_lobe_and_no_shading(synthetic):
    _, lights, frames = synthetic(spheres=1)
    cal = calibrate(frames)
    cues = cal.cues
    # a chrome ball's highlight is a flat-topped disc, the image of the light: no lobe fits it,
    # and the centroid stands; a mirror has no shading to fit
    assert cal.valid.all() and np.isnan(cues.roughness).all() and np.isnan(cues.shading).all()
    assert np.allclose(cues.highlight[0], cues.centroid[0])
    assert _angles(cal.directions, lights).mean() < 0.15


@pytest.fixture(scope="module")
def glossy_srgb():
    """A bright glossy sphere in 8-bit sRGB frames, as a camera's JPEGs (the glossy benchmark's
    sphere, at 10 lights from 20 to 80 deg elevation)."""
    scene = Scene(200, 170, (SphereSpec((85.0, 100.0), 61.2, "glossy", roughness=0.1, albedo=0.5),),
                  light_size_deg=0.5, background_albedo=0.15)
    lights = []
    for k, elevation in enumerate((20, 35, 50, 65, 80)):
        for azimuth in (15.0 * k, 180.0 + 15.0 * k):
            e, a = np.radians(elevation), np.radians(azimuth)
            lights.append([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    lights = np.array(lights)
    frames = [quantize(add_noise(expose(lens_blur(render(scene, light), 1.0), exposure=0.9, curve="srgb"), 0.003,
                                 seed=i), bits=8) for i, light in enumerate(lights)]
    return lights, frames


def test_srgb_frames_are_linearised_before_the_silhouette_fit_and_the_search(glossy_srgb):
    lights, frames = glossy_srgb
    rough = [(86.5, 98.5, 62.4)]
    toned = calibrate(frames, spheres=rough, tone="srgb")
    as_linear = calibrate(frames, spheres=rough)
    # the sRGB curve moves a blurred edge's half-way crossing outward (0.4 px here)
    assert abs(toned.spheres[0].radius - 61.2) < 0.1 < 0.3 < abs(as_linear.spheres[0].radius - 61.2)
    assert _angles(toned.directions, lights).mean() < 0.05 < 0.3 < _angles(as_linear.directions, lights).mean()
    # undone, the bright glossy sphere's highlights stand out of its shading and it is found
    found = calibrate(frames, tone="srgb")
    assert np.hypot(*np.subtract(found.spheres[0].center, (85.0, 100.0))) < 0.1
    assert abs(found.spheres[0].radius - 61.2) < 0.1
    with pytest.raises(SphereNotFoundError):
        calibrate(frames)


def test_a_matte_sphere_gives_the_light_by_its_shading():
    scene = Scene(120, 120, (SphereSpec((60.0, 60.0), 48.0, "glossy", roughness=0.3, albedo=0.7, gloss=0.0),))
    from calib.direction import Camera, sphere_geometry
    from calib.shading import fit_shading
    from calib.silhouette import Sphere

    geometry = sphere_geometry(Sphere((60.0, 60.0), 48.0), Camera(), (120, 120))
    for light in _lights():
        frame = add_noise(render(scene, light)[..., 0], 0.003, seed=2)
        fit = fit_shading(frame, geometry, Camera(), (120, 120), (0, 0), noise=0.003)
        assert _angles(fit.direction, light) < 0.3 and fit.albedo == pytest.approx(0.7, abs=0.02)


def test_calib_json_gives_points_as_x_y_and_both_cues(glossy, tmp_path):
    _, _, cal = glossy
    document = calibration_document(cal)
    assert document["format_version"] == 2
    assert document["spheres"][0]["center_xy"] == pytest.approx([85.0, 75.0])
    item = document["lights"][0]["spheres"][0]
    assert set(item["cues"]) == {"highlight", "shading", "sigma_deg"} and "centroid_xy" in item
    assert item["highlight_xy"][0] > 85.0  # x to the right: the first light is at azimuth 20 deg
    path = tmp_path / "calib.json"
    path.write_text(json.dumps(document))
    assert read_calib_document(path)["spheres"][0]["center_xy"] == document["spheres"][0]["center_xy"]


@pytest.mark.parametrize("text, problem", [
    ("{not json", "calib.json"),
    ('{"format": "rtiflow-dome-profile"}', "not an rtiflow calib.json"),
    ('{"format": "rtiflow-calib", "format_version": 7}', "format_version 7"),
    ('{"format": "rtiflow-calib", "format_version": 1, "spheres": [{"center_rc": 3}]}', "center_rc must be"),
])
def test_bad_calib_json_is_one_line_naming_the_file(tmp_path, text, problem):
    path = tmp_path / "calib.json"
    path.write_text(text)
    with pytest.raises(CalibrationFileError) as caught:
        read_calib_document(path)
    message = str(caught.value)
    assert problem in message and "\n" not in message and "calib.json" in message


def test_the_spread_between_spheres_gets_a_verdict():
    assert spread_verdict({"mean_spread_deg": 0.1}, ["mean"]).endswith("good")
    poor = spread_verdict({"mean_spread_deg": 7.585}, ["mean"])
    assert "poor" in poor and "--sphere" in poor
    near = spread_verdict({"mean_spread_deg": 7.585, "mean_position_residual_px": 0.3}, ["position"])
    assert "as expected" in near and near.endswith("good")
    assert spread_verdict({"mean_spread_deg": None}, ["mean"]) is None
