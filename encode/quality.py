"""Image quality of a bundle: PSNR and SSIM of its renders against the captured images.

Renders are compared as a viewer shows them: clamped to 0..255 and rounded to 8 bits. Images are
(H, W, 3) arrays in the same 0..255 display units (what :func:`encode.images.read_image` gives).

Examples
--------
>>> import numpy as np
>>> a = np.full((16, 16, 3), 100.0)
>>> round(psnr(a, a + 1.0), 2)
48.13
>>> round(ssim(a, a), 6)
1.0
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence

import cv2
import numpy as np

from encode.bundle import Bundle
from encode.errors import InputError
from encode.render import normalise_light, render, to_uint8

__all__ = ["psnr", "ssim", "evaluate_bundle", "summarise"]

#: SSIM constants of Wang et al. (2004): 11×11 Gaussian window, σ = 1.5, K1 = 0.01, K2 = 0.03.
SSIM_WINDOW = 11
SSIM_SIGMA = 1.5
SSIM_K1 = 0.01
SSIM_K2 = 0.03


def _pair(reference, test) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(reference, dtype=np.float64)
    b = np.asarray(test, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"reference and test must have the same shape, got {a.shape} and {b.shape}")
    if a.ndim not in (2, 3) or a.size == 0:
        raise ValueError(f"images must have shape (H, W) or (H, W, C), got {a.shape}")
    return a, b


def psnr(reference, test, *, peak: float = 255.0) -> float:
    """Return the peak signal-to-noise ratio in dB, ``10·log10(peak²/MSE)`` over all values.

    Parameters
    ----------
    reference, test : array_like of shape (H, W, 3) (or (H, W))
    peak : float, optional
        The largest possible value (255 for 8-bit units).

    Returns
    -------
    float
        ``inf`` for identical images.

    Examples
    --------
    >>> import numpy as np
    >>> round(psnr(np.zeros((4, 4, 3)), np.full((4, 4, 3), 25.5)), 3)
    20.0
    """
    a, b = _pair(reference, test)
    mse = float(np.mean((a - b) ** 2))
    if mse == 0:
        return math.inf
    return 10.0 * math.log10(peak * peak / mse)


def _ssim_channel(a: np.ndarray, b: np.ndarray, peak: float) -> float:
    c1 = (SSIM_K1 * peak) ** 2
    c2 = (SSIM_K2 * peak) ** 2

    def blur(x):
        return cv2.GaussianBlur(x, (SSIM_WINDOW, SSIM_WINDOW), SSIM_SIGMA, borderType=cv2.BORDER_REFLECT)

    mu_a, mu_b = blur(a), blur(b)
    var_a = blur(a * a) - mu_a * mu_a
    var_b = blur(b * b) - mu_b * mu_b
    cov = blur(a * b) - mu_a * mu_b
    num = (2 * mu_a * mu_b + c1) * (2 * cov + c2)
    den = (mu_a * mu_a + mu_b * mu_b + c1) * (var_a + var_b + c2)
    ssim_map = num / den
    pad = SSIM_WINDOW // 2
    if ssim_map.shape[0] > 2 * pad and ssim_map.shape[1] > 2 * pad:
        ssim_map = ssim_map[pad:-pad, pad:-pad]  # only windows that lie inside the image
    return float(ssim_map.mean())


def ssim(reference, test, *, peak: float = 255.0) -> float:
    """Return the structural similarity index of Wang et al. (2004), averaged over channels.

    Each channel gets the Gaussian-window SSIM (11×11, σ = 1.5, K1 = 0.01, K2 = 0.03, population
    statistics), averaged over the windows that lie inside the image; the result is the mean
    over the R, G and B channels (so colour errors count, not luminance alone).

    Parameters
    ----------
    reference, test : array_like of shape (H, W, 3) (or (H, W))
    peak : float, optional
        Dynamic range L of the values.

    Returns
    -------
    float
        1 for identical images.

    References
    ----------
    Z. Wang, A. C. Bovik, H. R. Sheikh, E. P. Simoncelli, "Image quality assessment: from error
    visibility to structural similarity", IEEE TIP 13(4), 2004. doi:10.1109/TIP.2003.819861

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> a = rng.uniform(0, 255, (32, 32, 3))
    >>> ssim(a, a) == 1.0, ssim(a, 255 - a) < 0
    (True, True)
    """
    a, b = _pair(reference, test)
    if a.ndim == 2:
        return _ssim_channel(a, b, peak)
    return float(np.mean([_ssim_channel(a[..., c], b[..., c], peak) for c in range(a.shape[2])]))


def _image_source(images, count: int) -> Callable[[int], np.ndarray]:
    """Return a function that gives image i, loading it only then when possible."""
    if callable(images):
        return images
    if isinstance(images, np.ndarray) or isinstance(images, Sequence):
        if len(images) != count:
            raise ValueError(f"images must hold {count} images (one per light), got {len(images)}")
        return lambda i: images[i]
    if isinstance(images, Iterable):
        iterator = iter(images)
        state = {"next": 0}

        def take(i: int) -> np.ndarray:
            if i != state["next"]:
                raise ValueError("an iterable of images can only be read in order")
            state["next"] += 1
            try:
                return next(iterator)
            except StopIteration:
                raise ValueError(f"images ran out after {i} images, expected {count}") from None

        return take
    raise TypeError(f"images must be an array, a sequence, an iterable or a callable, got {type(images).__name__}")


def summarise(rows: list[dict]) -> dict | None:
    """Return count, mean/median/min PSNR, mean/min SSIM and the worst light of ``rows``.

    Examples
    --------
    >>> summarise([{"index": 0, "psnr": 30.0, "ssim": 0.9}, {"index": 3, "psnr": 20.0, "ssim": 0.8}])["worst"]
    3
    """
    if not rows:
        return None
    p = np.array([r["psnr"] for r in rows], dtype=np.float64)
    s = np.array([r["ssim"] for r in rows], dtype=np.float64)
    worst = rows[int(np.argmin(p))]["index"]
    return {
        "count": len(rows),
        "psnr_mean": float(p.mean()),
        "psnr_median": float(np.median(p)),
        "psnr_min": float(p.min()),
        "ssim_mean": float(s.mean()),
        "ssim_min": float(s.min()),
        "worst": int(worst),
    }


def evaluate_bundle(
    bundle: Bundle,
    images,
    lights,
    *,
    names=None,
    holdout=(),
    rbf_kernel: str = "sigma",
    progress=None,
) -> dict:
    """Compare a bundle's renders with the images captured at each light.

    Parameters
    ----------
    bundle : Bundle
    images : ndarray of shape (N, H, W, 3), sequence, iterable or callable
        The captured images in 0..255 display units. A callable ``images(i)`` or an iterable is
        read one image at a time, so memory stays at one image plus one render.
    lights : array_like of shape (N, 3)
        The light of each image.
    names : sequence of str, optional
        A name per light (file names), recorded in the result.
    holdout : iterable of int, optional
        Indices of lights not used by the fit; summarised separately.
    rbf_kernel : {"sigma", "adaptive"}, optional
        Passed to :func:`encode.render.render`.
    progress : callable(done, total), optional

    Returns
    -------
    dict
        ``lights``: one row per light (index, name, light, held_out, psnr, ssim, mae);
        ``in_sample`` and ``held_out``: summaries (:func:`summarise`, None when empty);
        ``worst``: index of the lowest-PSNR light; ``bundle`` and ``kernel``: what was measured.

    Raises
    ------
    InputError
        If an image does not have the bundle's size.

    Examples
    --------
    >>> import numpy as np
    >>> from encode.bundle import Bundle, BundleInfo
    >>> info = BundleInfo(type="ptm", colorspace="rgb", width=8, height=8, nplanes=9,
    ...                   scale=np.ones(9), bias=np.zeros(9), lights=np.zeros((0, 3)))
    >>> b = Bundle(info, np.full((8, 8, 9), 0, np.uint8)); b.planes[..., :3] = 100
    >>> result = evaluate_bundle(b, np.full((2, 8, 8, 3), 100.0), [[0, 0, 1], [0.6, 0, 0.8]], holdout=[1])
    >>> result["in_sample"]["count"], result["held_out"]["psnr_min"]
    (1, inf)
    """
    ell = np.asarray(lights, dtype=np.float64)
    if ell.ndim != 2 or ell.shape[1] != 3:
        raise ValueError(f"lights must have shape (N, 3), got {ell.shape}")
    count = ell.shape[0]
    if names is not None and len(names) != count:
        raise ValueError(f"names must have {count} entries, got {len(names)}")
    held = sorted({int(i) for i in holdout})
    if held and (held[0] < 0 or held[-1] >= count):
        raise ValueError(f"holdout indices must be in 0..{count - 1}, got {held}")
    for i in range(count):
        normalise_light(ell[i])
    source = _image_source(images, count)
    info = bundle.info
    rows = []
    for i in range(count):
        image = np.asarray(source(i), dtype=np.float32)
        if image.shape != (info.height, info.width, 3):
            label = names[i] if names is not None else f"image {i}"
            raise InputError(
                f"{label}: has shape {image.shape}, the bundle is {info.width}x{info.height} RGB"
            )
        shown = to_uint8(render(bundle, ell[i], rbf_kernel=rbf_kernel)).astype(np.float32)
        rows.append({
            "index": i,
            "name": None if names is None else str(names[i]),
            "light": [float(v) for v in ell[i]],
            "held_out": i in held,
            "psnr": psnr(image, shown),
            "ssim": ssim(image, shown),
            "mae": float(np.mean(np.abs(image - shown))),
        })
        if progress is not None:
            progress(i + 1, count)
    worst = int(min(rows, key=lambda r: r["psnr"])["index"]) if rows else None
    return {
        "bundle": {"type": info.type, "colorspace": info.colorspace, "nplanes": info.nplanes,
                   "width": info.width, "height": info.height},
        "kernel": rbf_kernel if info.type == "rbf" else None,
        "lights": rows,
        "in_sample": summarise([r for r in rows if not r["held_out"]]),
        "held_out": summarise([r for r in rows if r["held_out"]]),
        "worst": worst,
    }
