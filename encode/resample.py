"""Resampling light samples onto the octahedral grid of a BILINEAR basis (Tikhonov-regularised).

Each pixel's N light samples ``b`` become grid values ``x`` (one per node of the res×res
octahedral grid) that minimise ``|A·x − b|² + k·|x − B·b|² + μ·|D·(x − B·b)|²``: ``A``
(N × res²) interpolates the grid bilinearly at each light, as every viewer does; ``B``
(res² × N) is the prior toward which the nodes are pulled, and ``D`` takes the differences
between neighbouring grid nodes (``DᵀD = L``, the grid's graph Laplacian), so ``μ`` smooths the
correction the samples make to the prior. The closed form is ``x = M·b`` with
``M = B + (AᵀA + kI + μL)⁻¹ Aᵀ (I − A B)`` (reference ``relight-format.md`` §2.4 for μ = 0).
Only M depends on the prior: the bundle is a plain ``bilinear`` one that every viewer renders.

Two families of prior (:data:`PRIOR_FAMILIES`):

- ``"kriging"`` (the default): a Gaussian-process interpolation of the samples at the nodes
  (:func:`kriging_weights`), kernel ``k(x, y) = exp(−|x − y|²/ℓ²)`` with a nugget ν on the
  diagonal, and optionally a polynomial mean (HSH of 4 or 9 terms, or the PTM terms:
  universal kriging): with
  ``K = k(L, L) + νI`` and ``K_XL = k(X, L)`` (X the nodes, L the lights),
  ``B = K_XL·K⁻¹`` without a mean, and with the terms ``H`` (at the lights) and ``H_X`` (at the
  nodes) of the mean, ``S = (HᵀK⁻¹H + 10⁻⁸·I)⁻¹HᵀK⁻¹`` (its generalised least squares) and
  ``B = H_X·S + K_XL·K⁻¹·(I − H·S)``: the mean follows the smooth part of the reflectance and
  the kernel interpolates what the mean leaves, exactly at the lights as ν → 0.
- ``"gaussian"`` (the former default, kept to reproduce it): a blend
  ``B = (1 − β)·B_rbf + β·B_hsh`` of relight's normalised Gaussian kernel from each node to the
  lights (width σ, cut-off 0.005) and a ridge fit of the samples by a few smooth light
  functions (HSH of 4 or 9 terms, or the 6 PTM terms) evaluated at the nodes. β = 0, μ = 0 is
  relight's resampling.

:mod:`encode.tuning` picks the family's parameters (and k, μ) by leave-one-light-out. On RealRTI
items 3/7/10 (18 planes, 12×12 grid, every 6th light held out) the kriging prior scores 31.90 dB
held-out PSNR on the mean against 30.77 for the Gaussian/polynomial one
(benchmarks/results/encode_quality.md). Unlike relight, M is kept
dense (no 0.005 threshold) and solved, not inverted.

Examples
--------
>>> import numpy as np
>>> from encode.weights import bilinear_weights
>>> lights = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [0.0, 0.6, 0.8], [-0.6, 0.0, 0.8]])
>>> m = resample_matrix(lights, 4, length=0.5, noise=0.1, regularisation=1e-6)
>>> m.shape
(16, 4)
>>> b = np.array([10.0, 20.0, 30.0, 40.0])
>>> np.allclose(bilinear_weights(lights, 4) @ (m @ b), b, atol=1e-3)
True
>>> g = resample_matrix(lights, 4, sigma=0.5, regularisation=0.1, blend=1.0, polynomial="hsh4", smoothing=0.1)
>>> np.allclose(g.sum(axis=1), 1.0)
True
"""

from __future__ import annotations

import numpy as np

from encode.weights import bilinear_weights, hsh_weights, octahedral_directions, ptm_weights, rbf_weights

__all__ = [
    "PRIOR_FAMILIES",
    "PRIOR_CUTOFF",
    "HSH_PRIOR_RIDGE",
    "POLYNOMIALS",
    "KRIGING_MEANS",
    "KRIGING_MEAN_RIDGE",
    "polynomial_terms",
    "prior_matrix",
    "hsh_prior_matrix",
    "blended_prior",
    "kriging_kernel",
    "kriging_weights",
    "kriging_prior",
    "grid_laplacian",
    "corrected_prior",
    "resample_matrix",
    "resample",
]

#: The families of BILINEAR prior: a Gaussian-process (kriging) interpolation, or relight's
#: normalised Gaussian kernel blended with a polynomial fit.
PRIOR_FAMILIES = ("kriging", "gaussian")

#: relight's threshold on the normalised prior weights.
PRIOR_CUTOFF = 0.005
#: Ridge on the non-constant terms of the polynomial prior, relative to the mean diagonal of HᵀH.
HSH_PRIOR_RIDGE = 0.01
#: The light functions a polynomial prior can fit: HSH of 4 or 9 terms, or the 6 PTM terms.
POLYNOMIALS = ("hsh4", "hsh9", "ptm")
#: Means of the kriging prior: none (zero mean), or one of the :data:`POLYNOMIALS`.
KRIGING_MEANS = ("none", *POLYNOMIALS)
#: Ridge added to ``HᵀK⁻¹H`` in the generalised least squares of the kriging mean.
KRIGING_MEAN_RIDGE = 1e-8


def _check(sigma: float, regularisation: float) -> None:
    if not np.isfinite(sigma) or sigma <= 0:
        raise ValueError(f"sigma must be a positive number, got {sigma!r}")
    if not np.isfinite(regularisation) or regularisation <= 0:
        raise ValueError(f"regularisation must be a positive number, got {regularisation!r}")


def _check_kriging(length: float, noise: float, mean: str) -> None:
    if not np.isfinite(length) or length <= 0:
        raise ValueError(f"length must be a positive number, got {length!r}")
    if not np.isfinite(noise) or noise < 0:
        raise ValueError(f"noise must be a number >= 0, got {noise!r}")
    if mean not in KRIGING_MEANS:
        raise ValueError(f"mean must be one of {', '.join(KRIGING_MEANS)}, got {mean!r}")


def _check_extra(blend: float, polynomial: str, smoothing: float) -> None:
    if not np.isfinite(blend) or not 0.0 <= blend <= 1.0:
        raise ValueError(f"blend must be between 0 and 1, got {blend!r}")
    if polynomial not in POLYNOMIALS:
        raise ValueError(f"polynomial must be one of {', '.join(POLYNOMIALS)}, got {polynomial!r}")
    if not np.isfinite(smoothing) or smoothing < 0:
        raise ValueError(f"smoothing must be a number >= 0, got {smoothing!r}")


def polynomial_terms(directions, polynomial: str) -> np.ndarray:
    """Return the terms (N × T) of a polynomial prior at ``directions`` (first term constant).

    Examples
    --------
    >>> polynomial_terms([[0.0, 0.0, 1.0]], "ptm").round(3).tolist()
    [[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]]
    """
    _check_extra(0.0, polynomial, 0.0)
    if polynomial == "ptm":
        return ptm_weights(directions, 6)
    return hsh_weights(directions, int(polynomial[3:]))


def prior_matrix(lights, resolution: int, *, sigma: float) -> np.ndarray:
    """Return the Gaussian prior ``B_rbf`` (res² × N): normalised weights from each node to the lights.

    Examples
    --------
    >>> import numpy as np
    >>> b = prior_matrix(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]), 3, sigma=0.3)
    >>> b.shape, np.allclose(b.sum(axis=1), 1.0)
    ((9, 2), True)
    """
    _check(sigma, 1.0)
    return rbf_weights(octahedral_directions(resolution), lights, sigma, cutoff=PRIOR_CUTOFF)


def hsh_prior_matrix(lights, resolution: int, *, polynomial: str = "hsh9") -> np.ndarray:
    """Return the polynomial prior ``B_hsh`` (res² × N): a ridge fit at the lights, evaluated at the nodes.

    ``B_hsh = H_nodes·(HᵀH + λ·s·D)⁻¹Hᵀ`` with ``H`` the terms of ``polynomial`` at the lights
    (:func:`polynomial_terms`), ``s`` the mean diagonal of ``HᵀH``, ``λ`` =
    :data:`HSH_PRIOR_RIDGE` and ``D`` leaving the constant term unpenalised, so the fit is
    defined for any number of lights and keeps constants exactly.

    Examples
    --------
    >>> import numpy as np
    >>> ell = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [0.0, 0.6, 0.8]])
    >>> b = hsh_prior_matrix(ell, 3, polynomial="hsh4")
    >>> b.shape, np.allclose(b.sum(axis=1), 1.0)
    ((9, 3), True)
    """
    h = polynomial_terms(np.asarray(lights, dtype=np.float64), polynomial)
    t = h.shape[1]
    gram = h.T @ h
    penalty = np.full(t, HSH_PRIOR_RIDGE * np.trace(gram) / t)
    penalty[0] = 0.0
    solver = np.linalg.solve(gram + np.diag(penalty), h.T)
    return polynomial_terms(octahedral_directions(resolution), polynomial) @ solver


def kriging_kernel(x, y, length: float) -> np.ndarray:
    """Return the kriging kernel ``exp(−|x − y|²/ℓ²)`` (len(x) × len(y)) between two sets of directions.

    Examples
    --------
    >>> kriging_kernel([[0.0, 0.0, 1.0]], [[0.0, 0.0, 1.0], [0.6, 0.0, 0.8]], 0.5).round(4).tolist()
    [[1.0, 0.2019]]
    """
    a = np.asarray(x, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(y, dtype=np.float64).reshape(-1, 3)
    d2 = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T
    return np.exp(-np.maximum(d2, 0.0) / (length * length))


def kriging_weights(query, lights, *, length: float, noise: float, mean: str = "none") -> np.ndarray:
    """Return the kriging predictor (Q × N): the values at ``query`` from samples at ``lights``.

    ``K = k(L, L) + νI``, ``K_QL = k(Q, L)`` (:func:`kriging_kernel`). Without a mean the
    predictor is ``K_QL·K⁻¹``; with one (terms ``H`` at the lights, ``H_Q`` at the queries,
    :func:`polynomial_terms`) it is universal kriging,
    ``H_Q·S + K_QL·K⁻¹·(I − H·S)`` with ``S = (HᵀK⁻¹H + εI)⁻¹HᵀK⁻¹`` (ε =
    :data:`KRIGING_MEAN_RIDGE`): any function of the mean's span is reproduced exactly, and
    as ν → 0 the samples are interpolated exactly.

    Parameters
    ----------
    query : array_like of shape (Q, 3)
        Unit directions at which to predict.
    lights : array_like of shape (N, 3)
        Unit light directions of the samples.
    length : float
        Kernel length ℓ (> 0).
    noise : float
        Nugget ν added to the kernel's diagonal (>= 0; 0 interpolates, when K is invertible).
    mean : {"none", "hsh4", "hsh9", "ptm"}, optional
        The mean functions.

    Returns
    -------
    ndarray of shape (Q, N), float64

    Examples
    --------
    >>> import numpy as np
    >>> ell = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [0.0, 0.6, 0.8], [-0.6, 0.0, 0.8], [0.0, -0.6, 0.8]])
    >>> w = kriging_weights([[0.3, 0.3, 0.906]], ell, length=0.5, noise=0.1, mean="hsh4")
    >>> w.shape, bool(np.isclose(w.sum(), 1.0))                  # the constant is in the mean
    ((1, 5), True)
    >>> np.allclose(kriging_weights(ell, ell, length=0.5, noise=0.0), np.eye(5))
    True
    """
    _check_kriging(length, noise, mean)
    q = np.asarray(query, dtype=np.float64).reshape(-1, 3)
    ell = np.asarray(lights, dtype=np.float64).reshape(-1, 3)
    n = ell.shape[0]
    k_inv = np.linalg.inv(kriging_kernel(ell, ell, length) + noise * np.eye(n))
    k_inv = 0.5 * (k_inv + k_inv.T)
    cross = kriging_kernel(q, ell, length) @ k_inv  # K_QL·K⁻¹
    if mean == "none":
        return cross
    h = polynomial_terms(ell, mean)
    kh = k_inv @ h
    s = np.linalg.solve(h.T @ kh + KRIGING_MEAN_RIDGE * np.eye(h.shape[1]), kh.T)  # (T, N)
    return polynomial_terms(q, mean) @ s + cross - (cross @ h) @ s


def kriging_prior(lights, resolution: int, *, length: float, noise: float, mean: str = "none") -> np.ndarray:
    """Return the kriging prior ``B`` (res² × N): :func:`kriging_weights` at the grid nodes.

    Examples
    --------
    >>> import numpy as np
    >>> ell = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [0.0, 0.6, 0.8], [-0.6, 0.0, 0.8]])
    >>> kriging_prior(ell, 3, length=0.45, noise=0.1, mean="hsh4").shape
    (9, 4)
    """
    return kriging_weights(octahedral_directions(resolution), lights, length=length, noise=noise, mean=mean)


def grid_laplacian(resolution: int) -> np.ndarray:
    """Return the graph Laplacian (res² × res²) of the grid, 4-neighbour, node index ``x + y·res``.

    Examples
    --------
    >>> lap = grid_laplacian(3)
    >>> lap.shape, float(lap[4, 4]), float(lap[0, 0]), bool(np.allclose(lap.sum(axis=1), 0))
    ((9, 9), 4.0, 2.0, True)
    """
    res = int(resolution)
    if res < 2:
        raise ValueError(f"resolution must be at least 2, got {resolution!r}")
    idx = np.arange(res * res).reshape(res, res)  # [y, x]
    pairs = np.concatenate(
        [np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1), np.stack([idx[:-1].ravel(), idx[1:].ravel()], 1)]
    )
    lap = np.zeros((res * res, res * res))
    np.add.at(lap, (pairs[:, 0], pairs[:, 0]), 1.0)
    np.add.at(lap, (pairs[:, 1], pairs[:, 1]), 1.0)
    np.add.at(lap, (pairs[:, 0], pairs[:, 1]), -1.0)
    np.add.at(lap, (pairs[:, 1], pairs[:, 0]), -1.0)
    return lap


def blended_prior(lights, resolution: int, *, sigma: float, blend: float = 0.0, polynomial: str = "hsh9") -> np.ndarray:
    """Return ``(1 − blend)·B_rbf + blend·B_hsh`` (res² × N) (:func:`prior_matrix`, :func:`hsh_prior_matrix`)."""
    _check(sigma, 1.0)
    _check_extra(blend, polynomial, 0.0)
    out = np.zeros((int(resolution) ** 2, np.asarray(lights).shape[0]))
    if blend < 1.0:
        out += (1.0 - blend) * prior_matrix(lights, resolution, sigma=sigma)
    if blend > 0.0:
        out += blend * hsh_prior_matrix(lights, resolution, polynomial=polynomial)
    return out


def corrected_prior(lights, resolution: int, prior, *, regularisation: float, smoothing: float = 0.0) -> np.ndarray:
    """Return ``M = B + (AᵀA + kI + μL)⁻¹Aᵀ(I − A·B)`` (res² × N) for a prior ``B`` (res² × N).

    Examples
    --------
    >>> import numpy as np
    >>> ell = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [0.0, 0.6, 0.8]])
    >>> np.allclose(corrected_prior(ell, 3, np.full((9, 3), 1 / 3), regularisation=0.1).sum(axis=1), 1.0)
    True
    """
    if not np.isfinite(regularisation) or regularisation <= 0:
        raise ValueError(f"regularisation must be a positive number, got {regularisation!r}")
    if not np.isfinite(smoothing) or smoothing < 0:
        raise ValueError(f"smoothing must be a number >= 0, got {smoothing!r}")
    a = bilinear_weights(np.asarray(lights, dtype=np.float64), resolution)
    b = np.asarray(prior, dtype=np.float64)
    g = a.shape[1]
    lhs = a.T @ a + regularisation * np.eye(g)
    if smoothing > 0:
        lhs += smoothing * grid_laplacian(resolution)
    return b + np.linalg.solve(lhs, a.T @ (np.eye(a.shape[0]) - a @ b))


def resample_matrix(
    lights,
    resolution: int,
    *,
    regularisation: float,
    smoothing: float = 0.0,
    sigma: float | None = None,
    blend: float = 0.0,
    polynomial: str = "hsh9",
    length: float | None = None,
    noise: float | None = None,
    mean: str = "none",
) -> np.ndarray:
    """Return ``M`` (res² × N) mapping N light samples to grid values.

    The prior is the kriging one when ``length`` is given (with ``noise`` and ``mean``), the
    Gaussian/polynomial one when ``sigma`` is (with ``blend`` and ``polynomial``); exactly one of
    the two.

    Parameters
    ----------
    lights : array_like of shape (N, 3)
        Unit light directions.
    resolution : int
        Side of the octahedral grid.
    regularisation : float
        Tikhonov weight ``k`` of the prior (relight's ``-R``, default 0.1).
    smoothing : float, optional
        Weight μ of the grid-Laplacian penalty on the correction to the prior (0: none, as relight).
    sigma : float, optional
        Width of the Gaussian prior.
    blend : float, optional
        Gaussian family: share β of the polynomial prior (0: relight's Gaussian prior only).
    polynomial : {"hsh4", "hsh9", "ptm"}, optional
        Gaussian family: light functions of the polynomial prior.
    length, noise : float, optional
        Kriging family: kernel length ℓ and nugget ν (:func:`kriging_weights`).
    mean : {"none", "hsh4", "hsh9", "ptm"}, optional
        Kriging family: the mean functions.

    Returns
    -------
    ndarray of shape (resolution², N), float64
    """
    if (sigma is None) == (length is None):
        raise ValueError("give sigma (the Gaussian prior) or length (the kriging prior), not both or neither")
    lights = np.asarray(lights, dtype=np.float64)
    if length is not None:
        if noise is None:
            raise ValueError("the kriging prior needs noise (the nugget), got None")
        b = kriging_prior(lights, resolution, length=length, noise=noise, mean=mean)
    else:
        _check(sigma, regularisation)
        _check_extra(blend, polynomial, smoothing)
        b = blended_prior(lights, resolution, sigma=sigma, blend=blend, polynomial=polynomial)
    return corrected_prior(lights, resolution, b, regularisation=regularisation, smoothing=smoothing)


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
