"""Per-pixel projectors: PTM/HSH least squares, LPTM, and PCA projections."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from formats.colour import rgb_to_ycc
from encode.fit import (
    LinearProjector,
    as_float_pixels,
    lptm_base_weights,
    lptm_projector,
    pca_projector,
    polynomial_projector,
    response_operator,
)
from encode.fit_bases import fit_method
from encode.quantise import dequantise_planes, quantise_planes
from encode.weights import hsh_weights, ptm_weights
import encode_bundle_builders as builders  # tests/encode, on sys.path via conftest.py


dome = functools.partial(builders.dome, 25, seed=0, reach=0.75)

LIGHTS = dome()
RNG = np.random.default_rng(0)


@pytest.mark.parametrize(("weigh", "terms"), [(ptm_weights, 6), (ptm_weights, 3), (hsh_weights, 9), (hsh_weights, 4)])
def test_polynomial_projector_recovers_coefficients(weigh, terms):
    coeffs = RNG.uniform(-50, 50, size=(7, terms, 3))
    pixels = np.einsum("nt,stk->snk", weigh(LIGHTS, terms), coeffs)
    projector = polynomial_projector(weigh(LIGHTS, terms))
    assert projector.nplanes == 3 * terms
    np.testing.assert_allclose(projector(pixels), coeffs.reshape(7, -1), atol=1e-3)  # plane = 3·term + channel


def test_polynomial_projector_rejects_a_degenerate_design():
    flat = np.tile([[0.0, 0.0, 1.0]], (10, 1))
    with pytest.raises(ValueError, match="rank-deficient"):
        polynomial_projector(ptm_weights(flat, 6))


def test_lptm_recovers_colour_times_luminance():
    colour = RNG.uniform(0.2, 0.9, size=(5, 3))
    lum = RNG.uniform(-0.2, 0.2, size=(5, 6))
    lum[:, 0] = 1.0
    scalar = lum @ ptm_weights(LIGHTS, 6).T  # (5, N)
    pixels = 200 * colour[:, None, :] * scalar[..., None]
    coeffs = lptm_projector(LIGHTS, 6)(pixels)
    base = coeffs[:, :3]
    rendered = (coeffs[:, 3:] @ ptm_weights(LIGHTS, 6).T)[..., None] * base[:, None, :] / 255
    np.testing.assert_allclose(rendered, pixels, rtol=1e-4)
    w = lptm_base_weights(LIGHTS)
    np.testing.assert_allclose(base, np.einsum("n,snk->sk", w, pixels), rtol=1e-5)


def test_lptm_black_pixel_gives_zero_luminance():
    assert np.all(lptm_projector(LIGHTS, 3)(np.zeros((1, len(LIGHTS), 3))) == 0)


def test_lptm_base_weights_peak_at_45_degrees():
    w = lptm_base_weights([[0, 0, 1], [0.7071, 0, 0.7071], [1, 0, 0], [0.5, 0, 0.866]])
    assert w[0] == 0 and w[2] == 0 and w[1] > w[3] > 0
    np.testing.assert_allclose(lptm_base_weights([[0, 0, 1], [0, 0, 1]]), [0.5, 0.5])


def test_response_operator_matches_the_colour_transform():
    x = RNG.uniform(0, 255, size=(4, 3, 3))
    op = response_operator(3, ycc=True)
    np.testing.assert_allclose(x.reshape(4, -1) @ op, rgb_to_ycc(x).reshape(4, -1), atol=1e-9)
    m = RNG.uniform(size=(5, 3))
    op = response_operator(3, resample=m)
    np.testing.assert_allclose(x.reshape(4, -1) @ op, np.einsum("gn,snk->sgk", m, x).reshape(4, -1), atol=1e-9)


def test_pca_projector_uses_the_dequantised_basis():
    mean = np.full((2, 3), 50.0)
    vectors = np.array([[[0.5, 0.5, 0.0], [0.5, 0.5, 0.0]], [[0.0, 0.1, 0.7], [0.0, 0.0, 0.7]]])
    c = RNG.normal(size=(6, 2)) * 30
    x = mean + np.einsum("sp,pdk->sdk", c, vectors)
    projector = pca_projector(np.eye(6), mean, vectors)
    assert isinstance(projector, LinearProjector)
    np.testing.assert_allclose(projector(x), c, atol=1e-3)


def test_as_float_pixels_makes_one_contiguous_copy():
    view = np.arange(24, dtype=np.uint8).reshape(2, 4, 3).transpose(1, 0, 2)
    out = as_float_pixels(view)
    assert out.dtype == np.float32 and out.flags.c_contiguous
    np.testing.assert_array_equal(out, view)
    with pytest.raises(ValueError, match="npix, N, 3"):
        as_float_pixels(np.zeros((2, 3)))


def test_fit_method_quantisation_spans_the_sample():
    coeffs = RNG.uniform(-30, 30, size=(500, 6, 3))
    coeffs[:, 0] += 150
    sample = np.einsum("nt,stk->snk", ptm_weights(LIGHTS, 6), coeffs)
    fitted = fit_method(sample, LIGHTS, method="ptm", planes=18)
    c = fitted.projector(sample)
    q = quantise_planes(c, fitted.scale, fitted.bias)
    lo = -255 * fitted.bias * fitted.scale
    inside = (c >= lo) & (c <= lo + 255 * fitted.scale)
    assert 0.994 <= inside.mean() < 1  # 0.25 % clip at each end
    err = dequantise_planes(q, fitted.scale, fitted.bias) - c
    assert np.abs(err[inside]).max() <= 0.5 * fitted.scale.max() + 1e-4


def test_fit_method_lptm_base_is_raw():
    sample = RNG.uniform(20, 200, size=(100, len(LIGHTS), 3))
    fitted = fit_method(sample, LIGHTS, method="lptm", planes=9)
    assert fitted.info == {"type": "ptm", "colorspace": "lrgb"}
    assert fitted.scale[:3].tolist() == [1, 1, 1] and fitted.bias[:3].tolist() == [0, 0, 0]


def test_fit_method_records_how_widths_were_chosen():
    sample = RNG.uniform(20, 200, size=(300, len(LIGHTS), 3))
    given = fit_method(sample, LIGHTS, method="bilinear", planes=6, sigma=0.3, regularisation=0.2)
    assert given.extra["prior"] == {"family": "gaussian", "sigma": 0.3, "regularisation": 0.2, "chosen_by": "given"}
    half = fit_method(sample, LIGHTS, method="bilinear", planes=6, sigma=0.3)
    assert half.extra["prior"]["sigma"] == 0.3 and half.extra["prior"]["chosen_by"] == "leave-one-light-out"
    assert half.extra["prior"]["family"] == "gaussian" and len(half.extra["prior"]["candidates"]) == 5
    rbf = fit_method(sample, LIGHTS, method="ycc", planes=9, ycc_planes=(3, 3), ycc_base="rbf")
    assert rbf.info["type"] == "rbf" and rbf.info["colorspace"] == "mycc" and rbf.info["sigma"] > 0


def test_planar_projection_matches_pixel_major():
    pixels = RNG.integers(0, 256, size=(50, len(LIGHTS), 3), dtype=np.uint8)
    band = np.ascontiguousarray(pixels.transpose(1, 2, 0))  # (N, 3, npix), the stack's layout
    for projector in (polynomial_projector(hsh_weights(LIGHTS, 9)), lptm_projector(LIGHTS, 6),
                      pca_projector(response_operator(len(LIGHTS), ycc=True), np.full((len(LIGHTS), 3), 9.0),
                                    RNG.normal(size=(4, len(LIGHTS), 3)))):
        np.testing.assert_allclose(projector.planar(band), projector(pixels), rtol=1e-4, atol=1e-3)


def test_bilinear_default_is_the_kriging_prior_and_its_record_names_it():
    import json

    from encode.resample import resample_matrix

    sample = RNG.uniform(20, 200, size=(300, len(LIGHTS), 3))
    fitted = fit_method(sample, LIGHTS, method="bilinear", planes=6)
    prior = fitted.extra["prior"]
    assert fitted.info["resolution"] == 12
    assert prior["family"] == "kriging" and prior["chosen_by"] == "leave-one-light-out"
    assert prior["mean"] in ("none", "hsh4", "hsh9", "ptm") and prior["smoothing"] == 0.1
    assert prior["length"] in (0.3, 0.45, 0.65, 0.9) and prior["noise"] in (0.1, 0.3, 1.0)
    assert prior["regularisation"] in (0.1, 1.0)
    best = prior["candidates"][0]  # [mean, length, noise, k, μ, LOO PSNR], best first, 8 kept
    names = ("mean", "length", "noise", "regularisation", "smoothing")
    assert len(prior["candidates"]) == 8 and best[:5] == [prior[k] for k in names]
    assert best[5] == prior["loo_psnr"]
    assert prior["candidate_columns"] == ["mean", "length", "noise", "regularisation", "smoothing", "loo_psnr"]
    json.dumps(prior)  # what info.json's rtiflow.prior holds
    # the projector resamples with the prior the record names
    from encode.quantise import dequantise_basis

    m = resample_matrix(LIGHTS, 12, mean=prior["mean"], length=prior["length"], noise=prior["noise"],
                        regularisation=prior["regularisation"], smoothing=prior["smoothing"])
    expected = pca_projector(response_operator(len(LIGHTS), resample=m),
                             *dequantise_basis(fitted.info["basis"], fitted.info["range"]))
    np.testing.assert_allclose(fitted.projector.matrix, expected.matrix, rtol=1e-5, atol=1e-6)
    ref = fit_method(sample, LIGHTS, method="bilinear", planes=6, prior="gaussian", resolution=6)
    assert ref.extra["prior"]["family"] == "gaussian" and "blend" in ref.extra["prior"]
    fixed_k = fit_method(sample, LIGHTS, method="bilinear", planes=6, regularisation=0.3)
    assert fixed_k.extra["prior"]["family"] == "kriging" and fixed_k.extra["prior"]["regularisation"] == 0.3
    ycc = fit_method(sample, LIGHTS, method="ycc", planes=9, ycc_planes=(3, 3))
    assert ycc.extra["prior"]["family"] == "kriging"
    with pytest.raises(ValueError, match="prior must be one of kriging, gaussian"):
        fit_method(sample, LIGHTS, method="bilinear", planes=6, prior="cubic")
