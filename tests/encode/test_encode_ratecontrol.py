"""Rate control: plane importance, measured curves, and qualities chosen at equal slope."""

from __future__ import annotations

import io

import cv2
import numpy as np
import pytest
from PIL import Image

from encode.bundle import Bundle, BundleInfo, read_info
from encode.encoder import encode_folder_to
from encode.options import EncodeOptions
from encode.ratecontrol import (
    QUALITIES,
    PlaneCurves,
    choose_qualities,
    jpeg_bytes,
    measure_curves,
    plane_importance,
)
from encode.render import render


def smooth_planes(height=96, width=128, njpegs=3, seed=0):
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:height, 0:width] / 16.0
    planes = []
    for p in range(3 * njpegs):
        field = 128 + 60 * np.sin(x * (1 + p % 3) + rng.uniform(0, 6)) * np.cos(y * (1 + p // 3) / 2)
        planes.append(field + rng.normal(0, 4, field.shape))
    return np.clip(np.stack(planes, -1), 0, 255).astype(np.uint8)


def ptm_info(height=96, width=128, scale=None):
    nplanes = 9
    lights = np.array([[0, 0, 1], [0.5, 0, 0.866], [0, 0.5, 0.866], [-0.5, 0, 0.866]], float)
    return BundleInfo(type="ptm", colorspace="rgb", width=width, height=height, nplanes=nplanes,
                      scale=np.ones(nplanes) if scale is None else scale, bias=np.zeros(nplanes), lights=lights)


def test_importance_predicts_the_rendered_error_of_a_plane_error():
    info = ptm_info(height=8, width=8, scale=np.linspace(2.0, 0.5, 9))
    base = np.full((8, 8, 9), 128, np.uint8)
    weights = plane_importance(info)
    for p in (0, 4, 8):
        shifted = base.copy()
        shifted[..., p] += 10
        errors = [((render(Bundle(info, shifted), l) - render(Bundle(info, base), l)) ** 2).mean() for l in info.lights]
        assert np.mean(errors) == pytest.approx(weights[p] * 100, rel=1e-5)


def test_measured_curves_are_the_real_jpeg_sizes_and_fall_with_quality():
    planes = smooth_planes()
    info = ptm_info()
    curves = measure_curves(planes, info, qualities=(40, 70, 95))
    for j in range(3):
        sizes = [len(jpeg_bytes(planes[..., 3 * j:3 * j + 3], q, keep_rgb=False)) for q in (40, 70, 95)]
        assert curves.nbytes[j].tolist() == pytest.approx(sizes)
    assert np.all(np.diff(curves.nbytes, axis=1) > 0)
    assert np.all(np.diff(curves.distortion, axis=1) < 0)


def test_large_planes_are_measured_on_tiles_within_a_few_percent():
    planes = smooth_planes(height=1024, width=768, njpegs=3)
    curves = measure_curves(planes, ptm_info(1024, 768), qualities=(60, 90))
    for j in range(3):
        real = [len(jpeg_bytes(planes[..., 3 * j : 3 * j + 3], q, keep_rgb=False)) for q in (60, 90)]
        assert curves.nbytes[j].tolist() == pytest.approx(real, rel=0.05)


def test_byte_budget_is_met_with_the_least_distortion():
    planes = smooth_planes()
    curves = measure_curves(planes, ptm_info(), overhead=500)
    budget = 0.5 * (curves.total([min(curves.qualities)] * 3)[0] + curves.total([max(curves.qualities)] * 3)[0])
    chosen = choose_qualities(curves, target_bytes=budget)
    size, distortion = curves.total(chosen)
    assert size <= budget
    uniform = [q for q in curves.qualities if curves.total([q] * 3)[0] <= budget]
    assert distortion <= curves.total([max(uniform)] * 3)[1]


def test_distortion_budget_is_met_with_the_fewest_bytes_among_uniform_choices():
    planes = smooth_planes()
    curves = measure_curves(planes, ptm_info(scale=np.array([4, 4, 4, 1, 1, 1, 0.2, 0.2, 0.2])))
    budget = curves.total([80] * 3)[1]
    chosen = choose_qualities(curves, max_distortion=budget)
    assert curves.total(chosen)[1] <= budget
    assert curves.total(chosen)[0] < curves.total([80] * 3)[0]
    assert chosen[0] > chosen[2], "the plane that weighs least gets the lowest quality"


def test_unreachable_budgets_give_the_extremes():
    curves = PlaneCurves((50, 90), np.array([[100.0, 300.0]]), np.array([[4.0, 1.0]]), overhead=0.0)
    assert choose_qualities(curves, target_bytes=10) == (50,)
    assert choose_qualities(curves, max_distortion=0.1) == (90,)
    with pytest.raises(ValueError):
        choose_qualities(curves)


def test_jpeg_bytes_are_444_without_profile():
    data = jpeg_bytes(smooth_planes(16, 16, 1), 90, keep_rgb=True)
    image = Image.open(io.BytesIO(data))
    assert image.format == "JPEG" and "icc_profile" not in image.info
    assert image.layer[0][1:3] == image.layer[1][1:3] == (1, 1)


# --- through the encoder -------------------------------------------------------------------------

def textured_stack(folder, count=16, height=96, width=128):
    """A folder of PNGs of a textured surface under ``count`` lights, and the lights."""
    rng = np.random.default_rng(3)
    i = np.arange(count) + 0.5
    z = 1 - i / count * 0.7
    r = np.sqrt(1 - z * z)
    phi = i * np.pi * (3 - np.sqrt(5))
    lights = np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)
    normals = rng.normal(0, 0.35, (height, width, 3)) + [0, 0, 1]
    normals = cv2.GaussianBlur(normals, (0, 0), 1.5)
    normals /= np.linalg.norm(normals, axis=2, keepdims=True)
    albedo = 0.4 + 0.5 * cv2.GaussianBlur(rng.random((height, width, 3)), (0, 0), 2.0)
    paths = []
    for k, light in enumerate(lights):
        shade = np.clip(normals @ light, 0, None)[..., None] * albedo
        image = np.clip(255 * (shade + 0.3 * shade ** 8), 0, 255).astype(np.uint8)
        path = folder / f"im{k:02d}.png"
        cv2.imwrite(str(path), image[..., ::-1])
        paths.append(path)
    return paths, lights


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    return textured_stack(tmp_path_factory.mktemp("stack"))


def bundle_bytes(folder):
    return sum(p.stat().st_size for p in folder.iterdir())


def test_default_rate_records_one_quality_per_plane_image(stack, tmp_path):
    paths, lights = stack
    out = encode_folder_to(tmp_path / "b", paths, lights, EncodeOptions(method="bilinear", planes=18))
    info = read_info(out)
    rate = info.extra["rate"]
    assert rate["mode"] == "auto" and len(rate["plane_quality"]) == 6
    assert info.quality == max(rate["plane_quality"])
    assert rate["predicted"]["kb"] == pytest.approx(bundle_bytes(out) / 1024, rel=0.01)
    for j, quality in enumerate(rate["plane_quality"]):
        assert quality in QUALITIES


def test_given_quality_is_every_plane_image_s(stack, tmp_path):
    paths, lights = stack
    out = encode_folder_to(tmp_path / "b", paths, lights, EncodeOptions(method="rbf", planes=9, quality=77))
    assert read_info(out).extra["rate"] == {"mode": "quality", "plane_quality": [77, 77, 77], "predicted": {}}


def test_a_target_kb_out_of_reach_says_so(stack, tmp_path):
    paths, lights = stack
    out = encode_folder_to(tmp_path / "b", paths, lights, EncodeOptions(method="bilinear", planes=18, target_kb=5))
    rate = read_info(out).extra["rate"]
    assert set(rate["plane_quality"]) == {min(QUALITIES)}
    assert rate["predicted"]["smallest_kb"] == pytest.approx(bundle_bytes(out) / 1024, rel=0.01)


@pytest.mark.parametrize("kb", [60, 120])
def test_target_kb_is_met_within_three_percent(stack, tmp_path, kb):
    paths, lights = stack
    out = encode_folder_to(tmp_path / "b", paths, lights, EncodeOptions(method="bilinear", planes=18, target_kb=kb))
    assert bundle_bytes(out) / 1024 == pytest.approx(kb, rel=0.03)


def test_target_psnr_buys_fewer_bytes_for_a_lower_target(stack, tmp_path):
    paths, lights = stack
    sizes = []
    for target in (30.0, 45.0):
        out = encode_folder_to(tmp_path / f"b{target}", paths, lights,
                               EncodeOptions(method="bilinear", planes=18, target_psnr=target, holdout=4))
        rate = read_info(out).extra["rate"]
        assert rate["mode"] == "target_psnr" and "held_out_psnr" in rate["predicted"]
        sizes.append(bundle_bytes(out))
    assert sizes[0] < sizes[1]


@pytest.mark.parametrize("codec, fmt", [("avif", "avif"), ("webp", "webp")])
def test_greyscale_codecs_code_each_plane_on_its_own(stack, tmp_path, codec, fmt):
    """WebP/AVIF: one greyscale image per plane, a quality for each, read back as written."""
    from encode.bundle import read_bundle
    from encode.codecs import QUALITIES as FORMAT_QUALITIES
    from encode.codecs import decode_plane_image

    paths, lights = stack
    out = encode_folder_to(tmp_path / "b", paths, lights, EncodeOptions(method="bilinear", planes=9, codec=codec))
    names = sorted(p.name for p in out.iterdir())
    assert names == ["info.json"] + sorted(f"plane_{p // 3}_{p % 3}.{fmt}" for p in range(9))
    info = read_info(out)
    assert info.format == fmt and '"format": "%s"' % fmt in (out / "info.json").read_text()
    rate = info.extra["rate"]
    assert len(rate["plane_quality"]) == 9 and set(rate["plane_quality"]) <= set(FORMAT_QUALITIES[fmt])
    assert rate["predicted"]["kb"] == pytest.approx(bundle_bytes(out) / 1024, rel=0.02)
    back = read_bundle(out)
    assert back.planes.shape == (info.height, info.width, 9)
    for p in (0, 4, 8):
        plane = decode_plane_image(out / f"plane_{p // 3}_{p % 3}.{fmt}", fmt, 1)
        np.testing.assert_array_equal(back.planes[..., p : p + 1], plane)
    # A greyscale image is decoded as the values it was given when the codec is lossless enough.
    truth = encode_folder_to(tmp_path / "j", paths, lights, EncodeOptions(method="bilinear", planes=9, quality=95))
    reference = read_bundle(truth)
    light = lights[3]
    assert np.abs(render(back, light) - render(reference, light)).mean() < 2.0


def test_a_plane_image_that_is_not_its_format_is_refused(stack, tmp_path):
    from encode.bundle import read_bundle
    from encode.errors import BundleError

    paths, lights = stack
    out = encode_folder_to(tmp_path / "b", paths, lights, EncodeOptions(method="bilinear", planes=6, codec="avif",
                                                                         quality=60))
    (out / "plane_1_2.avif").write_bytes(b"\xff\xd8\xff\xe0 not an avif")
    with pytest.raises(BundleError, match=r"plane_1_2\.avif: not a readable AVIF plane image"):
        read_bundle(out)
    (out / "plane_1_2.avif").unlink()
    with pytest.raises(BundleError, match=r"plane_1_2\.avif: missing plane image"):
        read_bundle(out)
