"""Per-pixel coefficient fits: projectors from N light samples to a bundle's coefficient planes.

A projector maps pixels, uint8 or float of shape (npix, N, 3) (N lights, RGB 0..255), to
coefficients of shape (npix, nplanes) in relight's 0..255 units, ready for quantisation; its
``planar`` method takes the stack's band layout (N, 3, npix) instead and gives the same result.

- PTM (rgb) and HSH: least squares of each channel on the light terms, ``c = pinv(A)·b``, with
  plane ``3·term + channel`` (relight-format §1.4, §2.7).
- LPTM (lrgb): planes 0–2 the pixel's base colour (a mean weighted toward 45° elevation), then
  the polynomial fit of the luminance relative to that colour.
- PCA types (rbf, bilinear, rgb or ycc): a linear map ``pre`` from the 3N samples to the
  D-dimensional response the basis lives in (identity for RBF, the Tikhonov resampling for
  BILINEAR, YCoCg per light for YCC), then least-squares coefficients against the dequantised
  basis. Everything is linear, so the whole projection is one matrix (3N × nplanes).

Examples
--------
>>> import numpy as np
>>> from encode.weights import ptm_weights
>>> lights = np.array([[0, 0, 1], [0.6, 0, 0.8], [0, 0.6, 0.8], [-0.6, 0, 0.8], [0, -0.6, 0.8],
...                    [0.4, 0.4, 0.82]])
>>> coeffs = np.array([100.0, 30.0, -20.0, 5.0, 2.0, -4.0])      # one pixel, grey, 6 terms
>>> pixels = np.repeat((ptm_weights(lights, 6) @ coeffs)[None, :, None], 3, axis=2)
>>> projector = polynomial_projector(ptm_weights(lights, 6))
>>> projector(pixels)[0, ::3].round(3).tolist()
[100.0, 30.0, -20.0, 5.0, 2.0, -4.0]
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import cv2
import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits

from formats.colour import rgb_to_ycc
from encode.weights import ptm_weights

__all__ = [
    "LinearProjector",
    "LptmProjector",
    "as_float_pixels",
    "ridge_inverse",
    "polynomial_projector",
    "lptm_base_weights",
    "lptm_projector",
    "response_operator",
    "pca_projector",
    "quantised_band",
    "one_blas_thread",
]

#: Pixels per matrix product in :func:`quantised_band`: the float32 block (3N × chunk, 1.2 MB for
#: 48 lights) stays in the L2 cache between its conversion and its product.
PROJECT_CHUNK = 2048


def as_float_pixels(pixels) -> np.ndarray:
    """Return pixels (npix, N, 3) as a C-contiguous float32 array (one copy from any layout)."""
    array = np.asarray(pixels)
    if array.ndim != 3 or array.shape[2] != 3:
        raise ValueError(f"pixels must have shape (npix, N, 3), got {array.shape}")
    if array.dtype == np.float32 and array.flags.c_contiguous:
        return array
    out = np.empty(array.shape, np.float32)
    out[...] = array
    return out


@dataclass(frozen=True)
class LinearProjector:
    """Coefficients ``x @ matrix + offset`` of the flattened samples ``x`` (3N values per pixel)."""

    matrix: np.ndarray  # (3N, P) float32
    offset: np.ndarray  # (P,) float32

    @property
    def nplanes(self) -> int:
        """Get the number of coefficient planes."""
        return self.matrix.shape[1]

    def __call__(self, pixels) -> np.ndarray:
        x = as_float_pixels(pixels)
        out = x.reshape(x.shape[0], -1) @ self.matrix
        out += self.offset
        return out

    def planar(self, band) -> np.ndarray:
        """Project a band laid out (N, 3, npix): one column of 3N samples per pixel.

        The bytes are transposed to pixel-major first (OpenCV's transpose is a fast blocked
        copy), because BLAS multiplies a C-ordered (npix, 3N) matrix about three times faster
        than the transposed view.
        """
        x = np.ascontiguousarray(band).reshape(-1, band.shape[-1])
        rows = cv2.transpose(x) if x.dtype == np.uint8 else np.ascontiguousarray(x.T)
        out = rows.astype(np.float32) @ self.matrix
        out += self.offset
        return out


def ridge_inverse(weights, ridge: float = 0.0) -> np.ndarray:
    """Return the (T × N) least-squares solver of the terms ``weights`` (N × T), optionally ridged.

    With ``ridge`` = λ > 0 it is ``(AᵀA + λ·s·D)⁻¹Aᵀ``: ``s`` is the mean diagonal of ``AᵀA`` (so
    λ does not depend on the number of lights) and ``D`` leaves the constant term 0 unpenalised.
    λ = 0 is relight's plain least squares.

    Raises
    ------
    ValueError
        If there are fewer lights than terms, or the terms are degenerate at these lights.

    Examples
    --------
    >>> import numpy as np
    >>> a = np.array([[1.0, -1.0], [1.0, 0.0], [1.0, 1.0]])
    >>> (ridge_inverse(a) @ [1.0, 2.0, 3.0]).round(6).tolist()
    [2.0, 1.0]
    >>> (ridge_inverse(a, 1.0) @ [1.0, 2.0, 3.0]).round(6).tolist()
    [2.0, 0.444444]
    """
    a = np.asarray(weights, dtype=np.float64)
    n, t = a.shape
    if n < t or np.linalg.matrix_rank(a) < t:
        raise ValueError(f"{t} terms cannot be fitted from these {n} lights (rank-deficient design)")
    if not np.isfinite(ridge) or ridge < 0:
        raise ValueError(f"ridge must be a number >= 0, got {ridge!r}")
    if ridge == 0:
        return np.linalg.pinv(a)
    gram = a.T @ a
    penalty = np.full(t, ridge * np.trace(gram) / t)
    penalty[0] = 0.0
    return np.linalg.solve(gram + np.diag(penalty), a.T)


def polynomial_projector(weights, *, ridge: float = 0.0) -> LinearProjector:
    """Return the RGB least-squares projector for light terms ``weights`` (N × T): 3T planes.

    ``ridge`` as :func:`ridge_inverse`.
    """
    a = np.asarray(weights, dtype=np.float64)
    n, t = a.shape
    inverse = ridge_inverse(a, ridge)  # (T, N)
    matrix = np.einsum("ti,kl->iktl", inverse, np.eye(3)).reshape(3 * n, 3 * t)
    return LinearProjector(matrix.astype(np.float32), np.zeros(3 * t, np.float32))


def lptm_base_weights(lights) -> np.ndarray:
    """Return relight's LPTM base-colour weights ``0.25 − (asin(lz)/(π/2) − 0.5)²``, summing to 1.

    The weight is zero at the zenith and the horizon and largest at 45° elevation; if every
    weight is zero the plain mean is used.

    Examples
    --------
    >>> lptm_base_weights([[0, 0, 1], [0.7071, 0, 0.7071]]).round(3).tolist()
    [0.0, 1.0]
    """
    lz = np.clip(np.asarray(lights, dtype=np.float64)[:, 2], -1.0, 1.0)
    w = np.maximum(0.25 - (np.arcsin(lz) / (np.pi / 2) - 0.5) ** 2, 0.0)
    if w.sum() <= 0:
        w = np.ones_like(w)
    return w / w.sum()


@dataclass(frozen=True)
class LptmProjector:
    """LPTM: base colour (3 planes, raw) then the luminance polynomial (``nterms`` planes)."""

    base_weights: np.ndarray  # (N,)
    inverse: np.ndarray  # (T, N) pseudo-inverse of the polynomial terms

    @property
    def nplanes(self) -> int:
        """Get the number of coefficient planes."""
        return 3 + self.inverse.shape[0]

    def __call__(self, pixels) -> np.ndarray:
        x = as_float_pixels(pixels)
        base = np.einsum("i,sik->sk", self.base_weights.astype(np.float32), x)
        total = base.sum(axis=1)
        gain = np.divide(255.0, total, out=np.zeros_like(total), where=total > 1e-3)
        luminance = x.sum(axis=2) * gain[:, None]
        return np.concatenate([base, luminance @ self.inverse.T.astype(np.float32)], axis=1)

    def planar(self, band) -> np.ndarray:
        """Project a band laid out (N, 3, npix)."""
        x = np.asarray(band).astype(np.float32)
        base = np.tensordot(self.base_weights.astype(np.float32), x, axes=1)  # (3, npix)
        total = base.sum(axis=0)
        gain = np.divide(255.0, total, out=np.zeros_like(total), where=total > 1e-3)
        luminance = x.sum(axis=1) * gain  # (N, npix)
        return np.concatenate([base, self.inverse.astype(np.float32) @ luminance], axis=0).T


def lptm_projector(lights, nterms: int, *, ridge: float = 0.0) -> LptmProjector:
    """Return the LPTM projector (``nterms`` 3 or 6: 6 or 9 planes); ``ridge`` as :func:`ridge_inverse`.

    Examples
    --------
    >>> import numpy as np
    >>> lights = np.array([[0, 0, 1], [0.6, 0, 0.8], [0, 0.6, 0.8], [-0.6, 0, 0.8]])
    >>> pixels = np.full((1, 4, 3), [200.0, 100.0, 50.0])
    >>> (lptm_projector(lights, 3)(pixels).round(2) + 0.0).tolist()
    [[200.0, 100.0, 50.0, 255.0, 0.0, 0.0]]
    """
    return LptmProjector(lptm_base_weights(lights), ridge_inverse(ptm_weights(lights, nterms), ridge))


def response_operator(nlights: int, *, resample=None, ycc: bool = False) -> np.ndarray:
    """Return the matrix (3N × 3G) from flattened light samples to the basis' response space.

    Parameters
    ----------
    nlights : int
        N.
    resample : array_like of shape (G, N), optional
        A BILINEAR resampling matrix; identity (G = N) when omitted.
    ycc : bool, optional
        Convert each sample to relight's YCoCg first.

    Examples
    --------
    >>> response_operator(1, ycc=True).round(2).tolist()
    [[0.25, 1.0, -0.5], [0.5, 0.0, 1.0], [0.25, -1.0, -0.5]]
    """
    m = np.eye(nlights) if resample is None else np.asarray(resample, dtype=np.float64)
    colour = rgb_to_ycc(np.eye(3)) if ycc else np.eye(3)
    return np.kron(m.T, colour)


def pca_projector(pre, mean, vectors) -> LinearProjector:
    """Return the projector ``x ↦ pinv(E)·(pre(x) − mean)`` for a (dequantised) PCA basis.

    Parameters
    ----------
    pre : array_like of shape (3N, D)
        From :func:`response_operator`.
    mean : array_like of shape (ndim, 3), D = 3·ndim
    vectors : array_like of shape (P, ndim, 3)

    Examples
    --------
    >>> import numpy as np
    >>> p = pca_projector(np.eye(3), [[10.0, 10.0, 10.0]], [[[1.0, 0.0, 0.0]]])
    >>> p(np.array([[[30.0, 10.0, 10.0]]])).tolist()
    [[20.0]]
    """
    e = np.asarray(vectors, dtype=np.float64)
    e = e.reshape(e.shape[0], -1)
    inverse = np.linalg.pinv(e)  # (D, P)
    pre = np.asarray(pre, dtype=np.float64)
    matrix = pre @ inverse
    offset = -(np.asarray(mean, dtype=np.float64).reshape(-1) @ inverse)
    return LinearProjector(matrix.astype(np.float32), offset.astype(np.float32))


def quantised_band(projector, band, scale, bias) -> np.ndarray:
    """Project a stack band (N, 3, npix) and quantise it: uint8 (npix, P), ``round(c/scale + 255·bias)``.

    For a linear projector the quantisation is folded into its matrix and the band is taken as
    it lies, a C-ordered (3N, npix) matrix: blocks of :data:`PROJECT_CHUNK` pixels are converted
    to float32 and multiplied as ``(P × 3N)·(3N × chunk)`` (one cache-resident sgemm each), then
    offset, clamped and truncated to uint8; the (P, npix) result is transposed once at the end.

    Examples
    --------
    >>> import numpy as np
    >>> p = LinearProjector(np.eye(3, dtype=np.float32), np.zeros(3, np.float32))
    >>> band = np.array([[[10], [20], [30]]], np.uint8)          # N = 1 light, one pixel
    >>> quantised_band(p, band, np.array([2.0, 1.0, 1.0]), np.array([0.0, 0.0, 0.9])).tolist()
    [[5, 20, 255]]
    """
    scale = np.asarray(scale, dtype=np.float64)
    shift = 255.0 * np.asarray(bias, dtype=np.float64) + 0.5  # + 0.5 then truncation rounds
    if isinstance(projector, LinearProjector):
        matrix = np.ascontiguousarray((projector.matrix / scale).T, dtype=np.float32)  # (P, 3N)
        offset = (projector.offset / scale + shift).astype(np.float32)[:, None]
        band = np.asarray(band)
        samples = band.reshape(band.shape[0] * band.shape[1], band.shape[2])  # (3N, npix), no copy
        return _fused_band(matrix, offset, samples)
    q = projector.planar(band)
    q /= scale.astype(np.float32)
    q += shift.astype(np.float32)
    np.clip(q, 0.0, 255.0, out=q)
    return q.astype(np.uint8)


def _fused_band(matrix: np.ndarray, offset: np.ndarray, samples: np.ndarray) -> np.ndarray:
    """Return uint8 (npix, P) ``clip(matrix · samples + offset)`` for samples (3N, npix), chunk by chunk."""
    nplanes, npix = matrix.shape[0], samples.shape[1]
    step = max(1, min(PROJECT_CHUNK, npix))
    block = np.empty((samples.shape[0], step), np.float32)
    result = np.empty((nplanes, step), np.float32)
    q = np.empty((nplanes, npix), np.uint8)
    for c0 in range(0, npix, step):
        c1 = min(npix, c0 + step)
        x, y = block[:, : c1 - c0], result[:, : c1 - c0]
        np.copyto(x, samples[:, c0:c1])
        np.matmul(matrix, x, out=y)
        y += offset
        np.clip(y, 0.0, 255.0, out=y)
        q[:, c0:c1] = y  # truncation
    return cv2.transpose(q) if npix else q.T.copy()


_BLAS_LOCK = threading.Lock()


def one_blas_thread() -> None:
    """Hold BLAS to one thread, for the rest of the process.

    The encoder decodes and projects on its own worker threads; OpenBLAS threading inside each
    small product only adds wake-ups and lock contention (about 2–3× the CPU time on two cores).

    The setting is made once and never restored. Changing OpenBLAS's thread count while another
    thread of the process is inside a BLAS call is not safe: two encodes in threads of one
    process (a batch run), each limiting BLAS for its fit and projection and restoring it after,
    wrote other plane bytes than the same encode alone (RealRTI item 7, rbf: scale and bias off
    in the 7th digit); with the thread count set once they are identical. A BLAS library loaded
    later (scipy's, on first use) is set when the next encode starts.

    Examples
    --------
    >>> import numpy as np
    >>> one_blas_thread()
    >>> float((np.ones((2, 3)) @ np.ones(3)).sum())
    6.0
    """
    with _BLAS_LOCK:
        if any(pool["num_threads"] != 1 for pool in threadpool_info() if pool["user_api"] == "blas"):
            threadpool_limits(limits=1, user_api="blas")
