"""The reference renderer against analytic values for every bundle type (reference §3)."""

import sys
from pathlib import Path

import numpy as np
import pytest

import encode.render as render_module
from encode.bundle import read_bundle, write_bundle
from encode.errors import BundleError
from encode.quantise import dequantise_planes
from encode.render import normalise_light, plane_weights, render, to_uint8
from encode.weights import adaptive_rbf_weights, octahedral_directions
import encode_bundle_builders as builders  # tests/encode, on sys.path via conftest.py


LIGHTS = [np.array(v) / np.linalg.norm(v) for v in ([0, 0, 1], [0.5, 0.3, 0.8], [-0.6, 0.2, 0.77], [0.1, -0.9, 0.4])]


@pytest.fixture(params=builders.CASES, ids=builders.case_id)
def case(request):
    return builders.build(*request.param)


def _dequantised(bundle):
    info = bundle.info
    c = dequantise_planes(bundle.planes[..., : info.nplanes], info.scale, info.bias).astype(np.float64)
    if info.colorspace == "lrgb":
        c[..., :3] = bundle.planes[..., :3]
    return c


def test_in_memory_render_matches_the_formula_exactly(case):
    coeffs = _dequantised(case.bundle)
    for light in LIGHTS:
        image = render(case.bundle, light)
        assert image.shape == (builders.HEIGHT, builders.WIDTH, 3) and image.dtype == np.float32
        np.testing.assert_allclose(image, case.expected(light, coeffs), atol=2e-3 * 255, rtol=1e-4)


def test_write_read_render_matches_the_analytic_value(case, tmp_path):
    back = read_bundle(write_bundle(tmp_path / "b", case.bundle))
    info = case.bundle.info
    for light in LIGHTS:
        truth = case.expected(light, case.coeffs)
        image = render(back, light, dtype=np.float64)
        matrix, _ = plane_weights(info, light)
        # quantisation (half a step) plus a few JPEG steps on each plane, weighted
        step = np.abs(matrix).sum(axis=1) * info.scale
        if info.colorspace == "lrgb":
            step = step * 1.1 + np.abs(truth).max() / 255 * 3
        bound = 4 * float(step.sum()) + 1e-6
        err = np.abs(image - truth)
        assert err.max() <= bound, (err.max(), bound)
        assert err.mean() <= 1.5, err.mean()


def test_pca_render_at_a_basis_sample_is_that_sample(tmp_path):
    case = builders.build("bilinear", "mrgb", 12)
    info = case.bundle.info
    from encode.quantise import dequantise_basis

    mean, vectors = dequantise_basis(info.basis, info.range)
    coeffs = _dequantised(case.bundle)
    node = 14
    image = render(case.bundle, octahedral_directions(info.resolution)[node], dtype=np.float64)
    direct = mean[node] + np.einsum("hwp,pk->hwk", coeffs, vectors[:, node, :])
    np.testing.assert_allclose(image, direct, atol=1e-4)


def test_rbf_with_a_narrow_sigma_reproduces_the_capture_light():
    case = builders.build("rbf", "mrgb", 9)
    info = case.bundle.info
    from encode.quantise import dequantise_basis

    info.sigma = 0.01
    mean, vectors = dequantise_basis(info.basis, info.range)
    coeffs = _dequantised(case.bundle)
    i = 7
    image = render(case.bundle, info.lights[i], dtype=np.float64)
    np.testing.assert_allclose(image, mean[i] + np.einsum("hwp,pk->hwk", coeffs, vectors[:, i, :]), atol=1e-4)


def test_adaptive_kernel_is_openlime_and_differs_from_sigma():
    case = builders.build("rbf", "mrgb", 9)
    info = case.bundle.info
    light = LIGHTS[1]
    sigma_image = render(case.bundle, light)
    adaptive_image = render(case.bundle, light, rbf_kernel="adaptive")
    assert np.abs(sigma_image - adaptive_image).mean() > 0.5
    from encode.quantise import dequantise_basis

    mean, vectors = dequantise_basis(info.basis, info.range)
    w = adaptive_rbf_weights(light, info.lights)[0]
    coeffs = _dequantised(case.bundle)
    expected = w @ mean + np.einsum("hwp,pk->hwk", coeffs, np.tensordot(w, vectors, axes=(0, 1)))
    np.testing.assert_allclose(adaptive_image, expected, atol=0.05)
    info.sigma = None
    with pytest.raises(BundleError, match="no 'sigma'"):
        render(case.bundle, light)
    assert render(case.bundle, light, rbf_kernel="adaptive").shape == sigma_image.shape


def test_mycc_uses_only_each_slot_channel():
    case = builders.build("rbf", "mycc", (4, 1, 1))
    info = case.bundle.info
    clean = render(case.bundle, LIGHTS[2])
    # Off-channel basis bytes must be ignored, as relight's shaders do.
    noisy = info.basis.copy()
    for p in range(info.nplanes):
        k = p % 3 if p < 3 else 0
        for other in {0, 1, 2} - {k}:
            noisy[p + 1, :, other] = 200
    info.basis = noisy
    np.testing.assert_allclose(render(case.bundle, LIGHTS[2]), clean, atol=1e-4)


def test_tiles_and_regions_give_the_same_pixels(monkeypatch):
    case = builders.build("hsh", "rgb", 27)
    full = render(case.bundle, LIGHTS[1])
    monkeypatch.setattr(render_module, "TILE_VALUES", 27 * builders.WIDTH * 3)  # 3-row tiles
    calls = []
    tiled = render(case.bundle, LIGHTS[1], progress=lambda done, total: calls.append((done, total)))
    np.testing.assert_array_equal(tiled, full)
    assert calls[-1] == (14, 14) and len(calls) == 14
    part = render(case.bundle, LIGHTS[1], region=(slice(5, 17), slice(10, 50)))
    np.testing.assert_allclose(part, full[5:17, 10:50], atol=1e-4)


def test_a_render_into_a_given_buffer_is_the_same_render(case):
    """``out=`` (one buffer for many renders, as evaluate does) changes nothing but the memory."""
    bundle = case.bundle
    info = bundle.info
    buffer = np.full((info.height, info.width, 3), np.nan, np.float32)
    for light in LIGHTS:
        result = render(bundle, light, out=buffer)
        assert result is buffer
        np.testing.assert_array_equal(buffer, render(bundle, light))
    part = np.empty((12, 40, 3), np.float32)
    region = (slice(5, 17), slice(10, 50))
    np.testing.assert_array_equal(render(bundle, LIGHTS[1], region=region, out=part),
                                  render(bundle, LIGHTS[1], region=region))


@pytest.mark.parametrize("make", [lambda shape: np.empty(shape, np.float64),
                                  lambda shape: np.empty((shape[0] + 1, *shape[1:]), np.float32),
                                  lambda shape: np.empty((shape[1], shape[0], 3), np.float32).transpose(1, 0, 2)],
                         ids=["float64", "one row more", "not contiguous"])
def test_a_buffer_of_the_wrong_kind_is_refused(make):
    bundle = builders.build("ptm", "rgb", 9).bundle
    with pytest.raises(ValueError, match="out must be a C-contiguous float32 array"):
        render(bundle, LIGHTS[0], out=make((bundle.info.height, bundle.info.width, 3)))


def test_light_is_normalised():
    case = builders.build("ptm", "rgb", 18)
    np.testing.assert_allclose(render(case.bundle, [1.0, 0.6, 1.6]), render(case.bundle, [0.5, 0.3, 0.8]), atol=1e-4)


def test_a_huge_or_tiny_light_is_still_its_direction():
    """The length is taken after scaling by the largest component: 1e308 does not overflow."""
    case = builders.build("hsh", "rgb", 12)
    expected = render(case.bundle, [0.5, 0.3, 0.8])
    np.testing.assert_allclose(render(case.bundle, [5e307, 3e307, 8e307]), expected, atol=1e-4)
    np.testing.assert_allclose(render(case.bundle, [5e-8, 3e-8, 8e-8]), expected, atol=1e-4)
    assert normalise_light([1e308, 1e308, 1e308]) == pytest.approx([3 ** -0.5] * 3)


@pytest.mark.parametrize(
    "kwargs, light, match",
    [
        ({}, [0, 0, 0], "zero vector"),
        ({}, [1e-12, 0, 0], "zero vector"),
        ({}, [0, 1], "3 finite"),
        ({}, [np.nan, 0, 1], "3 finite"),
        ({}, [0, -np.inf, 1], "3 finite"),
        ({}, ["up", 0, 1], "3 finite"),
        ({"rbf_kernel": "gauss"}, [0, 0, 1], "rbf_kernel"),
        ({"region": (slice(3, 3), slice(None))}, [0, 0, 1], "region"),
    ],
)
def test_bad_arguments(kwargs, light, match):
    case = builders.build("ptm", "rgb", 9)
    with pytest.raises(ValueError, match=match):
        render(case.bundle, light, **kwargs)


def test_to_uint8_rounds_or_truncates():
    values = np.array([-1.0, 0.49, 0.5, 1.5, 254.6, 255.2, 400.0, np.nan])
    assert to_uint8(values).tolist() == [0, 0, 0, 2, 255, 255, 255, 0]
    assert to_uint8(values, truncate=True).tolist() == [0, 0, 0, 1, 254, 255, 255, 0]
    assert to_uint8(values.astype(np.float32)).dtype == np.uint8


def _lambertian_stack(folder, count=36, height=40, width=48):
    """Write a Lambertian relief with colour variation under ``count`` lights as 8-bit PNGs."""
    import cv2

    rows, cols = np.mgrid[0:height, 0:width]
    hx = 0.6 * np.sin(2 * np.pi * cols / width)
    hy = 0.5 * np.cos(2 * np.pi * rows / height)
    normals = np.stack([-hx, -hy, np.ones_like(hx)], -1)
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    albedo = np.stack([0.8 + 0.1 * np.sin(cols / 7), 0.6 + 0.1 * np.cos(rows / 5), np.full_like(hx, 0.4)], -1)
    lights = builders.dome(count)
    paths, images = [], []
    for k, light in enumerate(lights):
        image = np.rint(np.clip(255 * albedo * np.clip(normals @ light, 0, None)[..., None], 0, 255))
        path = folder / f"img{k:02d}.png"
        cv2.imwrite(str(path), image[..., ::-1].astype(np.uint8))
        paths.append(path)
        images.append(image)
    return paths, lights, images


@pytest.mark.parametrize("method, min_psnr", [("ptm", 26), ("lptm", 26), ("hsh", 34), ("rbf", 40),
                                               ("bilinear", 33), ("ycc", 33)])
def test_end_to_end_encode_write_read_render_gives_back_the_input(tmp_path, method, min_psnr):
    from encode.encoder import encode_images
    from encode.quality import psnr

    paths, lights, images = _lambertian_stack(tmp_path)
    bundle = encode_images(paths, lights, method=method)
    back = read_bundle(write_bundle(tmp_path / method, bundle))
    values = [psnr(images[k], to_uint8(render(back, lights[k]))) for k in (0, 10, 20, 35)]
    assert np.mean(values) >= min_psnr, values
