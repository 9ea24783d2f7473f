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
import threading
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
SSIM_STRIP_VALUES = 1 << 18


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


def _window_kernel() -> np.ndarray:
    """The window's 1-D Gaussian in float32, its taps summing to 1 as closely as float32 allows.

    ``cv2.getGaussianKernel(11, 1.5)`` in float64, rounded to float32, with the rounding's
    total error (about 1e-8) taken off the centre tap: a window that sums to 1 ± 1e-7 moves the
    mean SSIM of a dark or bright image by up to 1e-5.

    Examples
    --------
    >>> k = _window_kernel()
    >>> k.dtype, k.shape, abs(float(k.astype(np.float64).sum()) - 1.0) < 1e-8
    (dtype('float32'), (11, 1), True)
    """
    exact = cv2.getGaussianKernel(SSIM_WINDOW, SSIM_SIGMA, cv2.CV_64F)
    exact /= exact.sum()
    kernel = exact.astype(np.float32)
    centre = SSIM_WINDOW // 2
    kernel[centre] += np.float32(1.0 - kernel.astype(np.float64).sum())
    return kernel


#: The SSIM window's 1-D Gaussian (:func:`_window_kernel`).
_KERNEL = _window_kernel()


def _blur(x: np.ndarray, out: np.ndarray) -> np.ndarray:
    """The SSIM window over each channel of a float32 image (OpenCV filters every channel
    alike), into ``out`` (float32, ``x``'s shape): the separable Gaussian ``cv2.GaussianBlur``
    makes for (11, 11) and σ 1.5, without making its kernel again on every call."""
    return cv2.sepFilter2D(x, cv2.CV_32F, _KERNEL, _KERNEL, dst=out, borderType=cv2.BORDER_REFLECT)


def _channel_means(x: np.ndarray) -> np.ndarray:
    """The mean of each channel of a (rows, cols[, C]) image, as one float32 row of shape
    (cols[, C]): numpy broadcasts a whole row in one contiguous loop, ten times faster than a
    (C,) vector (an inner loop of 3).

    Examples
    --------
    >>> _channel_means(np.dstack([np.ones((2, 3)), np.zeros((2, 3))])).tolist()
    [[1.0, 0.0], [1.0, 0.0], [1.0, 0.0]]
    """
    means = (_channel_sums(x) / (x.shape[0] * x.shape[1])).astype(np.float32)
    return np.ascontiguousarray(np.broadcast_to(means, x.shape[1:]))


class _StripArrays:
    """The float32 arrays the SSIM of a strip works in, made once for the largest strip and
    reused strip after strip (a strip's row count may be smaller: leading rows of each).

    Fresh arrays for every strip cost more than the arithmetic: glibc gives such megabyte
    blocks back to the system when they are freed, and each new one page-faults again (the
    SSIM took three times as long in a process that had freed nothing larger).

    Examples
    --------
    >>> arrays = _StripArrays((20, 8, 3))
    >>> [x.shape for x in arrays.take(16)][:2]
    [(16, 8, 3), (16, 8, 3)]
    """

    COUNT = 8

    def __init__(self, shape: tuple[int, ...]):
        self.shape = tuple(shape)
        self.arrays = [np.empty(self.shape, np.float32) for _ in range(self.COUNT)]

    def take(self, rows: int) -> list[np.ndarray]:
        """The arrays' first ``rows`` rows (contiguous views)."""
        return [x[:rows] for x in self.arrays]


def _ssim_map(a: np.ndarray, b: np.ndarray, peak: float, crop: int = 0,
              arrays: _StripArrays | None = None) -> np.ndarray:
    """The float32 SSIM map of two (rows, cols, C) images, less ``crop`` rows at top and bottom.

    Wang et al.'s formula with the two variances blurred as one sum, ``σa² + σb² =
    G(a² + b²) − μa² − μb²`` (four blurs, not five), in float32 (blurs three times faster than
    float64, and half the memory traffic). The statistics are taken of each image less its
    own mean over the strip, per channel: variances and covariance do not change, and the
    squares stay small, so that their float32 rounding (relative 6e-8, against C2 = 58.5 in
    the difference ``G(a²) − μa²``) stays far below the 1e-4 the figures must keep (a constant
    image is exact); the means get the shift back for the luminance term. Against the float64
    formula the mean SSIM of a photograph moves by about 1e-7 (1e-6 at most, for dark or
    bright ones; ``tests/encode/test_encode_quality_ssim.py``).

    Every step writes into ``arrays`` (:class:`_StripArrays` of at least ``a``'s shape; made
    here when not given); the map returned is a view of one of them.
    """
    c1 = (SSIM_K1 * peak) ** 2
    c2 = (SSIM_K2 * peak) ** 2
    rows = a.shape[0]
    if arrays is None:
        arrays = _StripArrays(a.shape)
    ca, cb, products, mu_a, mu_b, var_sum, cov, scratch = arrays.take(rows)
    shift_a, shift_b = _channel_means(a), _channel_means(b)
    np.subtract(a, shift_a, out=ca, dtype=np.float32)
    np.subtract(b, shift_b, out=cb, dtype=np.float32)
    _blur(ca, mu_a)
    _blur(cb, mu_b)  # the centred means
    np.multiply(ca, cb, out=products)
    ca *= ca
    cb *= cb
    ca += cb  # a² + b²
    _blur(ca, var_sum)
    _blur(products, cov)
    inner = slice(crop, rows - crop)  # whole rows: contiguous views
    mu_a, mu_b, var_sum, cov = mu_a[inner], mu_b[inner], var_sum[inner], cov[inner]
    scratch, numerator = scratch[inner], products[inner]
    # OpenCV's fused passes (2·x·y, α·x + β·y + γ) where numpy would make two or three; the
    # sums of squares stay two products and a sum (a fused x² + y² is not symmetric in x, y)
    cv2.multiply(mu_a, mu_b, dst=scratch)
    cv2.addWeighted(cov, 2.0, scratch, -2.0, c2, dst=cov)  # 2·cov + C2
    np.multiply(mu_a, mu_a, out=scratch)
    np.multiply(mu_b, mu_b, out=numerator)
    scratch += numerator  # μa² + μb², centred
    # σa² + σb² + C2: symmetric in a and b, and 2·cov + C2 exactly when a is b
    cv2.addWeighted(var_sum, 1.0, scratch, -1.0, c2, dst=var_sum)
    mu_a += shift_a
    mu_b += shift_b  # the means
    cv2.multiply(mu_a, mu_b, dst=numerator, scale=2.0)
    mu_a *= mu_a
    mu_b *= mu_b
    mu_a += mu_b  # μa² + μb²
    numerator += np.float32(c1)
    mu_a += np.float32(c1)
    numerator *= cov
    mu_a *= var_sum  # the denominator
    cv2.divide(numerator, mu_a, dst=numerator)
    return numerator


def _ssim_channels(a: np.ndarray, b: np.ndarray, peak: float) -> np.ndarray:
    """The mean SSIM of each channel of two (H, W, C) images: shape (C,) (or () for (H, W)).

    Only the windows that lie inside the image count (when it is larger than a window both
    ways). The map is computed in float32 strips of about :data:`SSIM_STRIP_VALUES` values,
    each read with half a window more rows above and below: every blurred value is the one a
    blur of the whole image gives, so the result is that of one map over the whole image (to
    float32 rounding); the strip stays in the processor's cache (about twice as fast as whole
    planes), and memory stays at a strip whatever the image size. The strips' sums add up in
    float64.
    """
    if a.ndim == 3 and a.shape[2] == 1:  # OpenCV's filters return one channel as (rows, cols)
        return _ssim_channels(a[..., 0], b[..., 0], peak).reshape(1)
    height, width = a.shape[:2]
    pad = SSIM_WINDOW // 2
    if height <= 2 * pad or width <= 2 * pad:
        return _ssim_map(a, b, peak).mean(axis=(0, 1), dtype=np.float64)
    rows = max(16, SSIM_STRIP_VALUES // (a[0].size))
    arrays = _StripArrays((min(height, rows + 2 * pad), *a.shape[1:]))
    total = np.zeros(a.shape[2:])
    for top in range(pad, height - pad, rows):
        bottom = min(height - pad, top + rows)
        block = slice(top - pad, bottom + pad)
        strip = _ssim_map(a[block], b[block], peak, crop=pad, arrays=arrays)
        total += _channel_sums(strip[:, pad:-pad])
    return total / ((height - 2 * pad) * (width - 2 * pad))


def _channel_sums(x: np.ndarray) -> np.ndarray:
    """The float64 sum of each channel of a float32 (rows, cols[, C]) array (a view will do).

    ``cv2.sumElems`` (double accumulators, up to 4 channels) is ten times faster than numpy's
    float64 sum over two axes of a view; more channels take numpy's.

    Examples
    --------
    >>> _channel_sums(np.ones((3, 4, 2), np.float32)).tolist()
    [12.0, 12.0]
    """
    channels = x.shape[2] if x.ndim == 3 else 0
    if channels <= 4:
        sums = cv2.sumElems(x)
        return np.array(sums[:channels] if channels else sums[0], dtype=np.float64)
    return x.sum(axis=0, dtype=np.float64).sum(axis=0)


def _squared_error(a: np.ndarray, b: np.ndarray) -> float:
    """The mean of ``(a − b)²`` over all values of two images of one shape and float type.

    ``cv2.norm`` (``NORM_L2SQR``) in one pass, accumulated in float64 (no BLAS threads, no
    float64 copy of the images); equal to numpy's float64 mean to about 1e-15, and 0 exactly
    for equal images.

    Examples
    --------
    >>> round(_squared_error(np.zeros((2, 2, 3), np.float32), np.full((2, 2, 3), 2, np.float32)), 12)
    4.0
    """
    return cv2.norm(a, b, cv2.NORM_L2SQR) / a.size


def _absolute_error(a: np.ndarray, b: np.ndarray) -> float:
    """The mean of ``|a − b|`` over all values, as :func:`_squared_error` (``NORM_L1``).

    Examples
    --------
    >>> _absolute_error(np.zeros((2, 2, 3), np.float32), np.full((2, 2, 3), -2, np.float32))
    2.0
    """
    return cv2.norm(a, b, cv2.NORM_L1) / a.size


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

    Notes
    -----
    The map is computed in float32 strips (:func:`_ssim_map`), with float64 sums: within about
    1e-7 (1e-6 for dark or bright images) of the same formula in float64, and symmetric in the
    two images.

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
    buffers = threading.local()  # one render buffer per worker thread, reused light after light

    def measure(i: int) -> None:
        image = np.asarray(source(i), dtype=np.float32)
        if image.shape != (info.height, info.width, 3):
            label = names[i] if names is not None else f"image {i}"
            raise InputError(
                f"{label}: has shape {image.shape}, the bundle is {info.width}x{info.height} RGB"
            )
        if getattr(buffers, "render", None) is None:
            buffers.render = np.empty((info.height, info.width, 3), np.float32)
        shown = _shown(render(bundle, ell[i], rbf_kernel=rbf_kernel, out=buffers.render))
        # float32 both: the measures work on them in place, float64 only in their sums
        rows[i] = {
            "index": i,
            "name": None if names is None else str(names[i]),
            "light": [float(v) for v in ell[i]],
            "held_out": i in held,
            "psnr": _psnr(image, shown, 255.0),
            "ssim": float(np.mean(_ssim_channels(image, shown, 255.0))),
            "mae": _absolute_error(image, shown),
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
