"""Resampling light samples onto the octahedral grid of a BILINEAR basis (Tikhonov-regularised).

Each pixel's N light samples ``b`` become grid values ``x`` (one per node of the res×res
octahedral grid) that minimise ``|A·x − b|² + k·|x − B·b|²``: ``A`` (N × res²) interpolates the
grid bilinearly at each light, as every viewer does; ``B`` (res² × N) is the prior, relight's
normalised Gaussian kernel from each node to the lights (cut-off 0.005). The closed form is
``x = M·b`` with ``M = B + (AᵀA + kI)⁻¹ Aᵀ (I − A B)`` (reference ``relight-format.md`` §2.4).
Unlike relight, M is kept dense (no 0.005 threshold) and solved, not inverted.

Examples
--------
>>> import numpy as np
>>> from encode.weights import bilinear_weights
>>> lights = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [0.0, 0.6, 0.8], [-0.6, 0.0, 0.8]])
>>> m = resample_matrix(lights, 4, sigma=0.5, regularisation=1e-6)
>>> m.shape
(16, 4)
>>> b = np.array([10.0, 20.0, 30.0, 40.0])
>>> np.allclose(bilinear_weights(lights, 4) @ (m @ b), b, atol=1e-3)
True
"""

from __future__ import annotations

import numpy as np

from encode.weights import bilinear_weights, octahedral_directions, rbf_weights

__all__ = ["PRIOR_CUTOFF", "prior_matrix", "resample_matrix", "resample"]

#: relight's threshold on the normalised prior weights.
PRIOR_CUTOFF = 0.005


def _check(sigma: float, regularisation: float) -> None:
    if not np.isfinite(sigma) or sigma <= 0:
        raise ValueError(f"sigma must be a positive number, got {sigma!r}")
    if not np.isfinite(regularisation) or regularisation <= 0:
        raise ValueError(f"regularisation must be a positive number, got {regularisation!r}")


def prior_matrix(lights, resolution: int, *, sigma: float) -> np.ndarray:
    """Return the prior ``B`` (res² × N): normalised Gaussian weights from each node to the lights.

    Examples
    --------
    >>> import numpy as np
    >>> b = prior_matrix(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]), 3, sigma=0.3)
    >>> b.shape, np.allclose(b.sum(axis=1), 1.0)
    ((9, 2), True)
    """
    _check(sigma, 1.0)
    return rbf_weights(octahedral_directions(resolution), lights, sigma, cutoff=PRIOR_CUTOFF)


def resample_matrix(lights, resolution: int, *, sigma: float, regularisation: float) -> np.ndarray:
    """Return ``M`` (res² × N) mapping N light samples to grid values.

    Parameters
    ----------
    lights : array_like of shape (N, 3)
        Unit light directions.
    resolution : int
        Side of the octahedral grid.
    sigma : float
        Width of the Gaussian prior.
    regularisation : float
        Tikhonov weight ``k`` of the prior (relight's ``-R``, default 0.1).

    Returns
    -------
    ndarray of shape (resolution², N), float64
    """
    _check(sigma, regularisation)
    lights = np.asarray(lights, dtype=np.float64)
    a = bilinear_weights(lights, resolution)
    b = prior_matrix(lights, resolution, sigma=sigma)
    n = a.shape[1]
    lhs = a.T @ a + regularisation * np.eye(n)
    rhs = a.T @ (np.eye(a.shape[0]) - a @ b)
    return b + np.linalg.solve(lhs, rhs)


def resample(samples, matrix) -> np.ndarray:
    """Apply a resampling matrix to per-light samples.

    Parameters
    ----------
    samples : array_like of shape (S, N, C)
        S pixels, N lights, C channels.
    matrix : array_like of shape (G, N)

    Returns
    -------
    ndarray of shape (S, G, C), float32

    Examples
    --------
    >>> import numpy as np
    >>> resample(np.ones((2, 3, 3)), np.full((4, 3), 0.5)).shape
    (2, 4, 3)
    """
    x = np.asarray(samples, dtype=np.float32)
    m = np.asarray(matrix, dtype=np.float32)
    return np.einsum("gn,snc->sgc", m, x, optimize=True).astype(np.float32, copy=False)
