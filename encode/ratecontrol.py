"""Rate control: a quality per plane image, chosen for the rendered image, not the planes.

The coefficient planes do not matter equally: a PCA bundle's first planes carry most of the
energy, and the renderer multiplies each plane by its ``scale`` and by the basis at the light,
so a JPEG error in a late plane barely reaches the rendered pixel. For plane ``p`` the rendered
mean squared error (0..255 units, averaged over the channels and the capture lights) of a plane
error ``e_p`` is ``w_p · mean(e_p²)`` with

    w_p = scale_p² · mean over lights of |m_p(l)|² / 3

(``m_p(l)`` is row ``p`` of :func:`encode.render.plane_weights`): :func:`plane_importance`. The
errors of different planes add up (their JPEG errors are independent, the basis is orthogonal),
so the rendered error of the bundle is ``Σ_j D_j(q_j)`` over its plane images ``j`` (three
planes per JPEG, one per WebP or AVIF image: :func:`formats.bundle.plane_images`).

:func:`measure_curves` encodes each plane image at every quality of its format
(:data:`encode.codecs.QUALITIES`; on a sample of tiles for large images) and records its bytes
and its ``D_j``;
:func:`choose_qualities` then picks one quality per image at equal slope (a Lagrange multiplier
λ: each image minimises ``bytes + λ·D``), searching λ to meet a byte budget or a distortion
budget. On RealRTI items 3, 7 and 10 (bilinear, 12-18 planes) the default budget keeps the
held-out PSNR within 0.02 dB of uniform q95 at 56-69 % of its bytes
(benchmarks/results/encode_quality.md).

Examples
--------
>>> curves = PlaneCurves(qualities=(50, 90), nbytes=np.array([[100.0, 300.0], [80.0, 200.0]]),
...                      distortion=np.array([[4.0, 1.0], [0.2, 0.1]]), overhead=0.0)
>>> choose_qualities(curves, max_distortion=1.5)
(90, 50)
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from encode.codecs import QUALITIES as FORMAT_QUALITIES
from encode.codecs import decode_plane_image, encode_plane_image
from formats.bundle import BundleInfo

__all__ = [
    "QUALITIES",
    "DEFAULT_LOSS_DB",
    "PlaneCurves",
    "RateChoice",
    "choose_rate",
    "loss_distortion",
    "plane_importance",
    "measure_curves",
    "choose_qualities",
    "jpeg_bytes",
]

#: The qualities a plane JPEG may get (libjpeg's scale: 1..100); other formats have their own.
QUALITIES = FORMAT_QUALITIES["jpg"]
#: Images larger than this many pixels are measured on a sample of tiles.
FULL_MEASURE_PIXELS = 640 * 640
#: Side of a sampled tile (a multiple of the 8-pixel JPEG block).
TILE = 128
#: Tiles measured in a large image (0.4 MP, wherever it is larger than 640²): a 100-megapixel
#: image costs no more memory or time to measure than a 1024² one. 24 tiles estimate the bytes
#: within a few percent (``tests/encode/test_encode_ratecontrol.py``).
MEASURE_TILES = 24


@dataclass(frozen=True)
class PlaneCurves:
    """Bytes and rendered distortion of each plane image at each quality.

    Attributes
    ----------
    qualities : tuple of int
    nbytes : ndarray of shape (njpegs, nqualities)
        Estimated bytes of each whole plane image.
    distortion : ndarray of shape (njpegs, nqualities)
        Its share of the rendered mean squared error (0..255 units).
    overhead : float
        Bytes that do not depend on the qualities (``info.json``).
    """

    qualities: tuple[int, ...]
    nbytes: np.ndarray
    distortion: np.ndarray
    overhead: float

    def at(self, j: int, quality: float) -> tuple[float, float]:
        """The (bytes, rendered MSE) of image ``j`` at any quality (linear between measured ones)."""
        return (float(np.interp(quality, self.qualities, self.nbytes[j])),
                float(np.interp(quality, self.qualities, self.distortion[j])))

    def total(self, qualities) -> tuple[float, float]:
        """Return the estimated (bytes, rendered MSE) of one quality per image."""
        parts = np.array([self.at(j, q) for j, q in enumerate(qualities)]).reshape(-1, 2)
        return float(parts[:, 0].sum() + self.overhead), float(parts[:, 1].sum())


def plane_importance(info: BundleInfo) -> np.ndarray:
    """Rendered squared error per unit squared error of each plane, ``w_p`` (module docstring).

    Averaged over the bundle's capture lights (or the zenith when it records none).
    """
    from encode.render import plane_weights  # the renderer decides what a plane is worth

    lights = np.asarray(info.lights, dtype=np.float64).reshape(-1, 3)
    if not len(lights):
        lights = np.array([[0.0, 0.0, 1.0]])
    energy = np.zeros(info.nplanes)
    for light in lights:
        matrix, _ = plane_weights(info, light)
        energy += (matrix ** 2).sum(axis=1)
    scale = np.asarray(info.scale, dtype=np.float64)
    if info.colorspace == "lrgb":
        scale = scale.copy()
        scale[:3] = 1.0
    return scale ** 2 * energy / (3 * len(lights))


def jpeg_bytes(rgb: np.ndarray, quality: int, *, keep_rgb: bool) -> bytes:
    """Encode an (H, W, 3) uint8 plane image as the bundle writer does (4:4:4, optimised)."""
    return encode_plane_image(rgb, "jpg", quality, keep_rgb=keep_rgb)


def _tiles(height: int, width: int, seed: int = 0) -> list[tuple[slice, slice]]:
    """:data:`MEASURE_TILES` tiles spread over a large image (a fixed, seeded choice)."""
    rows, cols = max(1, height // TILE), max(1, width // TILE)
    count = MEASURE_TILES
    rng = np.random.default_rng(seed)
    chosen = rng.choice(rows * cols, size=min(count, rows * cols), replace=False)
    return [(slice(TILE * (i // cols), TILE * (i // cols + 1)), slice(TILE * (i % cols), TILE * (i % cols + 1)))
            for i in sorted(chosen)]


def _sample(planes: np.ndarray) -> tuple[np.ndarray, float]:
    """The planes to measure, and the factor from their bytes to the whole image's."""
    height, width = planes.shape[:2]
    if height * width <= FULL_MEASURE_PIXELS:
        return planes, 1.0
    tiles = _tiles(height, width)
    strip = np.concatenate([planes[r, c] for r, c in tiles], axis=1)
    return strip, (height * width) / (strip.shape[0] * strip.shape[1])


def measure_curves(planes: np.ndarray, info: BundleInfo, *, qualities=None, overhead: float = 0.0,
                   workers: int = 2) -> PlaneCurves:
    """Encode every plane image of ``planes`` at every quality; return their :class:`PlaneCurves`.

    Parameters
    ----------
    planes : ndarray of shape (H, W, 3·njpegs), uint8
        The quantised coefficient planes, as the bundle writer receives them.
    info : BundleInfo
        Gives the plane importance, the format (``info.format``) and whether JPEG planes
        are stored as RGB or YCbCr.
    qualities : sequence of int, optional
        Default: the format's (:data:`encode.codecs.QUALITIES`).
    overhead : float
        Bytes outside the plane images (``info.json``), added to every total.
    workers : int
        Plane images coded at once.
    """
    fmt = info.format
    if planes.ndim != 3 or planes.shape[2] < 3 * info.njpegs:
        raise ValueError(f"planes must be (H, W, {3 * info.njpegs}) for {info.nplanes} planes, got {planes.shape}")
    qualities = FORMAT_QUALITIES[fmt] if qualities is None else tuple(qualities)
    weights = np.zeros(planes.shape[2])
    weights[: info.nplanes] = plane_importance(info)
    keep_rgb = info.colorspace != "rgb"
    sample, factor = _sample(planes)
    units = [channels for _, channels in info.images]
    header = len(encode_plane_image(np.zeros((8, 8, len(units[0])), np.uint8), fmt, 90, keep_rgb=keep_rgb))
    nbytes = np.zeros((len(units), len(qualities)))
    distortion = np.zeros((len(units), len(qualities)))

    def one(job: tuple[int, int]) -> None:
        j, k = job
        first, last = units[j][0], units[j][-1] + 1
        pixels = np.ascontiguousarray(sample[..., first:last])
        data = encode_plane_image(pixels, fmt, qualities[k], keep_rgb=keep_rgb)
        back = decode_plane_image(data, fmt, last - first).astype(np.float32)
        error = ((back - pixels) ** 2).mean(axis=(0, 1), dtype=np.float64)
        nbytes[j, k] = header + (len(data) - header) * factor
        distortion[j, k] = float(weights[first:last] @ error)

    # Pillow releases the GIL while it codes: two at a time use both cores.
    with ThreadPoolExecutor(max_workers=workers) as pool:
        list(pool.map(one, [(j, k) for j in range(len(units)) for k in range(len(qualities))]))
    return PlaneCurves(tuple(int(q) for q in qualities), nbytes, distortion, float(overhead))


def _at_slope(curves: PlaneCurves, lam: float) -> tuple[int, ...]:
    cost = curves.nbytes + lam * curves.distortion
    return tuple(curves.qualities[int(k)] for k in np.argmin(cost, axis=1))


def choose_qualities(curves: PlaneCurves, *, target_bytes: float | None = None,
                     max_distortion: float | None = None) -> tuple[int, ...]:
    """One quality per plane image, at equal slope, for a byte budget or a distortion budget.

    With ``target_bytes``: the best rendered quality whose estimated size fits (the lowest
    qualities when nothing fits). With ``max_distortion``: the fewest bytes whose rendered mean
    squared error stays within it (the highest qualities when nothing does).
    """
    if (target_bytes is None) == (max_distortion is None):
        raise ValueError("give exactly one of target_bytes and max_distortion")
    low, high = 1e-6, 1e12  # λ: bytes per unit of squared error
    fits = ((lambda q: curves.total(q)[0] <= target_bytes) if target_bytes is not None
            else (lambda q: curves.total(q)[1] > max_distortion))
    # target_bytes: the largest λ that fits; max_distortion: the smallest λ that meets it.
    if target_bytes is not None:
        if not fits(_at_slope(curves, low)):
            return tuple(min(curves.qualities) for _ in range(curves.nbytes.shape[0]))
    elif fits(_at_slope(curves, high)):
        return tuple(max(curves.qualities) for _ in range(curves.nbytes.shape[0]))
    for _ in range(80):
        middle = np.sqrt(low * high)
        if fits(_at_slope(curves, middle)):
            low = middle
        else:
            high = middle
    if target_bytes is None:
        return _at_slope(curves, high)
    return _spend(curves, _at_slope(curves, low), target_bytes)


def _spend(curves: PlaneCurves, chosen: tuple[int, ...], target_bytes: float) -> tuple[int, ...]:
    """Spend what the budget has left on the image whose next step buys the most, in whole qualities.

    The equal-slope choice lands on measured qualities only, which can leave several per cent of
    the budget unused; this raises one image part of the way to its next measured quality.
    """
    size, _ = curves.total(chosen)
    best = None
    for j, quality in enumerate(chosen):
        higher = [q for q in curves.qualities if q > quality]
        if not higher:
            continue
        step_bytes = curves.at(j, higher[0])[0] - curves.at(j, quality)[0]
        gain = curves.at(j, quality)[1] - curves.at(j, higher[0])[1]
        if step_bytes > 0 and (best is None or gain / step_bytes > best[0]):
            best = (gain / step_bytes, j, quality, higher[0])
    if best is None:
        return chosen
    _, j, low, high = best
    raised = list(chosen)
    for quality in range(high - 1, low, -1):
        raised[j] = quality
        if curves.total(raised)[0] <= target_bytes:
            return tuple(raised)
    return chosen


#: How much in-sample PSNR the plane JPEGs may cost when no quality or target is given (dB).
DEFAULT_LOSS_DB = 0.1


@dataclass(frozen=True)
class RateChoice:
    """The quality of each plane image, how it was chosen and what it should give.

    Attributes
    ----------
    qualities : tuple of int
        One quality per plane image (the codec's own scale).
    mode : str
        ``"quality"`` (given), ``"auto"`` (at most :data:`DEFAULT_LOSS_DB` of in-sample PSNR),
        ``"target_kb"`` or ``"target_psnr"``.
    predicted : dict
        Estimated bundle kilobytes (``kb``), rendered squared error of the JPEGs (``jpeg_mse``)
        and, where known, the held-out PSNR (``held_out_psnr``: the cross-validated PSNR of the
        fit less the JPEGs' share). A target out of reach adds ``smallest_kb`` or ``best_psnr``.
    curves : PlaneCurves or None
        The measurements behind the choice (None for a given quality).
    """

    qualities: tuple[int, ...]
    mode: str
    predicted: dict
    curves: PlaneCurves | None = None

    def record(self) -> dict:
        """The JSON-ready summary that goes into ``info.json`` (``rtiflow.rate``)."""
        return {"mode": self.mode, "plane_quality": list(self.qualities),
                "predicted": {k: round(float(v), 3) for k, v in self.predicted.items()}}


def loss_distortion(light_mse, loss_db: float) -> float:
    """The rendered squared error that lowers the mean per-light PSNR by ``loss_db``.

    ``light_mse`` are the per-light squared errors of the fit before the JPEGs (0..255 units);
    an added error ``D`` lowers light ``l``'s PSNR by ``10·log10(1 + D / mse_l)``.

    Examples
    --------
    >>> round(loss_distortion([10.0, 10.0], 10 * np.log10(1.5)), 6)
    5.0
    """
    mse = np.maximum(np.asarray(light_mse, dtype=np.float64), 1e-6)
    low, high = 0.0, float(mse.max()) * 1e3
    for _ in range(100):
        middle = 0.5 * (low + high)
        if np.mean(10 * np.log10(1 + middle / mse)) > loss_db:
            high = middle
        else:
            low = middle
    return low


def _held_out(cv_psnr: float | None, distortion: float) -> dict:
    if cv_psnr is None:
        return {}
    cv_mse = 255.0**2 / 10 ** (cv_psnr / 10)
    return {"held_out_psnr": 10 * np.log10(255.0**2 / (cv_mse + distortion))}


def choose_rate(planes: np.ndarray, info: BundleInfo, *, quality: int | None = None,
                target_kb: float | None = None, target_psnr: float | None = None,
                light_mse=None, cv_psnr: float | None = None, overhead: float = 0.0) -> RateChoice:
    """Choose the plane images' qualities: given, for a size, for a PSNR, or the default budget.

    Parameters
    ----------
    planes : ndarray of shape (H, W, 3·njpegs), uint8
    info : BundleInfo
    quality : int, optional
        Every plane image at this quality (no measurement).
    target_kb : float, optional
        The bundle's size in kilobytes (1024 bytes), ``info.json`` included.
    target_psnr : float, optional
        The held-out PSNR to reach with the fewest bytes; needs ``cv_psnr``.
    light_mse : array_like, optional
        Per-light squared error of the fit before the JPEGs: the default budget
        (:data:`DEFAULT_LOSS_DB`) needs it.
    cv_psnr : float, optional
        The fit's leave-one-light-out PSNR, for the predicted held-out PSNR.
    overhead : float
        Bytes of ``info.json``.
    """
    count = len(info.images)
    if quality is not None:
        return RateChoice((int(quality),) * count, "quality", {})
    curves = measure_curves(planes, info, overhead=overhead)
    if target_kb is not None:
        mode, chosen = "target_kb", choose_qualities(curves, target_bytes=1024.0 * target_kb)
    elif target_psnr is not None:
        if cv_psnr is None:
            raise ValueError("target_psnr needs the cross-validated PSNR of the fit")
        cv_mse = 255.0**2 / 10 ** (cv_psnr / 10)
        allowed = 255.0**2 / 10 ** (target_psnr / 10) - cv_mse
        mode = "target_psnr"
        chosen = (tuple(max(curves.qualities) for _ in range(count)) if allowed <= 0
                  else choose_qualities(curves, max_distortion=allowed))
    else:
        if light_mse is None:
            raise ValueError("the default rate needs the per-light error of the fit (light_mse)")
        mode, chosen = "auto", choose_qualities(curves, max_distortion=loss_distortion(light_mse, DEFAULT_LOSS_DB))
    size, distortion = curves.total(chosen)
    predicted = {"kb": size / 1024.0, "jpeg_mse": distortion, **_held_out(cv_psnr, distortion)}
    if target_kb is not None and size > 1024.0 * target_kb * 1.03:
        predicted["smallest_kb"] = size / 1024.0  # every plane image at the lowest quality
    if target_psnr is not None and predicted.get("held_out_psnr", target_psnr) < target_psnr - 0.01:
        predicted["best_psnr"] = predicted["held_out_psnr"]
    return RateChoice(chosen, mode, predicted, curves)
