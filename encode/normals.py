"""Surface normals, albedo, mean and median images of an RTI stack, band by band, and their files.

:func:`compute_normals` decodes every image once into the encoder's disk-backed pixel stack
(:mod:`encode.stack`: uint8 sRGB, in the OS page cache, not in the process's memory), then fits
photometric stereo (:mod:`encode.photometric`) band by band of rows on ``workers`` threads, after
undoing the sRGB curve. Peak memory is the four output images and a few bands, whatever the
number of lights: 2048² pixels × 48 lights never need the stack as floats at once.
:func:`normal_maps_from_stack` does the same on a stack the caller filled (the encoder's own, so
that ``encode --normals`` decodes the images once). :func:`write_normal_maps` writes the files:

``normals.png``
    16-bit RGB, ``round(65535·(n + 1)/2)`` in the ``.lp`` frame (x to the image right, y to the
    image top, z toward the camera): a surface tilted to the right is red above one half.
``albedo.png``
    8-bit sRGB of the linear albedo, clipped to 0..1 (1: white under a light of intensity 1).
``mean.png``, ``median.png``
    8-bit, the per-channel mean (rounded) and median of the stored sRGB values over all lights
    (relight's ``-m``; its ``-M`` is the 7/8 quantile instead).

:func:`normals_to_rgb8` is the 8-bit form relight stores in a bundle (``normals.png``/``.jpg``,
``⌊255·(n + 1)/2⌋``); :func:`read_normal_map` reads any of these back as unit vectors.

Examples
--------
>>> import tempfile, pathlib, numpy as np, cv2
>>> folder = pathlib.Path(tempfile.mkdtemp())
>>> lights = np.array([[0, 0, 1], [0.6, 0, 0.8], [0, 0.6, 0.8], [-0.6, 0, 0.8], [0, -0.6, 0.8],
...                    [0.42, 0.42, 0.8]])
>>> paths = []
>>> for i, l in enumerate(lights):
...     level = np.uint8(round(255 * 0.8 * l[2]))  # a flat grey surface, stored as linear bytes
...     _ = cv2.imwrite(str(folder / f"{i}.png"), np.full((4, 5, 3), level))
...     paths.append(folder / f"{i}.png")
>>> maps = compute_normals(paths, lights, method="lsq", space="linear")
>>> normal = (maps.normals[2, 2].astype(float).round(2) + 0.0).tolist()
>>> maps.normals.shape, normal, round(float(maps.albedo[0, 0, 0]), 2)
((4, 5, 3), [0.0, 0.0, 1.0], 0.8)
>>> sorted(p.name for p in write_normal_maps(maps, folder / "out"))
['albedo.png', 'mean.png', 'median.png', 'normals.png']
>>> (read_normal_map(folder / "out" / "normals.png")[0, 0].astype(float).round(2) + 0.0).tolist()
[0.0, 0.0, 1.0]
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from encode.errors import InputError
from encode.fit import one_blas_thread
from encode.images import check_images, read_image_uint8
from encode.photometric import check_lights, check_method, fit_pixels, linear_table
from encode.stack import PixelStack, band_rows_for, run_parallel
from formats.colour import srgb_encode
from formats.durable import write_files
from formats.images import full_scale
from formats.images import read_image as read_image_file

__all__ = [
    "FILES",
    "NormalMaps",
    "compute_normals",
    "normal_maps_from_stack",
    "write_normal_maps",
    "normals_to_rgb8",
    "normals_to_rgb16",
    "read_normal_map",
]

#: The files :func:`write_normal_maps` writes, in order.
FILES = ("normals.png", "albedo.png", "mean.png", "median.png")


@dataclass(frozen=True, eq=False)
class NormalMaps:
    """What photometric stereo gives for one stack.

    Attributes
    ----------
    normals : ndarray of shape (H, W, 3), float32
        Unit normals in the ``.lp`` frame; ``(0, 0, 1)`` outside the mask and where no normal
        could be fitted (``valid`` False).
    albedo : ndarray of shape (H, W, 3), float32
        Linear RGB albedo; 0 where ``valid`` is False.
    mean : ndarray of shape (H, W, 3), uint8
        Per-channel mean of the stored (sRGB) values over the lights, rounded.
    median : ndarray of shape (H, W, 3), uint8
        Per-channel median of the stored values (for an even count, the mean of the middle two,
        rounded).
    valid : ndarray of shape (H, W), bool
        Pixels inside the mask whose normal was determined.
    method : str
        The method that ran (``"robust"`` resolved, e.g. ``"irls"``).
    """

    normals: np.ndarray
    albedo: np.ndarray
    mean: np.ndarray
    median: np.ndarray
    valid: np.ndarray
    method: str


def _check_mask(mask, height: int, width: int) -> np.ndarray | None:
    if mask is None:
        return None
    inside = np.asarray(mask)
    if inside.shape != (height, width):
        raise InputError(f"the mask is {inside.shape[1] if inside.ndim > 1 else '?'}x{inside.shape[0]} "
                         f"but the images are {width}x{height}")
    inside = inside.astype(bool)
    if not inside.any():
        raise InputError("the mask selects no pixel")
    return inside


def normal_maps_from_stack(stack: PixelStack, lights, *, method: str = "robust", mask=None,
                           stored: str = "srgb", workers: int = 2, tick=None) -> NormalMaps:
    """Fit normals and albedo to a filled :class:`~encode.stack.PixelStack`, band by band.

    Parameters
    ----------
    stack : PixelStack
        N images, one per light (uint8 RGB).
    lights : array_like of shape (N, 3)
        Light directions, ``.lp`` frame.
    method : {"robust", "lsq", "trimmed", "irls"}, optional
        See :mod:`encode.photometric`.
    mask : array_like of shape (H, W), optional
        Pixels to fit (non-zero); the others get ``(0, 0, 1)`` and albedo 0.
    stored : {"srgb", "linear"}, optional
        How the stack's bytes encode intensity: the encoder's stack holds sRGB unless its
        ``colorprofile`` is ``"RGB"``.
    workers : int, optional
        Threads, each on its own band.
    tick : callable, optional
        Called with no argument after each band.

    Returns
    -------
    NormalMaps

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> lights = np.array([[0, 0, 1], [0.6, 0, 0.8], [0, 0.6, 0.8], [-0.6, 0, 0.8]])
    >>> with PixelStack(tempfile.mkdtemp(), count=4, height=2, width=3, band_rows=1) as stack:
    ...     for i, l in enumerate(lights):
    ...         stack.write_image(i, np.full((2, 3, 3), round(200 * l[2]), np.uint8))
    ...     maps = normal_maps_from_stack(stack, lights, method="lsq", stored="linear")
    >>> (maps.normals[1, 1].astype(float).round(3) + 0.0).tolist(), bool(maps.valid.all())
    ([0.0, 0.0, 1.0], True)
    """
    run = check_method(method)
    ell = check_lights(lights, stack.count, method=method)
    h, w = stack.height, stack.width
    inside = _check_mask(mask, h, w)
    table = linear_table(stored)
    normals = np.empty((h, w, 3), np.float32)
    normals[:] = (0.0, 0.0, 1.0)
    albedo = np.zeros((h, w, 3), np.float32)
    mean = np.empty((h, w, 3), np.uint8)
    median = np.empty((h, w, 3), np.uint8)
    valid = np.zeros((h, w), bool)
    local = threading.local()

    def band(index: int) -> None:
        r0, r1 = stack.bands[index]
        local.data = raw = stack.read_band(index, getattr(local, "data", None))  # (N, 3, P) uint8
        npix = (r1 - r0) * w
        mean[r0:r1] = np.rint(raw.mean(axis=0, dtype=np.float32)).astype(np.uint8).T.reshape(r1 - r0, w, 3)
        middle = np.rint(np.median(raw, axis=0)).astype(np.uint8)
        median[r0:r1] = middle.T.reshape(r1 - r0, w, 3)
        pick = None if inside is None else np.flatnonzero(inside[r0:r1].reshape(-1))
        if pick is not None and pick.size == 0:
            return
        samples = table[raw if pick is None else raw[:, :, pick]]
        fit = fit_pixels(samples, ell, method=run)
        for target, values in ((normals, fit.normals), (albedo, fit.albedo), (valid, fit.valid)):
            flat = target[r0:r1].reshape(npix, *target.shape[2:])
            if pick is None:
                flat[:] = values
            else:
                flat[pick] = values

    one_blas_thread()  # the workers are the parallelism (as in the encoder)
    run_parallel(band, len(stack.bands), workers, tick)
    return NormalMaps(normals, albedo, mean, median, valid, run)


def compute_normals(paths, lights, *, method: str = "robust", mask=None, space: str = "auto",
                    workers: int = 2, progress=None, tmp_dir=None, band_bytes: int = 4 << 20) -> NormalMaps:
    """Decode a stack of images and fit its normals, albedo, mean and median images.

    Parameters
    ----------
    paths : sequence of path-like
        One image per light (JPEG, PNG, TIFF; 8 or 16 bit, colour or grey), one size.
    lights : array_like of shape (N, 3)
        Light directions in the ``.lp`` frame (x right, y up, z toward the camera).
    method : {"robust", "lsq", "trimmed", "irls"}, optional
        ``"lsq"``: plain least squares; ``"robust"`` (default): the robust method that measured
        best (:data:`encode.photometric.ROBUST`).
    mask : array_like of shape (H, W), optional
        Pixels to fit (non-zero).
    space : {"auto", "srgb", "linear"}, optional
        How the files encode intensity (as :func:`encode.images.read_image`: 8-bit is sRGB,
        16-bit and float are linear). They are held as 8-bit sRGB and linearised per band.
    workers : int, optional
        Threads for decoding and fitting.
    progress : callable, optional
        ``progress(done, total)`` after each decoded image and each fitted band.
    tmp_dir : path-like, optional
        Where the temporary pixel stack goes (default: the system's temporary folder).
    band_bytes : int, optional
        Size of one band of the stack (N × rows × width × 3 bytes); each worker holds about 25
        times that while it fits.

    Returns
    -------
    NormalMaps

    Raises
    ------
    InputError
        Images that cannot be read or differ in size, lights that do not match them or cannot
        determine a normal, a mask of another size or an empty one.
    OptionError
        An unknown ``method``.
    """
    check_method(method)
    paths = [Path(p) for p in paths]
    ell = check_lights(lights, len(paths), method=method)
    header = check_images(paths)
    height, width = header.height, header.width
    inside = _check_mask(mask, height, width)
    band_rows = band_rows_for(width, len(paths), band_bytes=band_bytes)
    stack = PixelStack(tmp_dir, count=len(paths), height=height, width=width, band_rows=band_rows)
    total = len(paths) + len(stack.bands)
    done = [0]
    lock = threading.Lock()

    def tick() -> None:
        with lock:
            done[0] += 1
            if progress is not None:
                progress(done[0], total)

    try:
        def load(slot: int) -> None:
            path = paths[slot]
            image = read_image_uint8(path, space=space, profile="sRGB", bgr=True)
            if image.shape[:2] != (height, width):
                raise InputError(f"{path}: decodes to {image.shape[1]}x{image.shape[0]}, expected {width}x{height}")
            stack.write_image(slot, image, bgr=True)

        run_parallel(load, len(paths), workers, tick)
        return normal_maps_from_stack(stack, ell, method=method, mask=inside, stored="srgb", workers=workers,
                                      tick=tick)
    finally:
        stack.close()


def _encode(normals, top: float, rounding, dtype) -> np.ndarray:
    """``rounding(top·(n + 1)/2)`` as ``dtype``, a million vectors at a time (no full float64 copy)."""
    n = np.asarray(normals)
    flat = n.reshape(-1, n.shape[-1]) if n.ndim else n.reshape(1, 1)
    out = np.empty(flat.shape, dtype)
    for p0 in range(0, flat.shape[0], 1 << 20):
        part = flat[p0 : p0 + (1 << 20)].astype(np.float64)
        out[p0 : p0 + (1 << 20)] = rounding(np.clip((part + 1.0) * 0.5, 0.0, 1.0) * top)
    return out.reshape(n.shape)


def normals_to_rgb16(normals) -> np.ndarray:
    """Encode unit normals as 16-bit RGB, ``round(65535·(n + 1)/2)``.

    Examples
    --------
    >>> normals_to_rgb16([[[0.0, 0.0, 1.0], [-1.0, 0.6, 0.8]]]).tolist()
    [[[32768, 32768, 65535], [0, 52428, 58982]]]
    """
    return _encode(normals, 65535.0, np.rint, np.uint16)


def normals_to_rgb8(normals) -> np.ndarray:
    """Encode unit normals as relight stores them in a bundle: ``⌊255·(n + 1)/2⌋``, 8-bit RGB.

    This is the ``normals.png`` of ``relight-cli -n`` (and OpenLIME's ``normals`` raster): one
    pixel per image pixel, rows top to bottom, components in the ``.lp`` frame.

    Examples
    --------
    >>> normals_to_rgb8([[[0.0, 0.0, 1.0], [-1.0, 0.6, 0.8]]]).tolist()
    [[[127, 127, 255], [0, 204, 229]]]
    """
    return _encode(normals, 255.0, np.floor, np.uint8)


def read_normal_map(path) -> np.ndarray:
    """Read a normal map (8- or 16-bit RGB, ``(n + 1)/2``) as unit float32 vectors (H, W, 3).

    A pixel that decodes to a zero vector becomes ``(0, 0, 1)``.

    Raises
    ------
    InputError
        The file is missing or cannot be decoded.
    """
    image = read_image_file(Path(path), channels="rgb", error=InputError)
    n = image.astype(np.float64) / full_scale(image.dtype) * 2.0 - 1.0
    length = np.linalg.norm(n, axis=-1, keepdims=True)
    flat = np.array([0.0, 0.0, 1.0])
    return np.where(length > 1e-6, n / np.where(length > 1e-6, length, 1.0), flat).astype(np.float32)


def _png(rgb: np.ndarray, path: Path) -> bytes:
    ok, data = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
    if not ok:  # pragma: no cover - OpenCV encodes any uint8/uint16 3-channel array
        raise InputError(f"{path}: cannot encode the PNG")
    return data.tobytes()


def _srgb8(linear: np.ndarray) -> np.ndarray:
    out = np.empty(linear.shape, np.uint8)
    for r0 in range(0, linear.shape[0], 256):
        band = np.clip(linear[r0 : r0 + 256].astype(np.float64), 0.0, 1.0)
        out[r0 : r0 + 256] = np.rint(srgb_encode(band) * 255.0)
    return out


def write_normal_maps(maps: NormalMaps, out_dir) -> list[Path]:
    """Write ``normals.png`` (16-bit), ``albedo.png``, ``mean.png`` and ``median.png`` into ``out_dir``.

    The folder is created if needed; the four files are staged first and then renamed into place
    (:func:`formats.durable.write_files`), replacing files of those names and nothing else.

    Returns
    -------
    list of Path
        The files, in the order of :data:`FILES`.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    images = (normals_to_rgb16(maps.normals), _srgb8(maps.albedo), maps.mean, maps.median)
    return write_files((out / name, _png(image, out / name)) for name, image in zip(FILES, images))
