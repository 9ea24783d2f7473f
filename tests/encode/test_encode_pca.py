"""PCA bases: known subspaces, the stored mean, mycc slots, least-squares projection."""

from __future__ import annotations

import numpy as np
import pytest

from encode.pca import mrgb_basis, mycc_basis, principal_components, projection_matrix, stored_mean, ycc_slots
from encode.quantise import dequantise_basis, quantise_basis


def test_principal_components_recover_a_planted_subspace():
    rng = np.random.default_rng(0)
    directions = np.linalg.qr(rng.normal(size=(12, 3)))[0].T  # 3 orthonormal rows
    weights = rng.normal(size=(2000, 3)) * [30.0, 10.0, 3.0]
    x = 100.0 + weights @ directions + rng.normal(scale=0.01, size=(2000, 12))
    center, vectors, variances = principal_components(x, 3, chunk=333)
    np.testing.assert_allclose(vectors @ vectors.T, np.eye(3), atol=1e-10)
    np.testing.assert_allclose(vectors.T @ vectors, directions.T @ directions, atol=5e-4)  # same span
    np.testing.assert_allclose(np.abs(vectors @ directions.T), np.eye(3), atol=2e-2)
    assert variances[0] > variances[1] > variances[2]
    np.testing.assert_allclose(np.sqrt(variances), [30, 10, 3], rtol=0.1)
    assert np.all(vectors[np.arange(3), np.argmax(np.abs(vectors), axis=1)] > 0)
    np.testing.assert_allclose(center, x.mean(axis=0))


def test_components_about_a_given_center_capture_the_offset():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(500, 4)) * 0.1 + [-30.0, 0, 0, 0]
    _, vectors, _ = principal_components(x, 1, center=np.zeros(4))
    np.testing.assert_allclose(np.abs(vectors[0]), [1, 0, 0, 0], atol=1e-2)


def test_bad_arguments():
    with pytest.raises(ValueError, match="nplanes"):
        principal_components(np.zeros((5, 3)), 4)
    with pytest.raises(ValueError, match="samples"):
        principal_components(np.zeros(5), 1)
    with pytest.raises(ValueError, match="nc <= ny"):
        ycc_slots(2, 3)


def test_stored_mean_rounds_and_clamps():
    assert stored_mean([-0.6, 0.4, 0.6, 254.6, 999]).tolist() == [0, 0, 1, 255, 255]


def test_ycc_slots_follow_relight_packing():
    # ycc1044: jpegs 0-3 = (Y, Co, Cg)_0..3, jpeg 4 = Y4, Y5, Y6, jpeg 5 = Y7, Y8, Y9
    slots = ycc_slots(10, 4)
    assert slots[:12] == [(c, i) for i in range(4) for c in range(3)]
    assert slots[12:] == [(0, i) for i in range(4, 10)]


def test_mrgb_basis_is_unit_and_mean_is_stored():
    rng = np.random.default_rng(2)
    x = rng.uniform(0, 255, size=(400, 6, 3))
    mean, vectors = mrgb_basis(x, 5)
    assert mean.shape == (6, 3) and vectors.shape == (5, 6, 3)
    flat = vectors.reshape(5, -1)
    np.testing.assert_allclose(flat @ flat.T, np.eye(5), atol=1e-10)
    np.testing.assert_array_equal(mean, np.round(x.mean(axis=0)))


def test_mycc_negative_chroma_mean_is_recovered_by_the_basis():
    """relight clamps a negative Co/Cg mean to 0 and loses it; we take components about the clamp."""
    rng = np.random.default_rng(3)
    s, ndim = 600, 8
    light = rng.normal(size=(2, ndim))
    ycc = np.empty((s, ndim, 3))
    ycc[..., 0] = 120 + rng.normal(size=(s, 1)) * 20 * light[0]
    ycc[..., 1] = -40 + rng.normal(size=(s, 1)) * 5 * light[1]  # bluish: Co < 0
    ycc[..., 2] = 10 + rng.normal(size=(s, 1)) * 5 * light[0]
    mean, vectors = mycc_basis(ycc, 2, 2)
    assert np.all(mean[:, 1] == 0)
    assert np.all(vectors[1][:, [0, 2]] == 0) and np.all(vectors[2][:, [0, 1]] == 0)
    basis, rng_ = quantise_basis(mean, vectors)
    mean_q, vectors_q = dequantise_basis(basis, rng_)
    matrix, offset = projection_matrix(mean_q, vectors_q)
    coeffs = ycc.reshape(s, -1) @ matrix + offset
    recon = mean_q.reshape(-1) + coeffs @ vectors_q.reshape(len(vectors_q), -1)
    error = recon.reshape(s, ndim, 3) - ycc
    assert np.abs(error[..., 1]).mean() < 0.5  # the −40 offset is carried by the Co component
    assert np.abs(error).max() < 2.0


def test_projection_matrix_is_least_squares_for_a_skewed_basis():
    rng = np.random.default_rng(4)
    e = np.array([[1.0, 0.0, 0.0], [0.8, 0.6, 0.0]])  # not orthogonal
    m = np.array([5.0, 5.0, 5.0])
    c = rng.normal(size=(10, 2))
    x = m + c @ e
    matrix, offset = projection_matrix(m, e)
    np.testing.assert_allclose(x @ matrix + offset, c, atol=1e-10)
