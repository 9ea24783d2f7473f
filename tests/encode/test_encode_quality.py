"""PSNR, SSIM and the per-light evaluation of a bundle."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from encode.errors import InputError
from encode.quality import evaluate_bundle, psnr, ssim
from encode.render import render, to_uint8
import encode_bundle_builders as builders  # tests/encode, on sys.path via conftest.py


def test_psnr_known_values():
    a = np.zeros((10, 10, 3))
    assert psnr(a, a + 1) == pytest.approx(20 * math.log10(255))
    assert psnr(a, a + 10, peak=1.0) == pytest.approx(-20.0)
    assert psnr(a, a) == math.inf
    with pytest.raises(ValueError, match="same shape"):
        psnr(a, a[:5])


def test_ssim_of_constant_images_is_the_luminance_term():
    a, b = 80.0, 120.0
    c1 = (0.01 * 255) ** 2
    expected = (2 * a * b + c1) / (a * a + b * b + c1)
    value = ssim(np.full((30, 30, 3), a), np.full((30, 30, 3), b))
    assert value == pytest.approx(expected, rel=1e-6)  # float32 arithmetic


def _reference_ssim(x, y, peak=255.0):
    """SSIM written independently with scipy's Gaussian filter (11-tap window, sigma 1.5)."""
    out = []
    for c in range(x.shape[2]):
        a, b = x[..., c], y[..., c]

        def f(v):
            return gaussian_filter(v, 1.5, truncate=5 / 1.5, mode="reflect")

        mu_a, mu_b = f(a), f(b)
        saa = f(a * a) - mu_a**2
        sbb = f(b * b) - mu_b**2
        sab = f(a * b) - mu_a * mu_b
        c1, c2 = (0.01 * peak) ** 2, (0.03 * peak) ** 2
        m = ((2 * mu_a * mu_b + c1) * (2 * sab + c2)) / ((mu_a**2 + mu_b**2 + c1) * (saa + sbb + c2))
        out.append(m[5:-5, 5:-5].mean())
    return float(np.mean(out))


def test_ssim_matches_an_independent_implementation():
    rng = np.random.default_rng(0)
    x = gaussian_filter(rng.uniform(0, 255, (48, 40, 3)), (1.0, 1.0, 0))
    y = np.clip(x + rng.normal(0, 12, x.shape), 0, 255)
    value = ssim(x, y)
    assert value == pytest.approx(_reference_ssim(x, y), abs=1e-6)
    assert 0.2 < value < 0.99
    assert ssim(y, x) == value
    assert ssim(x, x) == 1.0
    # worse noise, lower SSIM
    assert ssim(x, np.clip(x + rng.normal(0, 40, x.shape), 0, 255)) < value


def test_shown_values_are_those_of_to_uint8():
    """The evaluation rounds renders in float32, in place: the bytes to_uint8 gives, as floats."""
    from encode.quality import _shown

    rng = np.random.default_rng(2)
    rendered = rng.uniform(-50, 300, (40, 30, 3)).astype(np.float32)
    rendered[0, :4, 0] = [np.nan, np.inf, -np.inf, 0.5]
    rendered[1, :4, 0] = [1.5, 2.5, 254.5, 255.49]
    want = to_uint8(rendered).astype(np.float32)
    np.testing.assert_array_equal(_shown(rendered.copy()), want)


def test_ssim_in_strips_is_ssim_of_the_whole_image():
    """Strips with half a window of margin give the map of the whole image (to float32 rounding)."""
    import cv2

    from encode import quality

    rng = np.random.default_rng(4)
    x = gaussian_filter(rng.uniform(0, 255, (403, 700, 3)), (1.0, 1.0, 0))
    y = np.clip(x + rng.normal(0, 12, x.shape), 0, 255).round()

    def whole(a, b):  # the formula on whole planes, one channel at a time
        out = []
        for c in range(3):
            def g(v):
                return cv2.GaussianBlur(np.ascontiguousarray(v), (11, 11), 1.5, borderType=cv2.BORDER_REFLECT)
            p, q = a[..., c], b[..., c]
            mu_a, mu_b = g(p), g(q)
            va, vb, cov = g(p * p) - mu_a * mu_a, g(q * q) - mu_b * mu_b, g(p * q) - mu_a * mu_b
            m = (2 * mu_a * mu_b + 6.5025) * (2 * cov + 58.5225) / ((mu_a**2 + mu_b**2 + 6.5025) * (va + vb + 58.5225))
            out.append(m[5:-5, 5:-5].mean())
        return float(np.mean(out))

    assert quality.SSIM_STRIP_VALUES // (700 * 3) < (403 - 10) // 3  # several strips
    assert ssim(x, y) == pytest.approx(whole(x, y), abs=1e-6)
    assert ssim(x[..., 0], y[..., 0]) == pytest.approx(ssim(x[..., :1], y[..., :1]), abs=1e-9)
    assert ssim(x, x) == 1.0


def _case_images(case, lights):
    return np.stack([to_uint8(render(case.bundle, light)).astype(np.float32) for light in lights])


def test_evaluate_bundle_perfect_and_perturbed_images():
    case = builders.build("ptm", "rgb", 18)
    lights = builders.dome(6)
    images = _case_images(case, lights)
    images[4] = np.clip(images[4] + 20, 0, 255)
    result = evaluate_bundle(case.bundle, images, lights, names=[f"l{i}.png" for i in range(6)], holdout=[4, 5])
    rows = result["lights"]
    assert [r["index"] for r in rows] == list(range(6))
    assert rows[0]["psnr"] == math.inf and rows[0]["ssim"] == pytest.approx(1.0)
    assert rows[4]["psnr"] < 25 and rows[4]["held_out"] and rows[4]["name"] == "l4.png"
    assert result["worst"] == 4
    assert result["in_sample"]["count"] == 4 and result["in_sample"]["psnr_min"] == math.inf
    assert result["held_out"]["count"] == 2 and result["held_out"]["worst"] == 4
    assert result["held_out"]["psnr_min"] == pytest.approx(rows[4]["psnr"])
    assert result["bundle"]["type"] == "ptm" and result["kernel"] is None
    assert rows[1]["light"] == pytest.approx(lights[1].tolist())


def test_evaluate_bundle_reads_callables_and_iterables_one_at_a_time():
    case = builders.build("rbf", "mrgb", 9)
    lights = case.bundle.info.lights[:4]
    images = _case_images(case, lights)
    loaded = []

    def load(i):
        loaded.append(i)
        return images[i]

    calls = []
    from_callable = evaluate_bundle(case.bundle, load, lights, progress=lambda d, t: calls.append((d, t)))
    assert loaded == [0, 1, 2, 3] and calls[-1] == (4, 4)
    from_iterable = evaluate_bundle(case.bundle, (images[i] for i in range(4)), lights)
    assert [r["psnr"] for r in from_callable["lights"]] == [r["psnr"] for r in from_iterable["lights"]]
    assert from_callable["held_out"] is None and from_callable["kernel"] == "sigma"
    with pytest.raises(ValueError, match="ran out"):
        evaluate_bundle(case.bundle, iter(images[:2]), lights)
    adaptive = evaluate_bundle(case.bundle, images, lights, rbf_kernel="adaptive")
    assert adaptive["in_sample"]["psnr_mean"] < from_callable["in_sample"]["psnr_mean"]


def test_evaluate_bundle_rejects_bad_inputs():
    case = builders.build("ptm", "rgb", 9)
    lights = builders.dome(2)
    with pytest.raises(InputError, match=r"b\.jpg: has shape \(4, 4, 3\)"):
        evaluate_bundle(case.bundle, [np.zeros((40, 56, 3)), np.zeros((4, 4, 3))], lights, names=["a.jpg", "b.jpg"])
    with pytest.raises(ValueError, match="holdout"):
        evaluate_bundle(case.bundle, np.zeros((2, 40, 56, 3)), lights, holdout=[2])
    with pytest.raises(ValueError, match="2 images"):
        evaluate_bundle(case.bundle, np.zeros((3, 40, 56, 3)), lights)


def _result_for_report():
    case = builders.build("ptm", "rgb", 18)
    lights = builders.dome(8)
    images = _case_images(case, lights)
    images[5] = np.clip(images[5] + 30, 0, 255)
    images[2] = np.clip(images[2] + 3, 0, 255)
    return case, lights, images, evaluate_bundle(case.bundle, images, lights, holdout=[2, 5])


def test_report_marks_held_out_lights_and_the_worst_one(tmp_path):
    import json

    import cv2

    from encode.report import (
        DISC_CENTRE, INK, WORST, _disc_position, draw_report, error_map, quality_table,
        write_quality_json, write_report,
    )

    case, lights, images, result = _result_for_report()
    assert result["worst"] == 5
    error = error_map(case.bundle, images[5], lights[5])
    assert error.shape == (builders.HEIGHT, builders.WIDTH) and error.mean() == pytest.approx(30, abs=1)
    canvas = draw_report(result, worst_error=error)
    assert canvas.shape == (720, 1280, 3) and canvas.dtype == np.uint8
    held_x, held_y = _disc_position(lights[2])
    assert tuple(canvas[held_y - 9, held_x - 9]) == INK  # square outline corner
    fit_x, fit_y = _disc_position(lights[0])
    assert tuple(canvas[fit_y - 8, fit_x - 8]) != INK  # a circle has no corner
    wx, wy = _disc_position(lights[5])
    ring = canvas[wy - 17 : wy + 18, wx - 17 : wx + 18].reshape(-1, 3)
    assert (np.abs(ring.astype(int) - WORST).sum(axis=1) < 60).sum() > 40
    assert tuple(canvas[DISC_CENTRE[1], DISC_CENTRE[0]]) != (255, 255, 255)  # the disc is drawn
    png = write_report(tmp_path / "r" / "quality.png", result, worst_error=error)
    assert cv2.imread(str(png)).shape == (720, 1280, 3)
    saved = json.loads(write_quality_json(tmp_path / "q.json", result).read_text())
    assert saved["lights"][0]["psnr"] is None and saved["held_out"]["worst"] == 5
    table = quality_table(result, limit=3)
    assert table.splitlines()[0].startswith("set") and "held out" in table
    assert len(table.splitlines()) == 3 + 1 + 1 + 3
