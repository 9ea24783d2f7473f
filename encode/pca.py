"""Principal components of per-pixel light responses (the RBF, BILINEAR and YCC bases).

A sample of pixels, each a vector of D = 3·ndim values (ndim lights or grid nodes, RGB or YCoCg
interleaved ``d0.c0, d0.c1, d0.c2, d1.c0, ...``), gives an orthonormal basis of ``nplanes``
vectors. Unlike relight, the components are taken about the mean the viewer will actually use
(the sample mean rounded and clamped to the 0..255 byte it is stored as), so what the clamp
loses for a negative chroma mean is picked up by the first components instead of being lost; and
coefficients are projected against the dequantised basis with a least-squares solve rather than a
plain dot product (:func:`projection_matrix`).

Examples
--------
>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> x = rng.normal(size=(500, 1)) * [[3.0, 4.0]] + [100.0, 50.0]
>>> mean, vectors, variances = principal_components(x, 1)
>>> np.abs(vectors).round(2).tolist(), mean.round().tolist()
([[0.6, 0.8]], [100.0, 50.0])
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "stored_mean",
    "principal_components",
    "ycc_slots",
    "mrgb_basis",
    "mycc_basis",
    "projection_matrix",
]


def stored_mean(mean) -> np.ndarray:
    """Return the mean as the viewer reads it back: rounded and clamped to 0..255.

    Examples
    --------
    >>> stored_mean([-3.2, 10.4, 300.0]).tolist()
    [0.0, 10.0, 255.0]
    """
    return np.round(np.clip(np.asarray(mean, dtype=np.float64), 0.0, 255.0))


def principal_components(samples, nplanes: int, *, center=None, chunk: int = 32768):
    """Return the ``nplanes`` leading principal directions of ``samples`` about ``center``.

    Parameters
    ----------
    samples : array_like of shape (S, D)
        One row per pixel.
    nplanes : int
        Number of components, ``1 <= nplanes <= D``.
    center : array_like of shape (D,), optional
        The point the components are taken about (default: the sample mean). The second moment
        about it is accumulated in float64 over float32 blocks of ``chunk`` rows.
    chunk : int, optional
        Rows converted at once.

    Returns
    -------
    center : ndarray of shape (D,)
    vectors : ndarray of shape (nplanes, D), float64
        Orthonormal rows, in decreasing order of variance; each row's largest entry is positive.
    variances : ndarray of shape (nplanes,)
        Mean squared coefficient of each component over the sample.
    """
    x = np.asarray(samples)
    if x.ndim != 2 or x.shape[0] < 1:
        raise ValueError(f"samples must have shape (S, D) with S >= 1, got {x.shape}")
    n, dim = x.shape
    if not 1 <= nplanes <= dim:
        raise ValueError(f"nplanes must be in [1, {dim}], got {nplanes}")
    if center is None:
        total = np.zeros(dim)
        for r0 in range(0, n, chunk):
            total += x[r0 : r0 + chunk].sum(axis=0, dtype=np.float64)
        center = total / n
    center = np.asarray(center, dtype=np.float64)
    moment = np.zeros((dim, dim))
    shift = center.astype(np.float32)
    for r0 in range(0, n, chunk):
        block = x[r0 : r0 + chunk].astype(np.float32) - shift  # float32 products, float64 total
        moment += block.T @ block
    values, vectors = np.linalg.eigh(moment / n)
    order = np.argsort(values)[::-1][:nplanes]
    vectors = vectors[:, order].T.copy()
    peaks = np.argmax(np.abs(vectors), axis=1)
    vectors *= np.sign(vectors[np.arange(nplanes), peaks])[:, None]
    return center, vectors, np.maximum(values[order], 0.0)


def ycc_slots(ny: int, nc: int) -> list[tuple[int, int]]:
    """Return, for each plane slot of a mycc bundle, ``(channel, index)``: 0 Y, 1 Co, 2 Cg.

    Slots 3i, 3i+1, 3i+2 hold (Y_i, Co_i, Cg_i) for i < nc; the remaining luma components
    Y_nc ... Y_{ny-1} follow (relight-format §1.4).

    Examples
    --------
    >>> ycc_slots(4, 1)
    [(0, 0), (1, 0), (2, 0), (0, 1), (0, 2), (0, 3)]
    """
    if nc < 1 or ny < nc:
        raise ValueError(f"a ycc layout needs 1 <= nc <= ny, got ny={ny}, nc={nc}")
    slots = []
    for i in range(nc):
        slots += [(0, i), (1, i), (2, i)]
    return slots + [(0, i) for i in range(nc, ny)]


def mrgb_basis(samples, nplanes: int):
    """Return the MRGB basis of resampled pixels: one PCA over all channels.

    Parameters
    ----------
    samples : array_like of shape (S, ndim, 3)
        Per-pixel responses (light samples for RBF, grid nodes for BILINEAR), RGB 0..255.
    nplanes : int
        Number of components.

    Returns
    -------
    mean : ndarray of shape (ndim, 3)
        The stored mean (rounded, clamped).
    vectors : ndarray of shape (nplanes, ndim, 3)
        Unit-norm components.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(1).uniform(0, 255, size=(200, 4, 3))
    >>> mean, vectors = mrgb_basis(x, 2)
    >>> mean.shape, vectors.shape, round(float((vectors[0] ** 2).sum()), 6)
    ((4, 3), (2, 4, 3), 1.0)
    """
    x = np.asarray(samples)
    s, ndim, _ = x.shape
    flat = x.reshape(s, ndim * 3)
    mean = stored_mean(flat.mean(axis=0, dtype=np.float64))
    _, vectors, _ = principal_components(flat, nplanes, center=mean)
    return mean.reshape(ndim, 3), vectors.reshape(nplanes, ndim, 3)


def mycc_basis(samples, ny: int, nc: int):
    """Return the MYCC basis: three PCAs over the Y, Co and Cg responses, in slot order.

    Parameters
    ----------
    samples : array_like of shape (S, ndim, 3)
        Per-pixel responses in relight's float YCoCg (Co, Cg signed).
    ny, nc : int
        Luma and chroma components (``nc`` for each of Co and Cg), ``1 <= nc <= ny``.

    Returns
    -------
    mean : ndarray of shape (ndim, 3)
        Stored mean; a negative chroma mean clamps to 0 and the first chroma components take up
        the difference.
    vectors : ndarray of shape (ny + 2·nc, ndim, 3)
        Each slot's vector is non-zero only in its own channel.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(2).normal(size=(300, 5, 3)) * 20 + [100.0, -30.0, 10.0]
    >>> mean, vectors = mycc_basis(x, 1, 1)
    >>> float(mean[0, 1]), vectors.shape, bool(np.all(vectors[1][:, [0, 2]] == 0))
    (0.0, (3, 5, 3), True)
    """
    x = np.asarray(samples)
    s, ndim, _ = x.shape
    slots = ycc_slots(ny, nc)
    mean = stored_mean(x.mean(axis=0, dtype=np.float64))
    per_channel = []
    for channel, count in enumerate((ny, nc, nc)):
        column = np.ascontiguousarray(x[:, :, channel])
        _, vectors, _ = principal_components(column, min(count, ndim), center=mean[:, channel])
        per_channel.append(vectors)
    out = np.zeros((len(slots), ndim, 3))
    for slot, (channel, index) in enumerate(slots):
        if index < per_channel[channel].shape[0]:
            out[slot, :, channel] = per_channel[channel][index]
    return mean, out


def projection_matrix(mean, vectors):
    """Return ``(matrix, offset)`` so that ``x @ matrix + offset`` are the least-squares coefficients.

    The coefficients minimise ``|x − mean − Σ c_p·vectors_p|²``; with the dequantised basis (not
    exactly orthonormal) this is what the viewer's reconstruction needs.

    Parameters
    ----------
    mean : array_like of shape (D,) or (ndim, 3)
    vectors : array_like of shape (P, D) or (P, ndim, 3)

    Returns
    -------
    matrix : ndarray of shape (D, P), float64
    offset : ndarray of shape (P,), float64

    Examples
    --------
    >>> import numpy as np
    >>> matrix, offset = projection_matrix([1.0, 1.0], [[2.0, 0.0]])
    >>> (np.array([5.0, 9.0]) @ matrix + offset).tolist()
    [2.0]
    """
    e = np.asarray(vectors, dtype=np.float64)
    e = e.reshape(e.shape[0], -1)
    m = np.asarray(mean, dtype=np.float64).reshape(-1)
    matrix = np.linalg.pinv(e)
    return matrix, -(m @ matrix)
