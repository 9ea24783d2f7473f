"""Sensor helpers: lens blur, exposure with saturation and a tone curve, read and shot noise,
quantisation to 8 or 16 bits, a JPEG round trip.

A camera's path, in order: :func:`lens_blur` (the optics, on linear radiance), :func:`expose`
(exposure, clipping at full well, the tone curve), :func:`add_noise`, :func:`quantize` or
:func:`jpeg_roundtrip`.

Examples
--------
>>> import numpy as np
>>> jpeg_roundtrip(np.full((16, 16), 0.5), quality=95).round(2).max()
np.float32(0.5)
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage

__all__ = ["lens_blur", "expose", "TONE_CURVES", "add_noise", "quantize", "jpeg_roundtrip"]

#: The tone curves :func:`expose` applies after clipping: a linear sensor (a developed RAW),
#: the sRGB curve (a camera JPEG), a plain 1/2.2 power, and an S-shaped "film" curve.
TONE_CURVES = ("linear", "srgb", "gamma", "film")


def lens_blur(image, sigma_px: float) -> np.ndarray:
    """Return ``image`` blurred by a Gaussian point-spread function of ``sigma_px`` pixels.

    Apply it to linear radiance, before :func:`expose`: a lens blurs light, not pixel values.

    Examples
    --------
    >>> spot = np.zeros((21, 21), np.float32)
    >>> spot[10, 10] = 1.0
    >>> blurred = lens_blur(spot, 1.5)
    >>> round(float(blurred.sum()), 4), bool(blurred[10, 10] < 0.1)
    (1.0, True)
    """
    if not (np.isfinite(sigma_px) and sigma_px >= 0):
        raise ValueError(f"sigma_px must be a finite number >= 0, not {sigma_px}")
    image = np.asarray(image, np.float32)
    if sigma_px == 0:
        return image.copy()
    sigma = (sigma_px, sigma_px) + (0,) * (image.ndim - 2)
    return ndimage.gaussian_filter(image, sigma, mode="nearest").astype(np.float32)


def expose(image, *, exposure: float = 1.0, full_well: float = 1.0, curve: str = "linear") -> np.ndarray:
    """Return what a sensor records: ``image * exposure`` clipped at ``full_well``, then toned.

    Parameters
    ----------
    image : ndarray
        Linear radiance.
    exposure : float
        Gain before clipping (2: one stop brighter, more highlights saturate).
    full_well : float
        The radiance (after the gain) that saturates the sensor; it maps to 1.
    curve : {"linear", "srgb", "gamma", "film"}
        The tone curve applied to the clipped, normalised signal (see :data:`TONE_CURVES`).

    Returns
    -------
    ndarray, float32, 0..1

    Examples
    --------
    >>> expose(np.array([0.1, 0.5, 2.0]), exposure=2.0).tolist()
    [0.20000000298023224, 1.0, 1.0]
    >>> [round(float(v), 3) for v in expose(np.array([0.0, 0.214, 1.0]), curve="srgb")]
    [0.0, 0.5, 1.0]
    """
    if curve not in TONE_CURVES:
        raise ValueError(f"curve must be one of {TONE_CURVES}, not {curve!r}")
    if not (exposure > 0 and full_well > 0):
        raise ValueError(f"exposure and full_well must be positive, not {exposure}, {full_well}")
    x = np.clip(np.asarray(image, np.float64) * exposure / full_well, 0.0, 1.0)
    if curve == "srgb":
        x = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    elif curve == "gamma":
        x = np.power(x, 1 / 2.2)
    elif curve == "film":  # a gamma with a soft shoulder: highlights roll off before they clip
        x = np.power(x, 1 / 2.2)
        x = x * (1.0 + 0.6) / (x + 0.6)
    return x.astype(np.float32)


def add_noise(image, sigma: float, *, seed: int = 0, shot: float = 0.0) -> np.ndarray:
    """Return ``image`` plus Gaussian read noise ``sigma`` and shot noise of variance ``shot*I``.

    Examples
    --------
    >>> noisy = add_noise(np.full((100, 100), 0.5, np.float32), 0.01, seed=3)
    >>> round(float(noisy.std()), 2)
    0.01
    """
    if sigma < 0 or shot < 0:
        raise ValueError("sigma and shot must be >= 0")
    image = np.asarray(image, np.float32)
    rng = np.random.default_rng(seed)
    std = np.sqrt(sigma * sigma + shot * np.clip(image, 0.0, None))
    return (image + rng.standard_normal(image.shape).astype(np.float32) * std).astype(np.float32)


def quantize(image, *, bits: int = 8) -> np.ndarray:
    """Clip to 0..1 and quantise to uint8 (``bits=8``) or uint16 (``bits=16``).

    Examples
    --------
    >>> quantize(np.array([-1.0, 0.5, 2.0]), bits=8).tolist()
    [0, 128, 255]
    """
    if bits not in (8, 16):
        raise ValueError(f"bits must be 8 or 16, not {bits}")
    top = 255 if bits == 8 else 65535
    scaled = np.clip(np.asarray(image, np.float64), 0.0, 1.0) * top
    return np.rint(scaled).astype(np.uint8 if bits == 8 else np.uint16)


def jpeg_roundtrip(image, *, quality: int = 90) -> np.ndarray:
    """Return ``image`` (0..1, grey or RGB) after 8-bit JPEG compression, as float32 0..1."""
    if not 1 <= quality <= 100:
        raise ValueError(f"quality must be in 1..100, not {quality}")
    data = quantize(image, bits=8)
    if data.ndim == 3:
        data = np.ascontiguousarray(data[..., ::-1])
    ok, buffer = cv2.imencode(".jpg", data, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:  # pragma: no cover
        raise RuntimeError("JPEG encoding failed")
    decoded = cv2.imdecode(buffer, cv2.IMREAD_UNCHANGED)
    if decoded.ndim == 3:
        decoded = decoded[..., ::-1]
    return (decoded.astype(np.float32) / 255.0).astype(np.float32)
