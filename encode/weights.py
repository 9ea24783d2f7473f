"""Light-dependent weights of every RTI basis, with relight's conventions.

Each function maps light directions (unit vectors in the dome frame: x image right, y image top,
z toward the camera) to the weights that multiply a bundle's planes or basis slots: polynomial
terms for PTM, hemispherical harmonics for HSH, real spherical harmonics for SH, a normalised
Gaussian kernel over the capture lights for RBF, and bilinear weights on an octahedral grid of
directions for BILINEAR (reference ``relight-format.md`` §2.4, §3.2).

Examples
--------
>>> import numpy as np
>>> ptm_weights(np.array([0.6, 0.0, 0.8]), 6).round(2).tolist()
[[1.0, 0.6, 0.0, 0.36, 0.0, 0.0]]
>>> octahedral_coords(np.array([0.0, 0.0, 1.0]), 8).tolist()
[[3.5, 3.5]]
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "ptm_weights",
    "hsh_weights",
    "sh_weights",
    "octahedral_coords",
    "octahedral_directions",
    "bilinear_weights",
    "rbf_weights",
    "adaptive_rbf_weights",
]

#: relight's C++ clamp of the HSH zenith angle, ``π/2 − 0.01``.
HSH_MAX_THETA = np.pi / 2 - 0.01


def _as_lights(lights, name: str = "lights") -> np.ndarray:
    """Return ``lights`` as a float64 array of shape (N, 3); a single (3,) vector becomes (1, 3)."""
    array = np.asarray(lights, dtype=np.float64)
    if array.ndim == 1:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != 3:
        raise ValueError(f"{name} must have shape (3,) or (N, 3), got {np.shape(lights)}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite")
    return array


def _check_resolution(resolution) -> int:
    if int(resolution) != resolution or resolution < 2:
        raise ValueError(f"resolution must be an integer >= 2, got {resolution!r}")
    return int(resolution)


def ptm_weights(lights, nterms: int) -> np.ndarray:
    """Return the PTM polynomial terms ``1, lx, ly, lx², lx·ly, ly²`` at each light.

    Parameters
    ----------
    lights : array_like of shape (N, 3) or (3,)
        Light directions; only ``lx`` and ``ly`` are used.
    nterms : {3, 6}
        3 for first-degree PTM (rgb 9 / lrgb 6 planes), 6 for the biquadratic one.

    Returns
    -------
    ndarray of shape (N, nterms), float64

    Examples
    --------
    >>> ptm_weights([[0.5, -0.5, 0.7071]], 3).tolist()
    [[1.0, 0.5, -0.5]]
    """
    if nterms not in (3, 6):
        raise ValueError(f"nterms must be 3 or 6 for PTM, got {nterms!r}")
    array = _as_lights(lights)
    lx, ly = array[:, 0], array[:, 1]
    terms = [np.ones_like(lx), lx, ly, lx * lx, lx * ly, ly * ly]
    return np.stack(terms[:nterms], axis=1)


def hsh_weights(lights, nterms: int = 9, *, max_theta: float = HSH_MAX_THETA) -> np.ndarray:
    """Return the hemispherical-harmonics terms at each light (relight's C++ definition).

    Parameters
    ----------
    lights : array_like of shape (N, 3) or (3,)
        Unit light directions.
    nterms : {4, 9}
        4 for 12-plane HSH, 9 for 27-plane HSH.
    max_theta : float, optional
        Zenith angles are clamped to this (relight C++: π/2 − 0.01; OpenLIME uses π/2 − 0.15).

    Returns
    -------
    ndarray of shape (N, nterms), float64

    Examples
    --------
    >>> w = hsh_weights([0.0, 0.0, 1.0])
    >>> round(float(w[0, 0]), 4), round(float(w[0, 2]), 4), round(float(w[0, 6]), 4)
    (0.3989, 0.691, 0.8921)
    """
    if nterms not in (4, 9):
        raise ValueError(f"nterms must be 4 or 9 for HSH, got {nterms!r}")
    array = _as_lights(lights)
    phi = np.mod(np.arctan2(array[:, 1], array[:, 0]), 2 * np.pi)
    theta = np.minimum(np.arccos(np.clip(array[:, 2], -1.0, 1.0)), max_theta)
    ct = np.cos(theta)
    cp = np.cos(phi)
    sp = np.sin(phi)
    ct2 = ct * ct
    k = np.sqrt(np.maximum(ct - ct2, 0.0))
    pi = np.pi
    terms = [
        np.full_like(ct, 1.0 / np.sqrt(2 * pi)),
        np.sqrt(6 / pi) * cp * k,
        np.sqrt(3 / (2 * pi)) * (2 * ct - 1),
        np.sqrt(6 / pi) * k * sp,
        np.sqrt(30 / pi) * np.cos(2 * phi) * (ct2 - ct),
        np.sqrt(30 / pi) * cp * (2 * ct - 1) * k,
        np.sqrt(5 / (2 * pi)) * (1 - 6 * ct + 6 * ct2),
        np.sqrt(30 / pi) * (2 * ct - 1) * k * sp,
        np.sqrt(30 / pi) * (ct2 - ct) * np.sin(2 * phi),
    ]
    return np.stack(terms[:nterms], axis=1)


def sh_weights(lights, nterms: int = 9) -> np.ndarray:
    """Return relight's C++ real spherical-harmonics terms at each light (type ``sh``).

    Parameters
    ----------
    lights : array_like of shape (N, 3) or (3,)
        Unit light directions.
    nterms : {4, 9}
        Number of terms.

    Returns
    -------
    ndarray of shape (N, nterms), float64

    Notes
    -----
    OpenLIME's SH differs (terms 1, 3, 5, 7 swapped, term 6 halved, term 8 negated), so SH
    bundles do not look the same in both viewers (reference §3.2.3). This follows relight.

    Examples
    --------
    >>> round(float(sh_weights([0.0, 0.0, 1.0])[0, 2]), 4)
    0.4886
    """
    if nterms not in (4, 9):
        raise ValueError(f"nterms must be 4 or 9 for SH, got {nterms!r}")
    array = _as_lights(lights)
    x, y, z = array[:, 0], array[:, 1], array[:, 2]
    a = 0.5 * np.sqrt(3 / np.pi)
    b = 0.5 * np.sqrt(15 / np.pi)
    terms = [
        np.full_like(x, 0.5 / np.sqrt(np.pi)),
        a * y,
        a * z,
        a * x,
        b * x * y,
        b * y * z,
        0.25 * np.sqrt(5 / np.pi) * (3 * z * z - 1),
        b * x * z,
        0.25 * np.sqrt(15 / np.pi) * (x * x - y * y),
    ]
    return np.stack(terms[:nterms], axis=1)


def octahedral_coords(lights, resolution: int) -> np.ndarray:
    """Return the octahedral-grid coordinates ``(gx, gy)`` of each light direction.

    The upper hemisphere maps onto the square by ``s = |lx|+|ly|+|lz|``, ``u = (lx+ly)/s``,
    ``v = (ly−lx)/s``, ``g = (·+1)/2·(res−1)``: the zenith is the centre, the ±x and ±y horizon
    directions are the corners.

    Parameters
    ----------
    lights : array_like of shape (N, 3) or (3,)
        Light directions (need not be unit length).
    resolution : int
        Side of the grid (relight default 8).

    Returns
    -------
    ndarray of shape (N, 2), float64, values in ``[0, resolution − 1]``

    Examples
    --------
    >>> octahedral_coords([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], 3).tolist()
    [[2.0, 0.0], [2.0, 2.0]]
    """
    res = _check_resolution(resolution)
    array = _as_lights(lights)
    s = np.abs(array).sum(axis=1)
    if np.any(s == 0):
        raise ValueError("lights must not contain zero vectors")
    u = (array[:, 0] + array[:, 1]) / s
    v = (array[:, 1] - array[:, 0]) / s
    return np.stack([(u + 1) / 2 * (res - 1), (v + 1) / 2 * (res - 1)], axis=1)


def octahedral_directions(resolution: int) -> np.ndarray:
    """Return the unit direction of every octahedral grid node, node index ``x + y·res``.

    Parameters
    ----------
    resolution : int
        Side of the grid.

    Returns
    -------
    ndarray of shape (resolution², 3), float64

    Examples
    --------
    >>> octahedral_directions(3)[4].tolist()
    [0.0, 0.0, 1.0]
    >>> np.allclose(octahedral_coords(octahedral_directions(5), 5)[7], [2, 1])
    True
    """
    res = _check_resolution(resolution)
    y, x = np.divmod(np.arange(res * res), res)
    ox = 2.0 * x / (res - 1) - 1.0
    oy = 2.0 * y / (res - 1) - 1.0
    big_x = (ox - oy) / 2
    big_y = (ox + oy) / 2
    big_z = np.maximum(0.0, 1.0 - np.abs(big_x) - np.abs(big_y))
    n = np.stack([big_x, big_y, big_z], axis=1)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def bilinear_weights(lights, resolution: int) -> np.ndarray:
    """Return the bilinear interpolation weights of each light on the octahedral grid.

    ``sx = clamp(⌊gx⌋, 0, res−2)``, ``dx = gx − sx`` (same for y); the four nodes
    ``(sx, sy), (sx+1, sy), (sx, sy+1), (sx+1, sy+1)`` get ``(1−dx)(1−dy), dx(1−dy), (1−dx)dy,
    dx·dy``.

    Parameters
    ----------
    lights : array_like of shape (N, 3) or (3,)
        Light directions.
    resolution : int
        Side of the grid.

    Returns
    -------
    ndarray of shape (N, resolution²), float64
        Dense matrix with at most four non-zeros per row, rows summing to 1.

    Examples
    --------
    >>> w = bilinear_weights([0.0, 0.0, 1.0], 8)
    >>> np.flatnonzero(w[0]).tolist(), float(w[0, 27])
    ([27, 28, 35, 36], 0.25)
    """
    res = _check_resolution(resolution)
    g = octahedral_coords(lights, res)
    s = np.clip(np.floor(g), 0, res - 2).astype(np.int64)
    d = g - s
    n = g.shape[0]
    out = np.zeros((n, res * res))
    rows = np.arange(n)
    sx, sy = s[:, 0], s[:, 1]
    dx, dy = d[:, 0], d[:, 1]
    np.add.at(out, (rows, sx + sy * res), (1 - dx) * (1 - dy))
    np.add.at(out, (rows, sx + 1 + sy * res), dx * (1 - dy))
    np.add.at(out, (rows, sx + (sy + 1) * res), (1 - dx) * dy)
    np.add.at(out, (rows, sx + 1 + (sy + 1) * res), dx * dy)
    return out


def _squared_distances(query, lights) -> np.ndarray:
    q = _as_lights(query, "query")
    ell = _as_lights(lights)
    if ell.shape[0] == 0:
        raise ValueError("lights must hold at least one light")
    return ((q[:, None, :] - ell[None, :, :]) ** 2).sum(axis=2)


def rbf_weights(query, lights, sigma: float, *, cutoff: float = 0.001) -> np.ndarray:
    """Return relight's normalised Gaussian kernel weights from query directions to the lights.

    ``w_i = exp(−|ℓ − L_i|²/σ²)``, normalised to sum 1; weights not above ``cutoff`` are
    dropped and the rest renormalised to sum 1 (relight C++ and relight.js, reference §3.2.4;
    the encoder's BILINEAR prior uses the same kernel with ``cutoff=0.005``).

    Parameters
    ----------
    query : array_like of shape (M, 3) or (3,)
        Directions at which to interpolate.
    lights : array_like of shape (N, 3)
        The capture lights, as stored in the bundle.
    sigma : float
        Kernel width (relight default 0.125).
    cutoff : float, optional
        Threshold on the normalised weights.

    Returns
    -------
    ndarray of shape (M, N), float64, rows summing to 1

    Examples
    --------
    >>> lights = np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 0.995], [0.9, 0.0, 0.436]])
    >>> rbf_weights([0.0, 0.0, 1.0], lights, 0.125).round(3).tolist()
    [[0.655, 0.345, 0.0]]
    """
    if not np.isfinite(sigma) or sigma <= 0:
        raise ValueError(f"sigma must be a positive number, got {sigma!r}")
    if not 0 <= cutoff < 1:
        raise ValueError(f"cutoff must be in [0, 1), got {cutoff!r}")
    d2 = _squared_distances(query, lights)
    # Subtracting each row's smallest distance leaves the normalised weights unchanged and
    # keeps the nearest light's weight at 1, so nothing underflows to an all-zero row.
    w = np.exp(-(d2 - d2.min(axis=1, keepdims=True)) / (sigma * sigma))
    w /= w.sum(axis=1, keepdims=True)
    w[w <= cutoff] = 0.0
    return w / w.sum(axis=1, keepdims=True)


def adaptive_rbf_weights(query, lights, *, alpha: float = 8.0) -> np.ndarray:
    """Return OpenLIME's adaptive RBF weights (it ignores the bundle's ``sigma``).

    ``m = Σ d_i e^(−2 d_i) / Σ e^(−2 d_i)`` over all lights (``d_i = |ℓ − L_i|``),
    ``ε = alpha/m``, ``w_i = exp(−ε d_i²)`` normalised, with no cut-off (reference §3.2.4).

    Parameters
    ----------
    query : array_like of shape (M, 3) or (3,)
        Directions at which to interpolate.
    lights : array_like of shape (N, 3)
        The capture lights.
    alpha : float, optional
        OpenLIME's constant, 8.

    Returns
    -------
    ndarray of shape (M, N), float64, rows summing to 1

    Examples
    --------
    >>> lights = np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 0.995], [0.9, 0.0, 0.436]])
    >>> w = adaptive_rbf_weights([0.0, 0.0, 1.0], lights)
    >>> bool(w[0, 2] > 0), round(float(w.sum()), 6)
    (True, 1.0)
    """
    if not np.isfinite(alpha) or alpha <= 0:
        raise ValueError(f"alpha must be a positive number, got {alpha!r}")
    d2 = _squared_distances(query, lights)
    d = np.sqrt(d2)
    e = np.exp(-2.0 * d)
    m = (d * e).sum(axis=1, keepdims=True) / e.sum(axis=1, keepdims=True)
    eps = alpha / np.maximum(m, 1e-12)
    w = np.exp(-eps * (d2 - d2.min(axis=1, keepdims=True)))
    return w / w.sum(axis=1, keepdims=True)
