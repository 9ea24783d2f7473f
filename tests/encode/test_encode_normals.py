"""Photometric stereo (encode.photometric, encode.normals) against analytic surfaces with known normals.

The sphere and the tilted plane are rendered with ``dome.scene`` (a glossy sphere with gloss 0 is
Lambertian; a tilted plane is the scene's flat plane under the lights rotated into the plane's
frame); the sinusoidal relief is shaded here (dome.scene has no analytic height field).
"""

from __future__ import annotations

import functools

import cv2
import numpy as np
import pytest

from dome.scene import Scene, SphereSpec, hemisphere_directions, render
from encode.errors import InputError, OptionError
from encode.normals import (
    FILES,
    compute_normals,
    normals_to_rgb8,
    normals_to_rgb16,
    read_normal_map,
    write_normal_maps,
)
from encode.photometric import ROBUST, angular_error, check_method, fit_normals, fit_pixels
from formats.colour import srgb_decode, srgb_encode

LIGHTS = hemisphere_directions(32, min_elevation_deg=20.0)


def rotation_to_z(normal) -> np.ndarray:
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    v = np.cross(n, [0.0, 0.0, 1.0])
    s, c = np.linalg.norm(v), n[2]
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]]) / s
    return np.eye(3) + s * k + (1 - c) * k @ k


def blinn(normals, strength=0.8, exponent=100.0):
    half = LIGHTS + [0.0, 0.0, 1.0]
    half /= np.linalg.norm(half, axis=1, keepdims=True)
    cos = np.clip(np.einsum("hwc,nc->nhw", normals, half), 0.0, None)
    return strength * cos**exponent * (np.einsum("hwc,nc->nhw", normals, LIGHTS) > 0)


def degrade(images, seed=3):
    rng = np.random.default_rng(seed)
    noisy = np.clip(images + rng.normal(0.0, 0.005, images.shape), 0.0, 1.0)
    return srgb_decode(np.round(srgb_encode(noisy) * 255) / 255).astype(np.float32)


@functools.lru_cache(maxsize=2)
def sphere(gloss=0.0, size=40):
    radius, centre = 0.45 * size, ((size - 1) / 2, (size - 1) / 2)
    spec = SphereSpec(centre, radius, "glossy", roughness=0.1, albedo=0.7, gloss=gloss)
    images = np.stack([render(Scene(size, size, (spec,), background_albedo=0.3, supersample=2), l) for l in LIGHTS])
    rows, cols = np.mgrid[0:size, 0:size].astype(float)
    x, y = (cols - centre[1]) / radius, (centre[0] - rows) / radius
    q = x * x + y * y
    truth = np.stack([x, y, np.sqrt(np.clip(1 - q, 0, None))], -1)
    return images, truth, q


def tilted_plane(tilt_deg, size=16):
    t = np.radians(tilt_deg)
    normal = np.array([np.sin(t), 0.0, np.cos(t)])
    rotate = rotation_to_z(normal)
    images = np.stack([render(Scene(size, size, background_albedo=0.6), rotate @ l) for l in LIGHTS])
    return images, np.broadcast_to(normal, (size, size, 3)).copy()


def relief(size=48, wavelength=24.0, amplitude=2.0, hard=False):
    k = 2 * np.pi / wavelength
    rows, cols = np.mgrid[0:size, 0:size].astype(float)
    x, y = cols, -rows
    hx = amplitude * k * np.cos(k * x) * np.cos(k * y)
    hy = -amplitude * k * np.sin(k * x) * np.sin(k * y)
    truth = np.stack([-hx, -hy, np.ones_like(hx)], -1)
    truth /= np.linalg.norm(truth, axis=-1, keepdims=True)
    albedo = np.stack([0.6 + 0.2 * np.sin(x / 7), 0.5 + 0.2 * np.cos(y / 9), 0.45 + 0 * x], -1)
    shade = np.clip(np.einsum("hwc,nc->nhw", truth, LIGHTS), 0.0, None)
    images = (shade[..., None] * albedo).astype(np.float32)
    if hard:
        images = degrade(images + blinn(truth)[..., None])
    return images, truth, albedo


def all_lit(truth):
    return np.einsum("hwc,nc->nhw", truth, LIGHTS).min(axis=0) > 0.0


# ---------------------------------------------------------------- accuracy without noise


@pytest.mark.parametrize("method", ["lsq", "robust"])
def test_sphere_normals_within_half_a_degree(method):
    images, truth, q = sphere()
    normals, albedo, valid = fit_normals(images, LIGHTS, method=method)
    # least squares where every light reaches the surface; the robust fit also where the
    # sphere's own attached shadows begin (out to 0.9 of the radius)
    region = all_lit(truth) & (q < 0.9**2) if method == "lsq" else q < 0.9**2
    error = angular_error(normals, truth)[region]
    assert region.sum() > 150
    assert error.max() < 0.5, (error.mean(), error.max())
    assert valid[region].all()
    np.testing.assert_allclose(albedo[region], 0.7, atol=0.01)


@pytest.mark.parametrize("method", ["lsq", "robust"])
def test_tilted_plane_normals_within_half_a_degree(method):
    images, truth = tilted_plane(15.0)  # no light below the tilted plane's horizon
    normals, albedo, _ = fit_normals(images, LIGHTS, method=method)
    assert angular_error(normals, truth).max() < 0.5
    assert normals[..., 0].min() > 0.25  # tilted toward +x: positive x component
    np.testing.assert_allclose(albedo, 0.6, atol=0.005)


@pytest.mark.parametrize("method", ["lsq", "robust"])
def test_sinusoidal_relief_normals_within_half_a_degree(method):
    images, truth, albedo_truth = relief()
    normals, albedo, _ = fit_normals(images, LIGHTS, method=method)
    region = all_lit(truth) if method == "lsq" else np.ones(truth.shape[:2], bool)
    assert region.mean() > 0.5
    assert angular_error(normals, truth)[region].max() < 0.5
    np.testing.assert_allclose(albedo[region], albedo_truth[region], atol=0.01)


def test_plain_least_squares_fails_where_attached_shadows_are():
    """The check above is not trivially passed: lsq is biased where lights fall below the horizon."""
    images, truth = tilted_plane(50.0)
    lsq = angular_error(fit_normals(images, LIGHTS, method="lsq")[0], truth).mean()
    robust = angular_error(fit_normals(images, LIGHTS)[0], truth).mean()
    assert lsq > 3.0 and robust < 0.5, (lsq, robust)


# ---------------------------------------------------------------- robust against shadows, highlights


def test_robust_beats_least_squares_on_a_glossy_sphere():
    images, truth, q = sphere(gloss=1.0)
    region = q < 0.9**2
    lsq = angular_error(fit_normals(images, LIGHTS, method="lsq")[0], truth)[region]
    robust = angular_error(fit_normals(images, LIGHTS, method="robust")[0], truth)[region]
    assert np.median(robust) < 0.5 * np.median(lsq)
    assert robust.mean() < 0.4 * lsq.mean(), (robust.mean(), lsq.mean())


def test_robust_beats_least_squares_with_highlights_and_noise():
    images, truth, _ = relief(hard=True)
    errors = {m: angular_error(fit_normals(images, LIGHTS, method=m)[0], truth) for m in ("lsq", "trimmed", "irls")}
    assert errors["irls"].mean() < 0.5 * errors["lsq"].mean(), {m: e.mean() for m, e in errors.items()}
    assert errors["trimmed"].mean() < errors["lsq"].mean()
    assert errors[ROBUST].mean() <= min(errors["trimmed"].mean(), errors["irls"].mean()) + 1e-9


def test_cast_shadow_and_highlight_in_one_pixel_are_left_out():
    n = np.array([0.3, -0.4, 0.866])
    n /= np.linalg.norm(n)
    y = 0.5 * np.clip(LIGHTS @ n, 0, None)
    y[[2, 9, 17]] = 0.0  # cast shadows
    y[[5, 11]] += 0.8  # highlights
    samples = np.repeat(y[:, None, None], 3, axis=1).astype(np.float32)
    assert angular_error(fit_pixels(samples, LIGHTS, method="lsq").normals[0], n) > 2.0
    fit = fit_pixels(samples, LIGHTS)
    assert angular_error(fit.normals[0], n) < 0.05
    assert abs(fit.albedo[0, 0] - 0.5) < 0.005


def test_dark_or_degenerate_pixels_are_invalid_and_flat():
    samples = np.zeros((len(LIGHTS), 3, 2), np.float32)
    samples[:, :, 1] = 0.4 * LIGHTS[:, 2:3]
    fit = fit_pixels(samples, LIGHTS)
    assert fit.valid.tolist() == [False, True]
    assert fit.normals[0].tolist() == [0.0, 0.0, 1.0] and fit.albedo[0].tolist() == [0.0, 0.0, 0.0]


def test_mask_leaves_the_outside_flat():
    images, truth, _ = relief(size=16)
    mask = np.zeros((16, 16), bool)
    mask[4:12, 4:12] = True
    normals, albedo, valid = fit_normals(images, LIGHTS, method="lsq", mask=mask)
    assert valid.tolist() == mask.tolist()
    assert (normals[~mask] == [0, 0, 1]).all() and (albedo[~mask] == 0).all()


def test_bad_arguments_raise_encode_errors():
    with pytest.raises(OptionError, match="method"):
        check_method("median")
    with pytest.raises(InputError, match="lights"):
        fit_pixels(np.zeros((4, 3, 1), np.float32), LIGHTS[:5])
    with pytest.raises(InputError, match="at least 6"):
        fit_pixels(np.zeros((4, 3, 1), np.float32), LIGHTS[:4])
    with pytest.raises(InputError, match="plane"):
        fit_pixels(np.zeros((6, 3, 1), np.float32), [[1, 0, 1]] * 3 + [[0, 0, 1]] * 3)


# ---------------------------------------------------------------- files


def write_stack(folder, images, *, bits=16):
    paths = []
    for i, image in enumerate(images):
        path = folder / f"led-{i + 1:03d}.png"
        if bits == 16:
            data = np.round(np.clip(image, 0, 1) * 65535).astype(np.uint16)
        else:
            data = np.round(srgb_encode(np.clip(image, 0, 1)) * 255).astype(np.uint8)
        cv2.imwrite(str(path), data[..., ::-1])
        paths.append(path)
    return paths


def test_compute_normals_from_files_band_by_band(tmp_path):
    images, truth, albedo_truth = relief(size=40)
    paths = write_stack(tmp_path, images, bits=16)
    seen = []
    maps = compute_normals(paths, LIGHTS, progress=lambda done, total: seen.append((done, total)),
                           band_bytes=40 * 32 * 3 * 5)  # 5-row bands: 8 of them
    assert seen[-1] == (32 + 8, 32 + 8) and len(seen) == 40
    error = angular_error(maps.normals, truth)
    assert np.median(error) < 0.3 and error.max() < 1.5  # through 8-bit sRGB in the stack
    assert maps.method == ROBUST and maps.valid.all()
    np.testing.assert_allclose(maps.albedo, albedo_truth, atol=0.02)
    stored = np.round(srgb_encode(np.clip(images, 0, 1)) * 255)  # what the stack holds
    assert np.abs(maps.mean.astype(float) - stored.mean(axis=0)).max() <= 1.0
    assert np.abs(maps.median.astype(float) - np.median(stored, axis=0)).max() <= 1.0


def test_compute_normals_refuses_a_mask_of_another_size(tmp_path):
    paths = write_stack(tmp_path, relief(size=8)[0], bits=8)
    with pytest.raises(InputError, match="mask"):
        compute_normals(paths, LIGHTS, mask=np.ones((4, 4), bool))
    with pytest.raises(InputError, match="lights"):
        compute_normals(paths[:-1], LIGHTS)


def test_written_maps_round_trip_and_keep_the_convention(tmp_path):
    images, truth = tilted_plane(20.0, size=8)
    paths = write_stack(tmp_path, images, bits=16)
    maps = compute_normals(paths, LIGHTS, method="lsq")
    written = write_normal_maps(maps, tmp_path / "out")
    assert [p.name for p in written] == list(FILES)
    normals_png = cv2.imread(str(written[0]), cv2.IMREAD_UNCHANGED)
    assert normals_png.dtype == np.uint16 and normals_png.shape == (8, 8, 3)
    red, green = normals_png[..., 2] / 65535, normals_png[..., 1] / 65535  # OpenCV's BGR
    assert red.min() > 0.6 and abs(green - 0.5).max() < 0.01  # tilted to +x: red > 0.5
    back = read_normal_map(written[0])
    assert angular_error(back, maps.normals).max() < 0.01
    for path in written[1:]:
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        assert image.dtype == np.uint8 and image.shape == (8, 8, 3)
    assert not [p for p in (tmp_path / "out").iterdir() if p.name.startswith(".")]  # nothing staged left


def test_relight_8_bit_encoding():
    normals = np.array([[[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [-0.6, 0.8, 0.0]]])
    assert normals_to_rgb8(normals).tolist() == [[[127, 127, 255], [255, 127, 127], [51, 229, 127]]]
    assert normals_to_rgb8(normals).dtype == np.uint8
    assert normals_to_rgb16(normals)[0, 2].tolist() == [13107, 58982, 32768]


def test_encode_with_normals_puts_them_in_the_bundle(tmp_path):
    """``encode --normals``: the same fit as compute_normals, on the encoder's own stack, as normals.png."""
    from encode.bundle import read_bundle
    from encode.encoder import encode_folder_to
    from encode.options import EncodeOptions

    images, truth, _ = relief(size=40)
    paths = write_stack(tmp_path, images, bits=16)
    out = encode_folder_to(tmp_path / "bundle", paths, LIGHTS, EncodeOptions(method="hsh", normals=True, holdout=8))
    bundle = read_bundle(out)
    assert (out / "normals.png").is_file() and bundle.normals.shape == (40, 40, 3)
    assert bundle.info.extra["normals"] == {"file": "normals.png", "method": ROBUST, "fit_lights": len(LIGHTS) - 4}
    fit = [i for i in range(len(LIGHTS)) if i % 8 != 7]  # the held-out lights are not used
    expected = normals_to_rgb8(compute_normals([paths[i] for i in fit], LIGHTS[fit]).normals)
    np.testing.assert_array_equal(bundle.normals, expected)
    decoded = bundle.normals.astype(float) / 255 * 2 - 1
    decoded /= np.linalg.norm(decoded, axis=2, keepdims=True)
    assert np.median(angular_error(decoded, truth)) < 1.0  # 8-bit storage
