"""Quantisation of coefficient planes and of the PCA basis, in relight's 0..255 domain.

Each coefficient plane p is stored as a byte ``q = round(255·(v/255/scale_p + bias_p))`` with
``scale_p = (hi_p − lo_p)/255`` and ``bias_p = −lo_p/(hi_p − lo_p)``, and read back as
``v̂ = (q − 255·bias_p)·scale_p`` (reference ``relight-format.md`` §1.5). relight truncates; we
round, which removes its −0.5 LSB bias and decodes with the same formula. The basis (mean and
unit eigenvectors) is stored as ``round(127 + range_p·e_p)`` with ``range_p = 127/max|e_p|``.

Examples
--------
>>> import numpy as np
>>> scale, bias = scale_bias(np.array([-10.0]), np.array([245.0]))
>>> q = quantise_planes(np.array([[-10.0], [0.0], [245.0]]), scale, bias)
>>> q.ravel().tolist()
[0, 10, 255]
>>> dequantise_planes(q, scale, bias).ravel().tolist()
[-10.0, 0.0, 245.0]
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "coefficient_range",
    "scale_bias",
    "quantise_planes",
    "dequantise_planes",
    "quantise_basis",
    "dequantise_basis",
]

#: relight's smallest range: when ``hi <= lo`` it uses ``hi = lo + 1e-6``.
MIN_SPAN = 1e-6


def coefficient_range(samples, *, quantile: float = 0.995) -> tuple[np.ndarray, np.ndarray]:
    """Return each plane's quantisation range from sample coefficients (relight ``minmaxMaterial``).

    ``lo = sorted[⌊(1−Q)/2·n⌋]`` and ``hi = sorted[⌊(1+Q)/2·n⌋]`` per column: with the default
    Q = 0.995 these are the 0.25 % and 99.75 % quantiles; Q = 1 gives the full min/max. When
    ``hi <= lo``, ``hi = lo + 1e-6``.

    Parameters
    ----------
    samples : array_like of shape (n, P)
        Projected coefficients of n sample pixels, 0..255 units.
    quantile : float, optional
        Fraction of the samples kept inside the range, in (0, 1].

    Returns
    -------
    lo, hi : ndarray of shape (P,), float64

    Examples
    --------
    >>> values = np.arange(1000.0)[:, None]
    >>> [float(a[0]) for a in coefficient_range(values)]
    [2.0, 997.0]
    >>> [float(a[0]) for a in coefficient_range(values, quantile=1.0)]
    [0.0, 999.0]
    """
    array = np.asarray(samples, dtype=np.float64)
    if array.ndim != 2 or array.shape[0] == 0:
        raise ValueError(f"samples must have shape (n, P) with n >= 1, got {np.shape(samples)}")
    if not 0 < quantile <= 1:
        raise ValueError(f"quantile must be in (0, 1], got {quantile!r}")
    if not np.all(np.isfinite(array)):
        raise ValueError("samples must be finite")
    n = array.shape[0]
    low = min(int(np.floor((1 - quantile) / 2 * n)), n - 1)
    high = min(int(np.floor((1 + quantile) / 2 * n)), n - 1)
    part = np.partition(array, sorted({low, high}), axis=0)
    lo = part[low].copy()
    hi = part[high].copy()
    flat = hi <= lo
    hi[flat] = lo[flat] + MIN_SPAN
    return lo, hi


def scale_bias(lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """Return relight's per-plane ``scale = (hi − lo)/255`` and ``bias = −lo/(hi − lo)``.

    Parameters
    ----------
    lo, hi : array_like of shape (P,)
        Range of each plane (0..255 units); ``hi <= lo`` is widened to ``lo + 1e-6``.

    Returns
    -------
    scale, bias : ndarray of shape (P,), float64

    Examples
    --------
    >>> [a.tolist() for a in scale_bias([0.0, -51.0], [255.0, 204.0])]
    [[1.0, 1.0], [-0.0, 0.2]]
    """
    lo_a = np.atleast_1d(np.asarray(lo, dtype=np.float64))
    hi_a = np.atleast_1d(np.asarray(hi, dtype=np.float64))
    if lo_a.shape != hi_a.shape or lo_a.ndim != 1:
        raise ValueError(f"lo and hi must be 1-D of the same length, got {lo_a.shape} and {hi_a.shape}")
    if not (np.all(np.isfinite(lo_a)) and np.all(np.isfinite(hi_a))):
        raise ValueError("lo and hi must be finite")
    hi_a = np.where(hi_a <= lo_a, lo_a + MIN_SPAN, hi_a)
    span = hi_a - lo_a
    return span / 255.0, -lo_a / span


def _check_scale_bias(scale, bias, planes: int) -> tuple[np.ndarray, np.ndarray]:
    s = np.asarray(scale, dtype=np.float64).ravel()
    b = np.asarray(bias, dtype=np.float64).ravel()
    if s.shape != (planes,) or b.shape != (planes,):
        raise ValueError(
            f"scale and bias must have {planes} entries (one per plane), got {s.size} and {b.size}"
        )
    if np.any(s == 0) or not np.all(np.isfinite(s)) or not np.all(np.isfinite(b)):
        raise ValueError("scale must be finite and non-zero, bias finite")
    return s, b


def quantise_planes(coeffs, scale, bias) -> np.ndarray:
    """Quantise coefficients to bytes: ``round(v/scale + 255·bias)`` clamped to 0..255.

    Parameters
    ----------
    coeffs : array_like of shape (..., P)
        Coefficients in 0..255 units, plane on the last axis.
    scale, bias : array_like of shape (P,)
        From :func:`scale_bias`.

    Returns
    -------
    ndarray of shape (..., P), uint8

    Examples
    --------
    >>> quantise_planes([[0.4, 0.6, 300.0, -5.0]], [1, 1, 1, 1], [0, 0, 0, 0]).tolist()
    [[0, 1, 255, 0]]
    """
    array = np.asarray(coeffs)
    if array.ndim == 0:
        raise ValueError("coeffs must have the plane on its last axis")
    s, b = _check_scale_bias(scale, bias, array.shape[-1])
    work = np.float32 if array.dtype == np.float32 else np.float64
    q = np.asarray(array, dtype=work) / s.astype(work) + (255.0 * b).astype(work)
    np.nan_to_num(q, copy=False, nan=0.0)
    return np.clip(np.rint(q), 0, 255).astype(np.uint8)


def dequantise_planes(q, scale, bias) -> np.ndarray:
    """Decode plane bytes to coefficients in 0..255 units: ``(q − 255·bias)·scale``.

    Parameters
    ----------
    q : array_like of shape (..., P), uint8
        Plane bytes, plane on the last axis.
    scale, bias : array_like of shape (P,)

    Returns
    -------
    ndarray of shape (..., P), float32

    Examples
    --------
    >>> dequantise_planes(np.array([[0, 51, 255]], np.uint8), [2, 2, 2], [0.2, 0.2, 0.2]).tolist()
    [[-102.0, 0.0, 408.0]]
    """
    array = np.asarray(q)
    if array.ndim == 0:
        raise ValueError("q must have the plane on its last axis")
    s, b = _check_scale_bias(scale, bias, array.shape[-1])
    return (array.astype(np.float32) - (255.0 * b).astype(np.float32)) * s.astype(np.float32)


def quantise_basis(mean, vectors) -> tuple[np.ndarray, np.ndarray]:
    """Quantise a PCA mean and basis to relight's byte layout.

    The mean becomes ``round(clamp(mean, 0, 255))``; each vector ``e_p`` becomes
    ``round(127 + range_p·e_p)`` with ``range_p = 127/max|e_p|`` (bytes in 0..254).

    Parameters
    ----------
    mean : array_like of shape (ndim, 3)
        Mean per light or grid node and channel, 0..255 units.
    vectors : array_like of shape (P, ndim, 3)
        Basis vectors (usually unit norm over all ``3·ndim`` entries).

    Returns
    -------
    basis : ndarray of shape (P + 1, ndim, 3), uint8
        Slot 0 is the mean.
    range : ndarray of shape (P,), float64
        The multipliers JSON calls ``range`` (an all-zero vector gets 1).

    Examples
    --------
    >>> basis, rng = quantise_basis([[10.4, 300.0, -2.0]], [[[0.5, -0.25, 0.0]]])
    >>> basis.tolist(), rng.tolist()
    ([[[10, 255, 0]], [[254, 64, 127]]], [254.0])
    """
    m = np.asarray(mean, dtype=np.float64)
    v = np.asarray(vectors, dtype=np.float64)
    if m.ndim != 2 or m.shape[1] != 3:
        raise ValueError(f"mean must have shape (ndim, 3), got {m.shape}")
    if v.ndim != 3 or v.shape[1:] != m.shape:
        raise ValueError(f"vectors must have shape (P, {m.shape[0]}, 3), got {v.shape}")
    if not (np.all(np.isfinite(m)) and np.all(np.isfinite(v))):
        raise ValueError("mean and vectors must be finite")
    peak = np.abs(v).reshape(v.shape[0], -1).max(axis=1, initial=0.0)
    rng = np.where(peak > 0, 127.0 / np.where(peak > 0, peak, 1.0), 1.0)
    out = np.empty((v.shape[0] + 1, *m.shape), dtype=np.uint8)
    out[0] = np.clip(np.rint(m), 0, 255).astype(np.uint8)
    out[1:] = np.clip(np.rint(127.0 + rng[:, None, None] * v), 0, 255).astype(np.uint8)
    return out, rng


def dequantise_basis(basis, range) -> tuple[np.ndarray, np.ndarray]:  # noqa: A002 (relight's name)
    """Decode basis bytes: the mean as 0..255 floats, vectors as ``(byte − 127)/range_p``.

    Parameters
    ----------
    basis : array_like of shape (P + 1, ndim, 3), uint8
    range : array_like of shape (P,)

    Returns
    -------
    mean : ndarray of shape (ndim, 3), float64
    vectors : ndarray of shape (P, ndim, 3), float64

    Examples
    --------
    >>> mean, vec = dequantise_basis(np.array([[[10, 255, 0]], [[254, 64, 127]]], np.uint8), [254.0])
    >>> mean.tolist(), vec.round(4).tolist()
    ([[10.0, 255.0, 0.0]], [[[0.5, -0.248, 0.0]]])
    """
    b = np.asarray(basis)
    r = np.asarray(range, dtype=np.float64).ravel()
    if b.ndim != 3 or b.shape[2] != 3 or b.shape[0] < 1:
        raise ValueError(f"basis must have shape (P + 1, ndim, 3), got {b.shape}")
    if r.shape != (b.shape[0] - 1,):
        raise ValueError(f"range must have {b.shape[0] - 1} entries, got {r.size}")
    if np.any(r == 0) or not np.all(np.isfinite(r)):
        raise ValueError("range must be finite and non-zero")
    mean = b[0].astype(np.float64)
    vectors = (b[1:].astype(np.float64) - 127.0) / r[:, None, None]
    return mean, vectors
