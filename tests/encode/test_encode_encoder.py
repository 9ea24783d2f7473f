"""The encoding pipeline: analytic stacks come back through write -> read -> render."""

from __future__ import annotations

import functools
import json

import cv2
import numpy as np
import pytest

from encode.bundle import read_bundle, write_bundle
from formats.colour import srgb_encode
from encode.encoder import encode_folder_to, encode_images, holdout_indices
from encode.errors import InputError, OptionError
from encode.options import EncodeOptions
from encode.render import render
from encode.weights import hsh_weights, ptm_weights
import encode_bundle_builders as builders  # tests/encode, on sys.path via conftest.py

H, W, N = 40, 56, 30


dome = functools.partial(builders.dome, seed=0, reach=1 - np.sin(np.radians(20)))  # above 20° elevation

LIGHTS = dome(N)


def fields(k: int, seed: int = 0) -> np.ndarray:
    """k smooth fields in [-1, 1] over the image, shape (H, W, k)."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:H, 0:W] / max(H, W)
    a, b, c, d = rng.uniform(1, 4, size=(4, k))
    return np.sin(a * x[..., None] + c) * np.cos(b * y[..., None] + d)


def ptm_stack() -> np.ndarray:
    coef = 15 * fields(18).reshape(H, W, 6, 3)
    coef[:, :, 0] = 130 + 30 * coef[:, :, 0] / 15
    return np.einsum("nt,hwtc->nhwc", ptm_weights(LIGHTS, 6), coef)


def hsh_stack() -> np.ndarray:
    coef = 12 * fields(27, 1).reshape(H, W, 9, 3)
    coef[:, :, 0] = 300 + 40 * coef[:, :, 0] / 12
    return np.einsum("nt,hwtc->nhwc", hsh_weights(LIGHTS, 9), coef)


def lptm_stack() -> np.ndarray:
    f = fields(8, 2)
    colour = 0.5 + 0.3 * f[..., :3]
    poly = 180 + np.einsum("nt,hwt->nhw", ptm_weights(LIGHTS, 6)[:, 1:], 25 * f[..., 3:8])
    return colour[None] * poly[..., None]


def lowrank_stack() -> np.ndarray:
    """Three light functions (1, lx, ly) with colour fields: rank 3 per channel."""
    coef = 40 * fields(9, 3).reshape(H, W, 3, 3)
    coef[:, :, 0] = 120 + 30 * coef[:, :, 0] / 40
    basis = np.stack([np.ones(N), LIGHTS[:, 0], LIGHTS[:, 1]], 1)
    return np.einsum("nk,hwkc->nhwc", basis, coef)


def write_stack(folder, stack, ext: str = "png") -> list:
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, image in enumerate(stack):
        path = folder / f"im{i:02d}.{ext}"
        rgb = np.clip(np.round(image), 0, 255).astype(np.uint8)
        cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        paths.append(path)
    return paths


def round_trip_errors(tmp_path, stack, method, **options):
    paths = write_stack(tmp_path / "in", stack)
    bundle = encode_images(paths, LIGHTS, method=method, **options)
    back = read_bundle(write_bundle(tmp_path / "out", bundle))
    errors = np.array([np.clip(render(back, LIGHTS[i]), 0, 255) - stack[i] for i in range(N)])
    return back, np.sqrt(np.mean(errors**2)), np.abs(errors).max()


@pytest.mark.parametrize(
    ("make", "method", "options", "rmse_max"),
    [
        (ptm_stack, "ptm", {}, 0.5),
        (hsh_stack, "hsh", {}, 0.5),
        (lptm_stack, "lptm", {}, 0.7),
        (lowrank_stack, "rbf", {"planes": 9, "sigma": 0.01}, 0.5),
        (lowrank_stack, "bilinear", {"planes": 9}, 0.5),
        (lowrank_stack, "ycc", {"planes": 12}, 0.5),
        (lowrank_stack, "ycc", {"planes": 12, "ycc_base": "rbf", "sigma": 0.01}, 0.5),
    ],
    ids=["ptm", "hsh", "lptm", "rbf", "bilinear", "ycc-bilinear", "ycc-rbf"],
)
def test_analytic_stack_comes_back_within_quantisation_error(tmp_path, make, method, options, rmse_max):
    stack = make()
    assert 10 < stack.min() and stack.max() < 245
    back, rmse, worst = round_trip_errors(tmp_path, stack, method, **options)
    assert rmse < rmse_max
    assert worst < 7
    assert back.info.extra["method"] == method


def test_bundle_types_and_colorspaces(tmp_path):
    paths = write_stack(tmp_path / "in", lowrank_stack())
    expected = {
        "ptm": ("ptm", "rgb", 18),
        "lptm": ("ptm", "lrgb", 9),
        "hsh": ("hsh", "rgb", 27),
        "rbf": ("rbf", "mrgb", 18),
        "bilinear": ("bilinear", "mrgb", 12),
        "ycc": ("bilinear", "mycc", 18),
    }
    for method, (kind, space, planes) in expected.items():
        info = encode_images(paths, LIGHTS, method=method).info
        assert (info.type, info.colorspace, info.nplanes) == (kind, space, planes)
    info = encode_images(paths, LIGHTS, method="ycc", ycc_planes=(4, 1)).info
    assert info.yccplanes == (4, 1, 1)
    assert "OpenLIME" in info.extra["warnings"][0]
    assert encode_images(paths, LIGHTS, method="bilinear", planes=6, resolution=5).info.resolution == 5


def test_rbf_sigma_is_cross_validated_and_beats_a_tiny_kernel_at_held_out_lights(tmp_path):
    stack = lowrank_stack()
    paths = write_stack(tmp_path / "in", stack)
    held = holdout_indices(N, 5)
    chosen = encode_images(paths, LIGHTS, method="rbf", planes=9, holdout=5)
    tiny = encode_images(paths, LIGHTS, method="rbf", planes=9, holdout=5, sigma=0.02)
    record = chosen.info.extra["sigma"]
    assert record["chosen_by"] == "leave-one-light-out"
    assert chosen.info.sigma == record["value"]
    assert tiny.info.extra["sigma"]["chosen_by"] == "given"

    def held_rmse(bundle):
        return np.sqrt(np.mean([(np.clip(render(bundle, LIGHTS[i]), 0, 255) - stack[i]) ** 2 for i in held]))

    assert held_rmse(chosen) < 0.7 * held_rmse(tiny)


def test_holdout_is_left_out_and_recorded(tmp_path):
    paths = write_stack(tmp_path / "in", lowrank_stack())
    bundle = encode_images(paths, LIGHTS, method="rbf", planes=9, holdout=4)
    held = [3, 7, 11, 15, 19, 23, 27]
    assert bundle.info.extra["holdout"] == {"every": 4, "indices": held}
    assert bundle.info.extra["fit_lights"] == N - len(held)
    fit = np.setdiff1d(np.arange(N), held)
    np.testing.assert_allclose(bundle.info.lights, LIGHTS[fit])
    assert bundle.info.basis.shape == (10, N - len(held), 3)


def test_holdout_indices():
    assert holdout_indices(12, 6).tolist() == [5, 11]
    assert holdout_indices(5, 6).tolist() == []
    with pytest.raises(OptionError, match="holdout") as caught:
        holdout_indices(12, 1)
    assert caught.value.option == "holdout"


def test_workers_bands_and_sample_budget_do_not_change_a_full_sample_result(tmp_path):
    paths = write_stack(tmp_path / "in", ptm_stack())
    one = encode_images(paths, LIGHTS, method="ptm", workers=1)
    two = encode_images(paths, LIGHTS, method="ptm", workers=2, band_bytes=W * N * 3 * 3)
    diff = np.abs(one.planes.astype(int) - two.planes)  # float32 BLAS sums may round differently
    assert diff.max() <= 1 and np.count_nonzero(diff) < 1e-3 * diff.size
    np.testing.assert_array_equal(one.info.scale, two.info.scale)
    small = encode_images(paths, LIGHTS, method="bilinear", sample_budget="300px", band_bytes=1)
    assert small.info.extra["sample_pixels"] == 300
    assert encode_images(paths, LIGHTS, method="rbf", sample_budget="0.05").info.extra["sample_pixels"] < H * W


def test_sixteen_bit_linear_input_is_encoded_in_srgb(tmp_path):
    stack = ptm_stack()
    linear = (srgb_decode_255(stack) * 65535).round().astype(np.uint16)
    folder = tmp_path / "in16"
    folder.mkdir()
    paths = []
    for i, image in enumerate(linear):
        paths.append(folder / f"im{i:02d}.png")
        cv2.imwrite(str(paths[-1]), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    bundle = encode_images(paths, LIGHTS, method="ptm")
    assert bundle.info.colorprofile == "sRGB"
    assert bundle.info.extra["input_space"] == "linear"
    assert bundle.info.extra["input_bits"] == 16
    rendered = np.clip(render(bundle, LIGHTS[0]), 0, 255)
    assert np.sqrt(np.mean((rendered - stack[0]) ** 2)) < 0.6
    linear_out = encode_images(paths, LIGHTS, method="ptm", colorprofile="RGB")
    assert linear_out.info.colorprofile == "RGB"
    expected = srgb_decode_255(stack[0]) * 255
    assert np.sqrt(np.mean((np.clip(render(linear_out, LIGHTS[0]), 0, 255) - expected) ** 2)) < 0.8


def srgb_decode_255(values):
    from formats.colour import srgb_decode

    return srgb_decode(np.clip(values, 0, 255) / 255.0)


def test_srgb_helper_is_the_inverse_used():
    assert np.allclose(srgb_encode(srgb_decode_255(np.array([0.0, 100.0, 255.0]))) * 255, [0, 100, 255])


def test_encode_folder_to_writes_atomically_and_cleans_the_stack(tmp_path):
    paths = write_stack(tmp_path / "in", ptm_stack())
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    out = encode_folder_to(tmp_path / "out", paths, LIGHTS, method="hsh", tmp_dir=scratch)
    info = json.loads((out / "info.json").read_text())
    assert info["type"] == "hsh" and info["rtiflow"]["input_space"] == "srgb"
    assert sorted(p.name for p in out.iterdir()) == ["info.json"] + [f"plane_{j}.jpg" for j in range(9)]
    assert list(scratch.iterdir()) == []
    with pytest.raises(InputError, match="already exists"):
        encode_folder_to(tmp_path / "out", paths, LIGHTS, method="hsh")
    encode_folder_to(tmp_path / "out", paths, LIGHTS, method="ptm", overwrite=True)
    assert json.loads((out / "info.json").read_text())["type"] == "ptm"
    paths[5].write_bytes(b"not an image at all")
    with pytest.raises(InputError, match="im05.png"):
        encode_folder_to(tmp_path / "out2", paths, LIGHTS, method="rbf", tmp_dir=scratch)
    assert not (tmp_path / "out2").exists()
    assert list(scratch.iterdir()) == []


def test_progress_reports_every_image_and_band(tmp_path):
    paths = write_stack(tmp_path / "in", ptm_stack())
    calls = []
    encode_images(paths, LIGHTS, method="ptm", progress=lambda d, t: calls.append((d, t)), band_bytes=W * N * 3 * 10)
    total = N + 4  # 40 rows in bands of 10
    assert calls == [(i, total) for i in range(1, total + 1)]


def test_an_encode_options_object_or_its_keywords_encode_the_same(tmp_path):
    paths = write_stack(tmp_path / "in", lowrank_stack())
    options = EncodeOptions(method="ycc", ycc_planes=(3, 3), holdout=5, workers=1)
    given = encode_images(paths, LIGHTS, options)
    keywords = encode_images(paths, LIGHTS, method="ycc", ycc_planes=(3, 3), holdout=5, workers=1)
    assert given.info.extra == keywords.info.extra and given.info.yccplanes == (3, 3, 3)
    np.testing.assert_array_equal(given.info.scale, keywords.info.scale)
    np.testing.assert_array_equal(given.planes, keywords.planes)
    with pytest.raises(TypeError, match="not both"):
        encode_images(paths, LIGHTS, options, quality=80)
    with pytest.raises(TypeError, match="must be an EncodeOptions"):
        encode_images(paths, LIGHTS, {"method": "ptm"})
    with pytest.raises(OptionError, match="planes: ptm takes 9 or 18, got 27") as caught:
        encode_folder_to(tmp_path / "out", paths, LIGHTS, method="ptm", planes=27)
    assert caught.value.option == "planes" and not (tmp_path / "out").exists()


def test_polynomial_ridge_is_cross_validated_or_given(tmp_path):
    paths = write_stack(tmp_path / "in", hsh_stack())
    chosen = encode_images(paths, LIGHTS, method="hsh").info.extra["ridge"]
    assert chosen["chosen_by"] == "leave-one-light-out" and chosen["value"] == 0.0  # exact HSH data
    assert EncodeOptions(method="hsh", regularisation=0.0).regularisation == 0.0
    given = encode_images(paths, LIGHTS, method="lptm", regularisation=0.1).info.extra["ridge"]
    assert given == {"value": 0.1, "chosen_by": "given"}


def test_too_few_fit_lights(tmp_path):
    paths = write_stack(tmp_path / "in", ptm_stack()[:8])
    with pytest.raises(InputError, match="needs at least 9 fit lights"):
        encode_images(paths, LIGHTS[:8], method="hsh")
