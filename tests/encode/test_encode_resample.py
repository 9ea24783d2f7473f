"""Tikhonov resampling of light samples onto the octahedral grid."""

from __future__ import annotations

import numpy as np
import pytest

from encode.resample import (
    KRIGING_MEAN_RIDGE,
    PRIOR_CUTOFF,
    blended_prior,
    corrected_prior,
    grid_laplacian,
    hsh_prior_matrix,
    kriging_kernel,
    kriging_prior,
    kriging_weights,
    polynomial_terms,
    prior_matrix,
    resample,
    resample_matrix,
)
from encode.weights import bilinear_weights, hsh_weights, octahedral_directions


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


@pytest.mark.parametrize("polynomial", ["hsh4", "hsh9", "ptm"])
def test_polynomial_prior_reproduces_its_functions_at_the_nodes(polynomial):
    ell = lights(60)
    terms = polynomial_terms(ell, polynomial)
    assert terms.shape == (60, {"hsh4": 4, "hsh9": 9, "ptm": 6}[polynomial])
    coeffs = np.random.default_rng(1).uniform(-1, 1, size=terms.shape[1])
    coeffs[0] = 5.0
    grid = hsh_prior_matrix(ell, 8, polynomial=polynomial) @ (terms @ coeffs)
    truth = polynomial_terms(octahedral_directions(8), polynomial) @ coeffs
    assert np.abs(grid - truth).max() < 0.05 * np.abs(truth).max()  # only the light ridge differs
    np.testing.assert_allclose(hsh_prior_matrix(ell, 8, polynomial=polynomial).sum(axis=1), 1.0, atol=1e-10)


def test_hsh_terms_are_the_hsh_weights():
    ell = lights(10)
    np.testing.assert_allclose(polynomial_terms(ell, "hsh9"), hsh_weights(ell, 9))


def test_blend_mixes_the_two_priors_and_large_regularisation_tends_to_it():
    ell = lights()
    gauss, hsh = prior_matrix(ell, 8, sigma=0.2), hsh_prior_matrix(ell, 8, polynomial="hsh4")
    np.testing.assert_allclose(blended_prior(ell, 8, sigma=0.2, blend=0.25, polynomial="hsh4"), 0.75 * gauss + 0.25 * hsh)
    loose = resample_matrix(ell, 8, sigma=0.2, regularisation=1e6, blend=1.0, polynomial="hsh4")
    np.testing.assert_allclose(loose, hsh, atol=1e-4)
    np.testing.assert_allclose(resample_matrix(ell, 8, sigma=0.2, regularisation=0.1, blend=0.5).sum(axis=1), 1.0)


def test_grid_laplacian_is_the_neighbour_graph():
    lap = grid_laplacian(4)
    np.testing.assert_allclose(lap, lap.T)
    np.testing.assert_allclose(lap.sum(axis=1), 0.0)
    assert lap[0, 1] == -1 and lap[0, 4] == -1 and lap[0, 5] == 0 and lap[5, 5] == 4
    x = np.arange(16.0)
    assert x @ lap @ x == pytest.approx(12 * 1 + 12 * 16)  # 12 horizontal steps of 1, 12 vertical of 4


def test_smoothing_makes_the_correction_to_the_prior_smoother():
    ell = lights()
    b = np.random.default_rng(2).uniform(0, 255, size=40)
    prior = prior_matrix(ell, 8, sigma=0.2) @ b
    lap = grid_laplacian(8)

    def roughness(mu):
        d = resample_matrix(ell, 8, sigma=0.2, regularisation=0.01, smoothing=mu) @ b - prior
        return d @ lap @ d

    assert roughness(1.0) < 0.5 * roughness(0.0)
    assert roughness(0.1) < roughness(0.0)


@pytest.mark.parametrize(
    "kw, match",
    [({"blend": 1.5}, "blend"), ({"polynomial": "hsh6"}, "polynomial"), ({"smoothing": -0.1}, "smoothing")],
)
def test_bad_prior_shape(kw, match):
    with pytest.raises(ValueError, match=match):
        resample_matrix(lights(), 8, sigma=0.2, regularisation=0.1, **kw)


# ---- the kriging prior ---------------------------------------------------------------------------


def directions(n, seed):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d[:, 2] = np.abs(d[:, 2]) + 0.2
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def test_kriging_prior_is_the_universal_kriging_formula():
    ell, nodes = lights(30), octahedral_directions(6)
    k = np.exp(-((ell[:, None] - ell[None]) ** 2).sum(-1) / 0.45**2) + 0.3 * np.eye(30)
    k_xl = np.exp(-((nodes[:, None] - ell[None]) ** 2).sum(-1) / 0.45**2)
    np.testing.assert_allclose(kriging_kernel(nodes, ell, 0.45), k_xl, atol=1e-12)
    k_inv = np.linalg.inv(k)
    np.testing.assert_allclose(kriging_prior(ell, 6, length=0.45, noise=0.3), k_xl @ k_inv, atol=1e-9)
    h, h_x = polynomial_terms(ell, "hsh4"), polynomial_terms(nodes, "hsh4")
    s = np.linalg.inv(h.T @ k_inv @ h + KRIGING_MEAN_RIDGE * np.eye(4)) @ h.T @ k_inv
    expected = h_x @ s + k_xl @ k_inv @ (np.eye(30) - h @ s)
    np.testing.assert_allclose(kriging_prior(ell, 6, length=0.45, noise=0.3, mean="hsh4"), expected, atol=1e-9)


@pytest.mark.parametrize("mean", ["none", "hsh4"])
def test_kriging_interpolates_the_fit_lights_as_the_nugget_and_k_vanish(mean):
    ell = lights(30)
    np.testing.assert_allclose(kriging_weights(ell, ell, length=0.45, noise=1e-9, mean=mean), np.eye(30), atol=1e-5)
    b = np.random.default_rng(3).uniform(0, 255, size=30)
    m = resample_matrix(ell, 12, length=0.45, noise=1e-9, mean=mean, regularisation=1e-9)
    np.testing.assert_allclose(bilinear_weights(ell, 12) @ m @ b, b, atol=1e-3)
    # a nugget smooths: the prior no longer passes through the samples
    assert np.abs(kriging_weights(ell, ell, length=0.45, noise=0.3, mean=mean) @ b - b).max() > 1.0


@pytest.mark.parametrize("noise", [0.0, 0.1, 1.0])
def test_kriging_with_an_hsh4_mean_reproduces_hsh4_responses_at_any_direction(noise):
    ell, query = lights(30), directions(50, seed=4)
    coeffs = np.array([300.0, 40.0, -25.0, 60.0])
    samples = polynomial_terms(ell, "hsh4") @ coeffs
    truth = polynomial_terms(query, "hsh4") @ coeffs
    w = kriging_weights(query, ell, length=0.45, noise=noise, mean="hsh4")
    np.testing.assert_allclose(w @ samples, truth, atol=1e-4)
    np.testing.assert_allclose(kriging_prior(ell, 12, length=0.9, noise=noise, mean="hsh4").sum(axis=1), 1.0, atol=1e-6)
    # without the mean the same response is only approximated
    assert np.abs(kriging_weights(query, ell, length=0.45, noise=noise) @ samples - truth).max() > 1.0


def test_large_regularisation_tends_to_the_kriging_prior():
    ell = lights()
    loose = resample_matrix(ell, 8, length=0.45, noise=0.1, mean="hsh4", regularisation=1e7)
    np.testing.assert_allclose(loose, kriging_prior(ell, 8, length=0.45, noise=0.1, mean="hsh4"), atol=1e-4)


def test_corrected_prior_is_the_tikhonov_step_of_either_family():
    ell = lights()
    gauss = resample_matrix(ell, 8, sigma=0.2, regularisation=0.1, smoothing=0.1)
    np.testing.assert_allclose(corrected_prior(ell, 8, prior_matrix(ell, 8, sigma=0.2), regularisation=0.1,
                                               smoothing=0.1), gauss, atol=1e-12)
    krig = resample_matrix(ell, 8, length=0.3, noise=1.0, regularisation=1.0, smoothing=0.1)
    np.testing.assert_allclose(corrected_prior(ell, 8, kriging_prior(ell, 8, length=0.3, noise=1.0),
                                               regularisation=1.0, smoothing=0.1), krig, atol=1e-12)


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"sigma": 0.2, "length": 0.45, "noise": 0.1}, "not both or neither"),
        ({}, "not both or neither"),
        ({"length": 0.45}, "needs noise"),
        ({"length": 0.0, "noise": 0.1}, "length must be a positive number"),
        ({"length": 0.45, "noise": -1.0}, "noise must be a number >= 0"),
        ({"length": 0.45, "noise": 0.1, "mean": "hsh6"}, "mean must be one of none, hsh4, hsh9, ptm"),
        ({"length": 0.45, "noise": 0.1, "smoothing": -1.0}, "smoothing"),
    ],
)
def test_bad_kriging_parameters(kw, match):
    with pytest.raises(ValueError, match=match):
        resample_matrix(lights(), 8, regularisation=0.1, **kw)
