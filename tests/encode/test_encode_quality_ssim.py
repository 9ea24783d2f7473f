"""The float32 SSIM (and the cv2 PSNR/MAE sums) give the figures of the float64 formula.

``encode.quality`` computes SSIM in float32 strips since December 2026 (about 2.5 times faster
than float64). These tests hold its figures to those of the float64 formula it replaced: to
1e-5 (the project's promise is 1e-4) on renders of the simulated scene, dark and bright ones
included, and to the values the float64 implementation gave on fixed data, so that any drift
of the window, the constants or the arithmetic fails here.
"""

import cv2
import numpy as np
import pytest

from dome.scene import render
from dome.scene.model import default_scene
from encode import quality
from encode.quality import psnr, ssim

#: The SSIM of :func:`_fixed_pair` (seed 7) as the float64 implementation computed it.
FLOAT64_FIGURES = {
    "plain": 0.7857164281019223,
    "dark": 0.9845122357694774,
    "bright": 0.9846794218967974,
    "rounded": 0.7854342659581605,
}


def _float64_ssim(x, y, peak=255.0):
    """The float64 formula on whole images: cv2's 11-tap Gaussian (σ 1.5), inner windows only."""
    kernel = cv2.getGaussianKernel(11, 1.5, cv2.CV_64F)

    def g(v):
        return cv2.sepFilter2D(np.ascontiguousarray(v, dtype=np.float64), cv2.CV_64F, kernel, kernel,
                               borderType=cv2.BORDER_REFLECT)

    a, b = np.asarray(x, np.float64), np.asarray(y, np.float64)
    c1, c2 = (0.01 * peak) ** 2, (0.03 * peak) ** 2
    mu_a, mu_b = g(a), g(b)
    var_a, var_b, cov = g(a * a) - mu_a**2, g(b * b) - mu_b**2, g(a * b) - mu_a * mu_b
    m = (2 * mu_a * mu_b + c1) * (2 * cov + c2) / ((mu_a**2 + mu_b**2 + c1) * (var_a + var_b + c2))
    return float(m[5:-5, 5:-5].mean())


def _fixed_pair(seed, height=70, width=90):
    """A smooth colour image with texture, and a noisier copy (numpy only: fixed for good)."""
    rng = np.random.default_rng(seed)
    rows, cols = np.mgrid[0:height, 0:width]
    x = np.stack([120 + 60 * np.sin(cols / (5 + 3 * c) + rows / 7.0) for c in range(3)], -1)
    x = x + rng.normal(0, 6, x.shape)
    y = x + rng.normal(0, 10, x.shape)
    return np.clip(x, 0, 255), np.clip(y, 0, 255)


def _fixed_cases():
    x, y = _fixed_pair(7)
    return {"plain": (x, y), "dark": (0.1 * x, 0.1 * y), "bright": (255 - 0.1 * x, 255 - 0.1 * y),
            "rounded": (np.rint(x), np.rint(y))}


@pytest.mark.parametrize("name", sorted(FLOAT64_FIGURES))
def test_ssim_keeps_the_float64_figures(name):
    a, b = _fixed_cases()[name]
    assert ssim(a, b) == pytest.approx(FLOAT64_FIGURES[name], abs=1e-5)
    assert _float64_ssim(a, b) == pytest.approx(FLOAT64_FIGURES[name], abs=1e-12)  # the figures' source


def _scene_images():
    """Renders of the simulated scene (spheres, relief, patches) in 0..255 display units."""
    scene = default_scene(200, 150, spheres=2, seed=3)
    lights = [(0.0, 0.0, 1.0), (0.5, 0.3, 0.81), (-0.6, 0.2, 0.77)]
    return [np.clip(render(scene, light) * 255.0, 0, 255).astype(np.float32) for light in lights]


@pytest.mark.parametrize("variant", ["as rendered", "rounded render", "dark", "bright"])
def test_ssim_of_scene_renders_is_the_float64_formula(variant):
    reference, other, third = _scene_images()
    rng = np.random.default_rng(11)
    shown = np.clip(np.rint(reference + rng.normal(0, 4, reference.shape)), 0, 255).astype(np.float32)
    pairs = [(reference, shown), (reference, other), (other, third)]
    if variant == "rounded render":
        pairs = [(a, np.rint(b)) for a, b in pairs]
    elif variant == "dark":
        pairs = [(a * np.float32(0.08), b * np.float32(0.08)) for a, b in pairs]
    elif variant == "bright":
        pairs = [(255 - a * np.float32(0.08), 255 - b * np.float32(0.08)) for a, b in pairs]
    for a, b in pairs:
        want = _float64_ssim(a, b)
        assert float(np.mean(quality._ssim_channels(a, b, 255.0))) == pytest.approx(want, abs=1e-5)
        assert ssim(a, b) == pytest.approx(want, abs=1e-5)


def test_ssim_is_exactly_one_and_symmetric():
    a, b = _fixed_cases()["plain"]
    assert ssim(a, a) == 1.0
    assert ssim(a, b) == ssim(b, a)


def test_window_sums_to_one_in_float32():
    kernel = quality._KERNEL
    assert kernel.dtype == np.float32 and kernel.shape == (11, 1)
    assert abs(float(kernel.astype(np.float64).sum()) - 1.0) < 1e-8
    np.testing.assert_allclose(kernel[:, 0], cv2.getGaussianKernel(11, 1.5, cv2.CV_64F)[:, 0], rtol=1e-6)
    np.testing.assert_array_equal(kernel[::-1], kernel)  # symmetric


@pytest.mark.parametrize("channels", [0, 1, 3, 4, 6])
def test_channel_sums_are_float64_sums(channels):
    rng = np.random.default_rng(channels)
    shape = (37, 53) if channels == 0 else (37, 53, channels)
    x = rng.uniform(0, 1, shape).astype(np.float32)
    view = x[:, 5:-5]
    want = view.astype(np.float64).sum(axis=(0, 1))
    np.testing.assert_allclose(quality._channel_sums(view), want, rtol=1e-12)


def test_psnr_and_mae_sums_are_float64():
    rng = np.random.default_rng(5)
    a = rng.uniform(0, 255, (300, 200, 3)).astype(np.float32)
    b = np.rint(np.clip(a + rng.normal(0, 3, a.shape), 0, 255)).astype(np.float32)
    d = a.astype(np.float64) - b
    assert quality._squared_error(a, b) == pytest.approx(float(np.mean(d * d)), rel=1e-12)
    assert quality._absolute_error(a, b) == pytest.approx(float(np.mean(np.abs(d))), rel=1e-9)
    assert psnr(a, b) == pytest.approx(10 * np.log10(255.0**2 / np.mean(d * d)), abs=1e-9)


@pytest.mark.parametrize("shape", [(8, 9, 3), (40, 50), (40, 50, 1), (40, 50, 6)])
def test_ssim_of_every_shape_is_the_float64_formula(shape):
    """Images smaller than a window (the whole map counts), one channel, more than four."""
    rng = np.random.default_rng(len(shape) + shape[-1])
    x = cv2.GaussianBlur(rng.uniform(0, 255, shape), (0, 0), 1.5).reshape(shape)
    y = np.clip(x + rng.normal(0, 8, shape), 0, 255)
    if shape[0] <= 10:
        kernel = cv2.getGaussianKernel(11, 1.5, cv2.CV_64F)

        def g(v):
            return cv2.sepFilter2D(v, cv2.CV_64F, kernel, kernel, borderType=cv2.BORDER_REFLECT)

        mu_a, mu_b = g(x), g(y)
        m = ((2 * mu_a * mu_b + 6.5025) * (2 * (g(x * y) - mu_a * mu_b) + 58.5225)
             / ((mu_a**2 + mu_b**2 + 6.5025) * (g(x * x) - mu_a**2 + g(y * y) - mu_b**2 + 58.5225)))
        want = float(m.mean())
    else:
        want = _float64_ssim(x, y)
    assert ssim(x, y) == pytest.approx(want, abs=1e-5)
    assert 0.3 < ssim(x, y) < 1.0
