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
from encode.fit import one_blas_thread
from encode.render import normalise_light, render
from encode.stack import run_parallel

__all__ = ["psnr", "ssim", "evaluate_bundle", "summarise"]

#: SSIM constants of Wang et al. (2004): 11×11 Gaussian window, σ = 1.5, K1 = 0.01, K2 = 0.03.
SSIM_WINDOW = 11
SSIM_SIGMA = 1.5
SSIM_K1 = 0.01
SSIM_K2 = 0.03
#: Values (rows × width × channels) of the SSIM map computed at a time.
SSIM_STRIP_VALUES = 1 << 17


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
    return _psnr(a, b, peak)


def _psnr(a: np.ndarray, b: np.ndarray, peak: float) -> float:
    mse = _squared_error(a, b)
    if mse == 0:
        return math.inf
    return 10.0 * math.log10(peak * peak / mse)


#: The window's 1-D Gaussian, float64: the one ``cv2.GaussianBlur`` makes for (11, 11) and σ 1.5.
_KERNEL = cv2.getGaussianKernel(SSIM_WINDOW, SSIM_SIGMA, cv2.CV_64F)


def _blur(x: np.ndarray) -> np.ndarray:
    """The SSIM window over each channel: ``cv2.GaussianBlur``'s values, without making its kernel
    again on every call (OpenCV filters every channel alike)."""
    return cv2.sepFilter2D(x, cv2.CV_64F, _KERNEL, _KERNEL, borderType=cv2.BORDER_REFLECT)


def _ssim_map(a: np.ndarray, b: np.ndarray, peak: float, crop: int = 0) -> np.ndarray:
    """The SSIM map of two float64 (rows, cols, C) images, less ``crop`` rows at top and bottom.

    Wang et al.'s formula with the two variances blurred as one sum, ``σa² + σb² =
    G(a² + b²) − μa² − μb²`` (four blurs, not five). Float64 throughout: float32 blurs are
    three times faster but their kernel sums to 1 ± 1e-7, which moves the mean SSIM of a
    dark or bright image by up to 1e-5.
    """
    c1 = (SSIM_K1 * peak) ** 2
    c2 = (SSIM_K2 * peak) ** 2
    inner = slice(crop, -crop) if crop else slice(None)
    mu_a, mu_b = _blur(a)[inner], _blur(b)[inner]
    mu_ab = mu_a * mu_b
    mu_a *= mu_a
    mu_b *= mu_b
    mu_a += mu_b  # μa² + μb²
    squares = a * a
    squares += b * b
    var_sum = _blur(squares)[inner] - mu_a
    cov = _blur(a * b)[inner] - mu_ab
    num = (2 * mu_ab + c1) * (2 * cov + c2)
    mu_a += c1
    var_sum += c2
    mu_a *= var_sum
    num /= mu_a
    return num


def _ssim_channels(a: np.ndarray, b: np.ndarray, peak: float) -> np.ndarray:
    """The mean SSIM of each channel of two (H, W, C) float images: shape (C,) (or () for (H, W)).

    Only the windows that lie inside the image count (when it is larger than a window both
    ways). The map is computed in float64 strips of about :data:`SSIM_STRIP_VALUES` values,
    each read with half a window more rows above and below: every blurred value is the one a
    blur of the whole image gives, so the result is that of one map over the whole image to
    about 1e-15; the strip stays in the processor's cache (about twice as fast as whole
    planes), and memory stays at a strip whatever the image size.
    """
    height, width = a.shape[:2]
    pad = SSIM_WINDOW // 2
    if height <= 2 * pad or width <= 2 * pad:
        return _ssim_map(_float64(a), _float64(b), peak).mean(axis=(0, 1))
    rows = max(16, SSIM_STRIP_VALUES // (a[0].size))
    total = np.zeros(a.shape[2:])
    for top in range(pad, height - pad, rows):
        bottom = min(height - pad, top + rows)
        block = slice(top - pad, bottom + pad)
        strip = _ssim_map(_float64(a[block]), _float64(b[block]), peak, crop=pad)
        total += strip.sum(axis=0)[pad:-pad].sum(axis=0)
    return total / ((height - 2 * pad) * (width - 2 * pad))


def _float64(x: np.ndarray) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)


def _squared_error(a: np.ndarray, b: np.ndarray) -> float:
    """The mean of ``(a − b)²`` in float64, over strips of :data:`SSIM_STRIP_VALUES` values (a
    BLAS dot product each, in the cache), for images of any float type."""
    rows = max(1, SSIM_STRIP_VALUES // max(1, a[0].size))
    total = 0.0
    for top in range(0, a.shape[0], rows):
        d = np.subtract(_float64(a[top:top + rows]), _float64(b[top:top + rows])).ravel()
        total += float(d @ d)
    return total / a.size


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
    return float(np.mean(_ssim_channels(a, b, peak)))


def _image_source(images, count: int) -> tuple[Callable[[int], np.ndarray], bool]:
    """Return a function that gives image i, loading it only then when possible, and whether
    it may be called in any order (from several threads): not for a one-pass iterable."""
    if callable(images):
        return images, True
    if isinstance(images, np.ndarray) or isinstance(images, Sequence):
        if len(images) != count:
            raise ValueError(f"images must hold {count} images (one per light), got {len(images)}")
        return (lambda i: images[i]), True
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

        return take, False
    raise TypeError(f"images must be an array, a sequence, an iterable or a callable, got {type(images).__name__}")


def _shown(rendered: np.ndarray) -> np.ndarray:
    """A float32 render as the viewer shows it: the values of :func:`encode.render.to_uint8`
    (NaN as 0, clamped to 0..255, rounded), kept in float32 and computed in place.

    Examples
    --------
    >>> _shown(np.array([np.nan, -3.0, 10.5, 11.5, 300.0], np.float32)).tolist()
    [0.0, 0.0, 10.0, 12.0, 255.0]
    """
    np.fmax(rendered, 0.0, out=rendered)  # NaN (ignored by fmax) and below 0: 0
    np.fmin(rendered, 255.0, out=rendered)
    return np.rint(rendered, out=rendered)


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
    workers: int = 1,
) -> dict:
    """Compare a bundle's renders with the images captured at each light.

    Parameters
    ----------
    bundle : Bundle
    images : ndarray of shape (N, H, W, 3), sequence, iterable or callable
        The captured images in 0..255 display units. A callable ``images(i)`` or an iterable is
        read one image at a time, so memory stays at one image plus one render per worker. A
        callable must be safe to call from several threads when ``workers`` > 1.
    lights : array_like of shape (N, 3)
        The light of each image.
    names : sequence of str, optional
        A name per light (file names), recorded in the result.
    holdout : iterable of int, optional
        Indices of lights not used by the fit; summarised separately.
    rbf_kernel : {"sigma", "adaptive"}, optional
        Passed to :func:`encode.render.render`.
    progress : callable(done, total), optional
        Called from the calling thread, lights in order.
    workers : int, optional
        Lights measured at once, on as many threads (OpenCV and numpy release the GIL), each
        holding one image and one render; a one-pass iterable of images is read on one.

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
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    source, any_order = _image_source(images, count)
    info = bundle.info
    rows: list[dict | None] = [None] * count

    def measure(i: int) -> None:
        image = np.asarray(source(i), dtype=np.float32)
        if image.shape != (info.height, info.width, 3):
            label = names[i] if names is not None else f"image {i}"
            raise InputError(
                f"{label}: has shape {image.shape}, the bundle is {info.width}x{info.height} RGB"
            )
        shown = _shown(render(bundle, ell[i], rbf_kernel=rbf_kernel))
        # float32 both: the measures take float64 strips of them, in the cache
        rows[i] = {
            "index": i,
            "name": None if names is None else str(names[i]),
            "light": [float(v) for v in ell[i]],
            "held_out": i in held,
            "psnr": _psnr(image, shown, 255.0),
            "ssim": float(np.mean(_ssim_channels(image, shown, 255.0))),
            "mae": float(np.mean(np.abs(image - shown))),
        }

    done = [0]

    def tick() -> None:
        done[0] += 1
        if progress is not None:
            progress(done[0], count)

    workers = max(1, min(workers, count)) if any_order else 1
    if workers > 1:
        one_blas_thread()  # the workers are the parallelism, as in the encoder
    run_parallel(measure, count, workers, tick)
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
