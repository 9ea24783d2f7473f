"""Quantisation of planes and basis, and the colour conversions (reference §1.5, §2.5, §2.6)."""

import numpy as np
import pytest

from formats.colour import rgb_to_ycc, srgb_decode, srgb_encode, ycc_to_rgb
from encode.quantise import (
    coefficient_range,
    dequantise_basis,
    dequantise_planes,
    quantise_basis,
    quantise_planes,
    scale_bias,
)


def test_coefficient_range_takes_relight_quantiles():
    rng = np.random.default_rng(0)
    samples = rng.normal(size=(4000, 3)) * [1, 10, 100]
    lo, hi = coefficient_range(samples)
    ordered = np.sort(samples, axis=0)
    np.testing.assert_array_equal(lo, ordered[int(np.floor(0.0025 * 4000))])
    np.testing.assert_array_equal(hi, ordered[int(np.floor(0.9975 * 4000))])
    lo1, hi1 = coefficient_range(samples, quantile=1.0)
    np.testing.assert_array_equal(lo1, samples.min(axis=0))
    np.testing.assert_array_equal(hi1, samples.max(axis=0))


def test_coefficient_range_widens_flat_planes():
    lo, hi = coefficient_range(np.full((10, 2), 7.0))
    np.testing.assert_array_equal(lo, [7.0, 7.0])
    np.testing.assert_allclose(hi, 7.0 + 1e-6)
    scale, bias = scale_bias(lo, hi)
    assert np.all(np.isfinite(scale)) and np.all(np.isfinite(bias)) and np.all(scale > 0)


def test_scale_bias_formula():
    scale, bias = scale_bias([-20.0, 5.0], [235.0, 56.0])
    np.testing.assert_allclose(scale, [1.0, 0.2])
    np.testing.assert_allclose(bias, [20 / 255, -5 / 51])


def test_quantise_rounds_and_clamps():
    scale, bias = np.array([0.5]), np.array([0.0])
    values = np.array([[0.0], [0.24], [0.26], [0.74], [-3.0], [200.0]])
    assert quantise_planes(values, scale, bias).ravel().tolist() == [0, 0, 1, 1, 0, 255]


def test_quantise_dequantise_round_trip_error_is_half_a_step():
    rng = np.random.default_rng(1)
    coeffs = rng.normal(size=(64, 64, 9)) * rng.uniform(1, 300, 9)
    lo, hi = coefficient_range(coeffs.reshape(-1, 9), quantile=1.0)
    scale, bias = scale_bias(lo, hi)
    q = quantise_planes(coeffs, scale, bias)
    assert q.dtype == np.uint8 and q.shape == coeffs.shape
    assert q.min() == 0 and q.max() == 255
    back = dequantise_planes(q, scale, bias)
    assert back.dtype == np.float32
    err = np.abs(back - coeffs)
    assert np.all(err <= scale * 0.5 * (1 + 1e-4) + 1e-4)
    # Unbiased: relight truncates (-0.5 step on average); rounding averages to ~0.
    assert abs(float(np.mean((back - coeffs) / scale))) < 0.02


def test_quantise_clamps_outside_the_quantile_range():
    coeffs = np.linspace(-100, 100, 1001)[:, None]
    lo, hi = coefficient_range(coeffs)
    q = quantise_planes(coeffs, *scale_bias(lo, hi))
    assert (q[:2] == 0).all() and (q[-2:] == 255).all()


def test_plane_functions_check_lengths():
    with pytest.raises(ValueError, match="scale and bias"):
        quantise_planes(np.zeros((2, 3)), [1, 1], [0, 0])
    with pytest.raises(ValueError, match="scale"):
        dequantise_planes(np.zeros((2, 3), np.uint8), [1, 0, 1], [0, 0, 0])
    with pytest.raises(ValueError, match="quantile"):
        coefficient_range(np.zeros((3, 1)), quantile=0)


def test_quantise_basis_layout_and_round_trip():
    rng = np.random.default_rng(2)
    ndim, planes = 20, 6
    vectors = rng.normal(size=(planes, ndim, 3))
    vectors /= np.linalg.norm(vectors.reshape(planes, -1), axis=1)[:, None, None]
    mean = rng.uniform(-20, 280, size=(ndim, 3))
    basis, rng_mult = quantise_basis(mean, vectors)
    assert basis.shape == (planes + 1, ndim, 3) and basis.dtype == np.uint8
    np.testing.assert_allclose(rng_mult, 127 / np.abs(vectors).reshape(planes, -1).max(axis=1))
    assert basis[1:].max() <= 254 and basis[1:].min() >= 0
    # the largest entry of each vector lands on 0 or 254
    assert all({0, 254} & set(np.unique(basis[p + 1])) for p in range(planes))
    np.testing.assert_array_equal(basis[0], np.rint(np.clip(mean, 0, 255)))
    m, v = dequantise_basis(basis, rng_mult)
    np.testing.assert_array_equal(m, np.rint(np.clip(mean, 0, 255)))
    assert np.all(np.abs(v - vectors) <= 0.5 / rng_mult[:, None, None] + 1e-12)


def test_quantise_basis_zero_vector_and_shape_checks():
    basis, rng_mult = quantise_basis(np.zeros((2, 3)), np.zeros((1, 2, 3)))
    assert rng_mult.tolist() == [1.0] and (basis[1] == 127).all()
    with pytest.raises(ValueError, match="vectors"):
        quantise_basis(np.zeros((2, 3)), np.zeros((1, 3, 3)))
    with pytest.raises(ValueError, match="range"):
        dequantise_basis(np.zeros((2, 2, 3), np.uint8), [1.0, 2.0])


def test_ycc_matches_relight_lifting_and_inverts():
    r, g, b = 10.0, 200.0, 60.0
    co = r - b
    t = b + co / 2
    cg = g - t
    y = t + cg / 2
    np.testing.assert_allclose(rgb_to_ycc([r, g, b]), [y, co, cg])
    rng = np.random.default_rng(3)
    rgb = rng.uniform(0, 255, size=(100, 3))
    np.testing.assert_allclose(ycc_to_rgb(rgb_to_ycc(rgb)), rgb, atol=1e-10)
    assert rgb_to_ycc(rgb.astype(np.float32)).dtype == np.float32
    with pytest.raises(ValueError, match="3 channels"):
        rgb_to_ycc(np.zeros((4, 2)))


def test_srgb_curve():
    x = np.linspace(0, 1, 1001)
    np.testing.assert_allclose(srgb_decode(srgb_encode(x)), x, atol=1e-12)
    assert srgb_encode(0.5) == pytest.approx(0.735356983, abs=1e-8)
    assert srgb_decode(0.5) == pytest.approx(0.214041140, abs=1e-8)
    # continuous at the knee
    assert srgb_encode(0.0031308) == pytest.approx(1.055 * 0.0031308 ** (1 / 2.4) - 0.055, abs=1e-7)
    assert srgb_encode(np.float32(0.2)).dtype == np.float32
