"""CPU reference renderer: the image a bundle shows under a given light.

For every bundle type the light turns into a per-plane colour weight: PTM/HSH/SH term weights
(rgb, lrgb) or the PCA basis interpolated at the light (RBF kernel over the capture lights,
bilinear on the octahedral grid; mrgb, mycc). The image is then ``offset + Σ_p c_p·weight_p``
per pixel, with ``c_p`` the dequantised plane ``p``, followed by YCoCg→RGB for mycc and the
base-colour product for lrgb (reference ``relight-format.md`` §3). It works on row tiles so a big
bundle never needs more than its plane bytes plus the output image in memory.

Conventions follow relight's C++ renderer (``Rti::render``): values in 0..255, the LRGB base
colour read raw (its scale/bias ignored), the RBF Gaussian kernel with σ from ``info.json`` by
default (``rbf_kernel="adaptive"`` gives OpenLIME's). The output is not clamped or rounded;
:func:`to_uint8` does that, truncating like relight on request.

Examples
--------
>>> import numpy as np
>>> from encode.bundle import Bundle, BundleInfo
>>> info = BundleInfo(type="ptm", colorspace="rgb", width=1, height=1, nplanes=9,
...                   scale=np.ones(9), bias=np.zeros(9), lights=np.zeros((0, 3)))
>>> planes = np.array([[[100, 100, 100, 50, 0, 0, 0, 0, 0]]], np.uint8)  # R = 100 + 50·lx
>>> render(Bundle(info, planes), [0.6, 0.0, 0.8]).tolist()
[[[130.0, 100.0, 100.0]]]
"""

from __future__ import annotations

import numpy as np

from encode.bundle import PCA_TYPES, Bundle, BundleInfo
from formats.colour import ycc_to_rgb
from encode.errors import BundleError
from encode.quantise import dequantise_basis
from encode.weights import (
    adaptive_rbf_weights,
    bilinear_weights,
    hsh_weights,
    ptm_weights,
    rbf_weights,
    sh_weights,
)

__all__ = ["render", "plane_weights", "to_uint8", "normalise_light", "RBF_KERNELS"]

#: The RBF interpolation kernels: relight's (C++ and relight.js) and OpenLIME's.
RBF_KERNELS = ("sigma", "adaptive")

#: Number of plane values (rows × width × planes) a tile holds at most: a tile's float planes
#: stay in the processor's cache (1 MiB; 4× more made a 1024×768 render half as fast again).
TILE_VALUES = 1 << 18

_TERM_WEIGHTS = {"ptm": ptm_weights, "hsh": hsh_weights, "sh": sh_weights}


def normalise_light(light) -> np.ndarray:
    """Return ``light`` as a unit float64 vector of shape (3,).

    Any finite vector longer than 1e-9 is a direction, however long: it is scaled by its
    largest component before its length is taken, so ``1e308`` components do not overflow.

    Raises
    ------
    ValueError
        Not 3 finite numbers, or the zero vector (length below 1e-9).

    Examples
    --------
    >>> normalise_light([0.5, 0.3, 0.8]).round(4).tolist()
    [0.5051, 0.303, 0.8081]
    >>> normalise_light([1e308, 0.0, 1e308]).round(4).tolist()
    [0.7071, 0.0, 0.7071]
    """
    try:
        vector = np.asarray(light, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"light must be 3 finite numbers, got {light!r}") from None
    if vector.shape != (3,) or not np.all(np.isfinite(vector)):
        raise ValueError(f"light must be 3 finite numbers, got {light!r}")
    largest = float(np.max(np.abs(vector)))
    if largest == 0 or largest * np.linalg.norm(vector / largest) < 1e-9:
        raise ValueError(f"light must not be the zero vector, got {light!r}")
    vector = vector / largest
    return vector / np.linalg.norm(vector)


def _pca_weights(info: BundleInfo, light: np.ndarray, rbf_kernel: str) -> np.ndarray:
    """Return the interpolation weights (ndim,) over the basis samples at ``light``."""
    if info.type == "bilinear":
        return bilinear_weights(light, info.resolution)[0]
    if rbf_kernel == "adaptive":
        return adaptive_rbf_weights(light, info.lights)[0]
    if info.sigma is None:
        raise BundleError("rbf bundle has no 'sigma': render it with rbf_kernel='adaptive'")
    return rbf_weights(light, info.lights, info.sigma)[0]


def plane_weights(info: BundleInfo, light, *, rbf_kernel: str = "sigma") -> tuple[np.ndarray, np.ndarray]:
    """Return the per-plane colour weights and the offset of ``info`` at ``light``.

    The rendered pixel, before the colour step, is ``offset + Σ_p c_p·matrix[p]`` with ``c_p``
    the dequantised coefficient of plane p (0..255 units): RGB for rgb/mrgb, (Y, Co, Cg) for
    mycc, the luminance L (in every channel) for lrgb.

    Parameters
    ----------
    info : BundleInfo
    light : array_like of shape (3,)
        Light direction; normalised here.
    rbf_kernel : {"sigma", "adaptive"}
        RBF interpolation: relight's Gaussian with the bundle's σ, or OpenLIME's adaptive one.

    Returns
    -------
    matrix : ndarray of shape (nplanes, 3), float64
    offset : ndarray of shape (3,), float64

    Examples
    --------
    >>> from encode.bundle import BundleInfo
    >>> info = BundleInfo(type="ptm", colorspace="lrgb", width=1, height=1, nplanes=6,
    ...                   scale=np.ones(6), bias=np.zeros(6), lights=np.zeros((0, 3)))
    >>> matrix, offset = plane_weights(info, [0.6, 0.0, 0.8])
    >>> matrix[:, 0].round(2).tolist(), offset.tolist()
    ([0.0, 0.0, 0.0, 1.0, 0.6, 0.0], [0.0, 0.0, 0.0])
    """
    if rbf_kernel not in RBF_KERNELS:
        raise ValueError(f"rbf_kernel must be one of {RBF_KERNELS}, got {rbf_kernel!r}")
    ell = normalise_light(light)
    nplanes = info.nplanes
    matrix = np.zeros((nplanes, 3))
    offset = np.zeros(3)
    if info.type in _TERM_WEIGHTS:
        weigh = _TERM_WEIGHTS[info.type]
        if info.colorspace == "lrgb":
            w = weigh(ell, nplanes - 3)[0]
            matrix[3:, :] = w[:, None]
        else:
            w = weigh(ell, nplanes // 3)[0]
            for k in range(3):
                matrix[k::3, k] = w
        return matrix, offset
    if info.type not in PCA_TYPES:
        raise BundleError(f"cannot render bundle type {info.type!r}")
    mean, vectors = dequantise_basis(info.basis, info.range)
    w = _pca_weights(info, ell, rbf_kernel)
    offset = w @ mean
    slots = np.einsum("d,pdk->pk", w, vectors)
    if info.colorspace == "mycc":
        nc = info.yccplanes[1]
        for p in range(nplanes):
            k = p % 3 if p < 3 * nc else 0
            matrix[p, k] = slots[p, k]
    else:
        matrix[:] = slots
    return matrix, offset


def _region(info: BundleInfo, region) -> tuple[slice, slice]:
    if region is None:
        return slice(0, info.height), slice(0, info.width)
    try:
        rows, cols = region
        rows = slice(*rows.indices(info.height))
        cols = slice(*cols.indices(info.width))
    except (TypeError, ValueError, AttributeError):
        raise ValueError(f"region must be a pair of slices (rows, cols), got {region!r}") from None
    if rows.step != 1 or cols.step != 1 or rows.stop <= rows.start or cols.stop <= cols.start:
        raise ValueError(f"region must select a non-empty block with step 1, got {region!r}")
    return rows, cols


def render(
    bundle: Bundle,
    light,
    *,
    rbf_kernel: str = "sigma",
    dtype=np.float32,
    region=None,
    progress=None,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """Render ``bundle`` under ``light``.

    Parameters
    ----------
    bundle : Bundle
    light : array_like of shape (3,)
        Light direction in the dome frame; normalised here.
    rbf_kernel : {"sigma", "adaptive"}, optional
        RBF interpolation (ignored by other types): relight's Gaussian with the bundle's σ and
        cut-off, or OpenLIME's adaptive kernel.
    dtype : numpy float dtype, optional
        Working and output precision.
    region : (slice, slice), optional
        Render only these rows and columns.
    progress : callable(done, total), optional
        Called after each row tile.
    out : ndarray, optional
        A C-contiguous array of the result's shape and ``dtype`` to render into (one buffer
        for many renders: a fresh image-sized array per render costs its page faults again).

    Returns
    -------
    ndarray of shape (H, W, 3)
        RGB in 0..255 display units, neither clamped nor rounded (``out`` when given).

    Examples
    --------
    >>> from encode.bundle import BundleInfo
    >>> info = BundleInfo(type="bilinear", colorspace="mrgb", width=2, height=1, nplanes=3,
    ...     scale=np.ones(3), bias=np.zeros(3), lights=np.zeros((0, 3)), resolution=2,
    ...     range=np.ones(3), basis=np.full((4, 4, 3), 127, np.uint8))
    >>> info.basis[0] = 80                       # mean 80 everywhere, zero basis vectors
    >>> render(Bundle(info, np.zeros((1, 2, 3), np.uint8)), [0, 0, 1]).tolist()
    [[[80.0, 80.0, 80.0], [80.0, 80.0, 80.0]]]
    """
    info = bundle.info
    matrix, offset = plane_weights(info, light, rbf_kernel=rbf_kernel)
    nplanes = info.nplanes
    scale = np.asarray(info.scale, dtype=np.float64)
    bias = np.asarray(info.bias, dtype=np.float64)
    if info.colorspace == "lrgb":
        scale = scale.copy()
        bias = bias.copy()
        scale[:3], bias[:3] = 1.0, 0.0  # relight reads the base colour raw
    # Fold the dequantisation into the weights: c_p·m_p = q_p·(s_p m_p) − 255 b_p s_p m_p.
    folded = (scale[:, None] * matrix).astype(dtype)
    shift = (offset - (255.0 * bias * scale) @ matrix).astype(dtype)
    rows, cols = _region(info, region)
    height, width = rows.stop - rows.start, cols.stop - cols.start
    if out is None:
        out = np.empty((height, width, 3), dtype=dtype)
    elif out.shape != (height, width, 3) or out.dtype != np.dtype(dtype) or not out.flags.c_contiguous:
        raise ValueError(f"out must be a C-contiguous {np.dtype(dtype)} array of shape "
                         f"{(height, width, 3)}, got {out.dtype} {out.shape}")
    # the offset as a whole row: numpy adds a (W, 3) row in one contiguous loop, but a (3,)
    # vector in a loop of 3 per pixel, which took as long as the matrix product itself
    shift = np.ascontiguousarray(np.broadcast_to(shift, (width, 3)))
    step = max(1, TILE_VALUES // max(1, width * nplanes))
    total = (height + step - 1) // step
    for index, top in enumerate(range(0, height, step)):
        bottom = min(height, top + step)
        q = bundle.planes[rows.start + top : rows.start + bottom, cols, :nplanes].astype(dtype)
        tile = out[top:bottom]
        np.matmul(q.reshape(-1, nplanes), folded, out=tile.reshape(-1, 3))  # one product per tile
        tile += shift
        if info.colorspace == "mycc":
            tile[:] = ycc_to_rgb(tile)
        elif info.colorspace == "lrgb":
            tile *= q[..., :3] * dtype(1 / 255)
        if progress is not None:
            progress(index + 1, total)
    return out


def to_uint8(image, *, truncate: bool = False) -> np.ndarray:
    """Clamp a rendered image to 0..255 and convert it to bytes.

    Parameters
    ----------
    image : array_like
        Values in 0..255 units.
    truncate : bool, optional
        Truncate instead of rounding, as relight's C++ renderer does.

    Returns
    -------
    ndarray, uint8

    Examples
    --------
    >>> to_uint8([-3.0, 10.6, 300.0]).tolist(), to_uint8([10.6], truncate=True).tolist()
    ([0, 11, 255], [10])
    """
    array = np.asarray(image)
    if array.dtype != np.float32:
        array = array.astype(np.float64)
    array = np.clip(np.nan_to_num(array, nan=0.0), 0.0, 255.0)
    return (np.floor(array) if truncate else np.rint(array)).astype(np.uint8)
