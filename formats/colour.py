"""Colour conversions: relight's float YCoCg, and the sRGB transfer curve.

Examples
--------
>>> import numpy as np
>>> rgb = np.array([200.0, 120.0, 40.0])
>>> rgb_to_ycc(rgb).tolist()
[120.0, 160.0, 0.0]
>>> ycc_to_rgb(rgb_to_ycc(rgb)).tolist()
[200.0, 120.0, 40.0]
"""

from __future__ import annotations

import numpy as np

__all__ = ["rgb_to_ycc", "ycc_to_rgb", "srgb_encode", "srgb_decode"]


def _last_axis_three(array: np.ndarray, name: str) -> None:
    if array.ndim == 0 or array.shape[-1] != 3:
        raise ValueError(f"{name} must have 3 channels on its last axis, got shape {array.shape}")


def rgb_to_ycc(rgb) -> np.ndarray:
    """Convert RGB to relight's float YCoCg (the lifting of ``Color3::toYcc``).

    ``Co = R − B``, ``t = B + Co/2``, ``Cg = G − t``, ``Y = t + Cg/2``; no offset, so Co and
    Cg are signed. Exact inverse of :func:`ycc_to_rgb`.

    Parameters
    ----------
    rgb : array_like of shape (..., 3)

    Returns
    -------
    ndarray of shape (..., 3), float (float32 stays float32, anything else becomes float64)

    Examples
    --------
    >>> rgb_to_ycc([255.0, 255.0, 255.0]).tolist()
    [255.0, 0.0, 0.0]
    """
    array = np.asarray(rgb)
    if array.dtype != np.float32:
        array = array.astype(np.float64)
    _last_axis_three(array, "rgb")
    r, g, b = array[..., 0], array[..., 1], array[..., 2]
    co = r - b
    t = b + co / 2
    cg = g - t
    y = t + cg / 2
    return np.stack([y, co, cg], axis=-1)


def ycc_to_rgb(ycc) -> np.ndarray:
    """Convert relight's float YCoCg back to RGB (``t = Y − Cg/2``, ``G = Cg + t``, ``B = t − Co/2``, ``R = B + Co``).

    Parameters
    ----------
    ycc : array_like of shape (..., 3)
        (Y, Co, Cg).

    Returns
    -------
    ndarray of shape (..., 3), float

    Examples
    --------
    >>> ycc_to_rgb([100.0, 20.0, -10.0]).tolist()
    [115.0, 95.0, 95.0]
    """
    array = np.asarray(ycc)
    if array.dtype != np.float32:
        array = array.astype(np.float64)
    _last_axis_three(array, "ycc")
    y, co, cg = array[..., 0], array[..., 1], array[..., 2]
    t = y - cg / 2
    g = cg + t
    b = t - co / 2
    r = b + co
    return np.stack([r, g, b], axis=-1)


def srgb_encode(linear) -> np.ndarray:
    """Apply the IEC 61966-2-1 sRGB curve: linear 0..1 to encoded 0..1.

    Values are clipped to [0, 1] first.

    Parameters
    ----------
    linear : array_like

    Returns
    -------
    ndarray, float (float32 stays float32)

    Examples
    --------
    >>> srgb_encode([0.0, 0.0031308, 0.18, 1.0]).round(4).tolist()
    [0.0, 0.0404, 0.4614, 1.0]
    """
    array = np.asarray(linear)
    if array.dtype != np.float32:
        array = array.astype(np.float64)
    x = np.clip(array, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055).astype(x.dtype)


def srgb_decode(encoded) -> np.ndarray:
    """Invert the IEC 61966-2-1 sRGB curve: encoded 0..1 to linear 0..1.

    Values are clipped to [0, 1] first.

    Parameters
    ----------
    encoded : array_like

    Returns
    -------
    ndarray, float (float32 stays float32)

    Examples
    --------
    >>> srgb_decode([0.0, 0.04045, 0.5, 1.0]).round(4).tolist()
    [0.0, 0.0031, 0.214, 1.0]
    """
    array = np.asarray(encoded)
    if array.dtype != np.float32:
        array = array.astype(np.float64)
    x = np.clip(array, 0.0, 1.0)
    return np.where(x <= 0.04045, x / 12.92, np.power((x + 0.055) / 1.055, 2.4)).astype(x.dtype)
