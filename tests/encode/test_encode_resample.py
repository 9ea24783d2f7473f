"""Tikhonov resampling of light samples onto the octahedral grid."""

from __future__ import annotations

import numpy as np
import pytest

from encode.resample import PRIOR_CUTOFF, prior_matrix, resample, resample_matrix
from encode.weights import bilinear_weights, octahedral_directions


def lights(n=40):
    i = np.arange(n) + 0.5
    z = 1 - i / n * 0.8
    r = np.sqrt(1 - z * z)
    phi = i * np.pi * (3 - np.sqrt(5))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)


def test_prior_rows_are_normalised_and_cut():
    b = prior_matrix(lights(), 8, sigma=0.2)
    assert b.shape == (64, 40)
    np.testing.assert_allclose(b.sum(axis=1), 1.0)
    assert np.all((b == 0) | (b > PRIOR_CUTOFF * 0.99))


def test_constants_are_preserved():
    m = resample_matrix(lights(), 8, sigma=0.2, regularisation=0.1)
    np.testing.assert_allclose(m.sum(axis=1), 1.0, atol=1e-10)


def test_small_regularisation_fits_the_lights_and_large_tends_to_the_prior():
    ell = lights()
    a = bilinear_weights(ell, 8)
    rng = np.random.default_rng(0)
    b = rng.uniform(0, 255, size=40)
    tight = resample_matrix(ell, 8, sigma=0.2, regularisation=1e-6)
    loose = resample_matrix(ell, 8, sigma=0.2, regularisation=1e6)
    assert np.abs(a @ tight @ b - b).max() < 0.05 * np.abs(a @ loose @ b - b).max()
    np.testing.assert_allclose(loose, prior_matrix(ell, 8, sigma=0.2), atol=1e-4)


def test_smooth_function_is_interpolated_at_new_directions():
    ell = lights(60)
    f = lambda d: 100 + 60 * d[:, 0] - 30 * d[:, 1] + 40 * d[:, 2]  # noqa: E731
    m = resample_matrix(ell, 8, sigma=0.2, regularisation=0.1)
    grid = m @ f(ell)
    nodes = octahedral_directions(8)
    inside = nodes[:, 2] > 0.5
    assert np.abs(grid[inside] - f(nodes)[inside]).mean() < 3.0


def test_resample_applies_per_channel():
    m = np.array([[0.5, 0.5], [1.0, 0.0], [0.0, 1.0]])
    x = np.array([[[10.0, 20.0, 30.0], [30.0, 40.0, 50.0]]])
    out = resample(x, m)
    assert out.shape == (1, 3, 3)
    np.testing.assert_allclose(out[0], [[20, 30, 40], [10, 20, 30], [30, 40, 50]])


@pytest.mark.parametrize("kw", [{"sigma": 0.0, "regularisation": 0.1}, {"sigma": 0.1, "regularisation": -1}])
def test_bad_parameters(kw):
    with pytest.raises(ValueError, match="must be a positive number"):
        resample_matrix(lights(), 8, **kw)
