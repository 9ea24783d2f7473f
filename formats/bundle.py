"""The relight bundle schema: types, plane counts, :class:`BundleInfo` and :class:`Bundle`, their checks.

This is the one definition of what a bundle may hold; the encoder writes it, the publisher
checks it and the viewer renders it (reference ``relight-format.md`` §1). The text of
``info.json`` lives in :mod:`formats.info_json`; the plane JPEGs in :mod:`encode.bundle`.

Examples
--------
>>> jpeg_count(18), sorted(TYPES["rbf"])
(6, ['mrgb', 'mycc'])
>>> info = BundleInfo(type="ptm", colorspace="rgb", width=1, height=1, nplanes=9, format="avif",
...                   scale=np.ones(9), bias=np.zeros(9), lights=np.zeros((0, 3)))
>>> plane_images(info)[:2]
[('plane_0_0.avif', (0,)), ('plane_0_1.avif', (1,))]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from formats.planefile import PlaneFile

__all__ = [
    "TYPES",
    "PCA_TYPES",
    "COLORPROFILES",
    "QUALITY_RANGE",
    "MIN_RESOLUTION",
    "MAX_RESOLUTION",
    "MAX_SIDE",
    "MAX_PLANES",
    "MAX_COEFFICIENT",
    "RANGE_LIMITS",
    "MAX_LIGHT",
    "MAX_PIXEL_SIZE_MM",
    "BundleInfo",
    "Bundle",
    "PLANE_FORMATS",
    "CODECS",
    "MONO_FORMATS",
    "MAX_WEBP_SIDE",
    "NORMALS_FILE",
    "jpeg_count",
    "plane_images",
    "check_info",
    "check_planes",
]

#: Bundle types rtiflow reads, renders and publishes, with their colorspaces and plane counts
#: (``None``: any count). Legacy ``ycc`` (yptm/yhsh) is not among them (reference §2.8).
TYPES = {
    "ptm": {"rgb": (9, 18), "lrgb": (6, 9)},
    "hsh": {"rgb": (12, 27), "lrgb": (7, 12)},
    "sh": {"rgb": (12, 27)},
    "rbf": {"mrgb": None, "mycc": None},
    "bilinear": {"mrgb": None, "mycc": None},
}
PCA_TYPES = ("rbf", "bilinear")

#: ``colorprofile`` values: display-referred sRGB planes, linear ``RGB`` (relight-cli's
#: default), Display ``P3`` (RelightLab) — the three relight's writer emits.
COLORPROFILES = ("sRGB", "RGB", "P3")

#: The limits of every number a bundle holds, checked by :func:`check_info` (and so by every
#: reader of ``info.json``: relight, evaluate, publish, the encoder's own read-back).
#:
#: - ``QUALITY_RANGE``: JPEG quality of the planes.
#: - ``MIN_RESOLUTION``, ``MAX_RESOLUTION``: the side of a bilinear bundle's octahedral grid
#:   (relight takes 3..20; 64 is 4096 basis nodes).
#: - ``MAX_SIDE``: width and height, the largest side a JPEG plane can have. Their product is
#:   also held to :func:`formats.images.max_pixels` when ``info.json`` is read.
#: - ``MAX_PLANES``: coefficient planes (relight's tools write at most 27, rtiflow 36).
#: - ``MAX_COEFFICIENT``: how far, in 0..255 units, a decoded coefficient may reach:
#:   ``(q − 255·bias)·scale`` for q = 0 and 255 (the plane's ``lo`` and ``hi``) must stay
#:   within ±1e6, 4000 times full white. Real planes span a few thousand at most; past this a
#:   render overflows or is all black. ``scale`` and ``bias`` are not bounded one by one: a
#:   near-constant plane has a tiny scale and a huge bias (``lo/(hi − lo)``), and is fine.
#: - ``RANGE_LIMITS``: ``range``, the PCA basis multipliers ``127/max|e|`` of unit vectors,
#:   so 127 and up in relight's writer (rtiflow writes 1 for an all-zero vector); below 1 the
#:   basis would decode to entries no unit vector has.
#: - ``MAX_LIGHT``: the largest light coordinate (unit directions, or positions in image
#:   widths or mm for 3D lights); every light must also be non-zero.
#: - ``MAX_PIXEL_SIZE_MM``: ``pixelSizeInMM``, millimetres per pixel (0 or absent: unknown).
QUALITY_RANGE = (1, 100)
MIN_RESOLUTION = 2
MAX_RESOLUTION = 64
MAX_SIDE = 65535
MAX_PLANES = 60
MAX_COEFFICIENT = 1e6
RANGE_LIMITS = (1.0, 1e6)
MAX_LIGHT = 1e6
MAX_PIXEL_SIZE_MM = 1000.0


#: How the coefficient planes are stored, by ``info.json``'s ``format`` (the file suffix):
#:
#: - ``jpg``: relight's layout, three planes per RGB JPEG ``plane_J.jpg`` (channel ``p % 3`` of
#:   ``plane_{p // 3}``), 4:4:4. The only one OpenLIME and relight read.
#: - ``webp``, ``avif``: rtiflow's viewer only. One greyscale image per coefficient plane,
#:   ``plane_J_C.avif`` holding channel ``C`` of relight's ``plane_J`` (so plane ``3J + C``).
#:   Neither codec keeps three unrelated planes apart in one colour image (lossy WebP is 4:2:0
#:   only, and Pillow's AVIF mixes R, G and B into YCbCr); a greyscale image is coded as luma
#:   alone, exactly, and gets its own quality from the rate control.
PLANE_FORMATS = ("jpg", "webp", "avif")
#: The formats with one greyscale image per plane.
MONO_FORMATS = ("webp", "avif")
#: ``--codec`` names and the ``format`` each writes.
CODECS = {"jpeg": "jpg", "webp": "webp", "avif": "avif"}
#: The largest side of a WebP image (the format's 14-bit size fields).
MAX_WEBP_SIDE = 16383


def jpeg_count(nplanes: int) -> int:
    """Return the number of plane JPEGs for ``nplanes`` coefficient planes, ``⌈nplanes/3⌉``.

    Examples
    --------
    >>> jpeg_count(18), jpeg_count(7)
    (6, 3)
    """
    return (int(nplanes) + 2) // 3


@dataclass
class BundleInfo:
    """The contents of a bundle's ``info.json``, decoded.

    Attributes
    ----------
    type : str
        ``"ptm"``, ``"hsh"``, ``"sh"``, ``"rbf"`` or ``"bilinear"``.
    colorspace : str
        ``"rgb"``, ``"lrgb"`` (PTM/HSH), ``"mrgb"`` or ``"mycc"`` (RBF/BILINEAR).
    width, height : int
        Image size in pixels.
    nplanes : int
        Number of coefficient planes (``ny + 2·nc`` for mycc).
    scale, bias : ndarray of shape (nplanes,)
        Per-plane dequantisation, ``v = (q − 255·bias)·scale`` in 0..255 units.
    lights : ndarray of shape (N, 3)
        The lights as written in ``info.json`` (needed by rbf; kept for every type).
    range : ndarray of shape (nplanes,) or None
        Basis multipliers (mrgb/mycc).
    basis : ndarray of shape (nplanes + 1, ndim, 3), uint8, or None
        Mean (slot 0) and basis bytes (rbf: ndim = N lights; bilinear: ndim = resolution²).
    sigma : float or None
        RBF kernel width.
    resolution : int or None
        Octahedral grid side (bilinear).
    yccplanes : tuple of int or None
        ``(ny, nc, nc)`` for mycc.
    quality : int
        JPEG quality of the planes.
    colorprofile : str
        ``"sRGB"`` (display-referred planes) or ``"RGB"`` (linear); ``"P3"`` is read too.
    extra : dict
        rtiflow's own keys, stored under ``"rtiflow"`` in ``info.json``.
    pixel_size_mm : float or None
        ``pixelSizeInMM``, when known.
    format : str
        How the planes are stored: ``"jpg"`` (relight's three planes per JPEG), ``"webp"`` or
        ``"avif"`` (one greyscale image per plane): :data:`PLANE_FORMATS`.
    """

    type: str
    colorspace: str
    width: int
    height: int
    nplanes: int
    scale: np.ndarray
    bias: np.ndarray
    lights: np.ndarray
    range: np.ndarray | None = None
    basis: np.ndarray | None = None
    sigma: float | None = None
    resolution: int | None = None
    yccplanes: tuple[int, int, int] | None = None
    quality: int = 95
    colorprofile: str = "sRGB"
    extra: dict = field(default_factory=dict)
    pixel_size_mm: float | None = None
    format: str = "jpg"

    @property
    def njpegs(self) -> int:
        """Get the number of plane JPEGs."""
        return jpeg_count(self.nplanes)

    @property
    def images(self) -> list[tuple[str, tuple[int, ...]]]:
        """Get the plane image files and the coefficient planes each holds (:func:`plane_images`)."""
        return plane_images(self)

    @property
    def ndim(self) -> int | None:
        """Get the basis length per slot: lights (rbf), grid nodes (bilinear), else None."""
        if self.type == "rbf":
            return int(np.asarray(self.lights).reshape(-1, 3).shape[0])
        if self.type == "bilinear" and self.resolution:
            return int(self.resolution) ** 2
        return None


def plane_images(info: BundleInfo) -> list[tuple[str, tuple[int, ...]]]:
    """Return each plane image's file name and the channels of :attr:`Bundle.planes` it holds.

    ``jpg``: ``plane_J.jpg`` holds channels ``3J, 3J+1, 3J+2`` (padding past ``nplanes``
    included). ``webp``/``avif``: ``plane_J_C.<format>`` holds channel ``3J + C``, one file per
    coefficient plane (:data:`PLANE_FORMATS`).

    Examples
    --------
    >>> info = BundleInfo(type="ptm", colorspace="lrgb", width=1, height=1, nplanes=6,
    ...                   scale=np.ones(6), bias=np.zeros(6), lights=np.zeros((0, 3)))
    >>> plane_images(info)
    [('plane_0.jpg', (0, 1, 2)), ('plane_1.jpg', (3, 4, 5))]
    """
    if info.format in MONO_FORMATS:
        return [(f"plane_{p // 3}_{p % 3}.{info.format}", (p,)) for p in range(int(info.nplanes))]
    return [(f"plane_{j}.jpg", (3 * j, 3 * j + 1, 3 * j + 2)) for j in range(jpeg_count(info.nplanes))]


#: The normals image a bundle may carry, relight-cli's name and encoding: 8-bit RGB PNG,
#: ``⌊255·(n + 1)/2⌋`` of the unit normal in the ``.lp`` frame (x right, y up, z to the camera).
NORMALS_FILE = "normals.png"


@dataclass
class Bundle:
    """A bundle in memory: its info, the plane bytes and, optionally, its normals image.

    Attributes
    ----------
    info : BundleInfo
    planes : ndarray or formats.planefile.PlaneFile of shape (H, W, 3·J), uint8
        Channel p is coefficient plane p (JPEG ``p // 3``, channel ``p % 3``); channels past
        ``nplanes`` are padding.
    normals : ndarray of shape (H, W, 3), uint8, or None
        The bytes of :data:`NORMALS_FILE`, when the bundle has one.
    """

    info: BundleInfo
    planes: np.ndarray
    normals: np.ndarray | None = None


def _is_integer(value) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return False
    if isinstance(value, (int, np.integer)):
        return True
    return isinstance(value, (float, np.floating)) and math.isfinite(value) and value == int(value)


def _show(value) -> str:
    """A number as a message shows it: short, even when it has 300 digits."""
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool) and abs(int(value)) >= 10**15:
        return f"{float(value):.6g}"
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.6g}"
    return repr(value)


def _check_integer(name: str, value, low: int, high: int, why: str = "") -> None:
    if not _is_integer(value) or value < 1 <= low:
        raise ValueError(f"{name} must be a positive integer, got {_show(value)}")
    if not low <= value <= high:
        raise ValueError(f"{name} must be an integer from {low} to {high}{why}, got {_show(value)}")


def _numbers(name: str, values, count: int, *, what: str = "materials") -> np.ndarray:
    try:
        array = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{what} {name} must be a list of numbers") from None
    if array.shape != (count,):
        raise ValueError(f"{what} {name} must have {count} entries, got {array.size}")
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        raise ValueError(f"materials[0].{name}[{bad[0]}] must be a finite number, got {_show(array[bad[0]])}")
    return array


def _check_planes(scale: np.ndarray, bias: np.ndarray) -> None:
    zero = np.flatnonzero(scale == 0)
    if zero.size:
        raise ValueError(f"materials[0].scale[{zero[0]}] must not be 0 (every plane has a range)")
    with np.errstate(over="ignore", invalid="ignore"):
        lo = -255.0 * bias * scale + 0.0  # + 0.0: no "-0" in a message
        hi = 255.0 * (1.0 - bias) * scale + 0.0
    reach = np.fmax(np.abs(lo), np.abs(hi))
    bad = np.flatnonzero(~(reach <= MAX_COEFFICIENT))
    if bad.size:
        p = bad[0]
        raise ValueError(
            f"materials[0].scale[{p}] = {_show(scale[p])} with bias[{p}] = {_show(bias[p])} decodes plane {p} "
            f"to {_show(lo[p])}..{_show(hi[p])}, beyond the ±{MAX_COEFFICIENT:g} a coefficient may reach "
            "(0..255 units)"
        )


def _check_lights(lights) -> np.ndarray:
    try:
        array = np.asarray(lights, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise ValueError("lights must be a list of numbers") from None
    if array.ndim != 2 or array.shape[1] != 3:
        raise ValueError(f"lights must be finite with shape (N, 3), got shape {array.shape}")
    flat = array.ravel()
    bad = np.flatnonzero(~(np.abs(flat) <= MAX_LIGHT))
    if bad.size:
        raise ValueError(f"lights[{bad[0]}] must be a finite number within ±{MAX_LIGHT:g}, got {_show(flat[bad[0]])}")
    zero = np.flatnonzero(~np.any(array != 0, axis=1))
    if zero.size:
        i = zero[0]
        raise ValueError(f"lights[{3 * i}..{3 * i + 2}] (light {i}) is the zero vector: a light has a direction")
    return array


def check_info(info: BundleInfo, *, basis: bool = True) -> None:
    """Raise ValueError naming the first inconsistent or out-of-range field of ``info``.

    The messages name the field as ``info.json`` spells it (``materials[0].scale[3]``); the
    limits are this module's constants. ``basis=False`` leaves out the PCA basis array (a
    reader checks the rest before it reads the basis, whose size the rest decides).

    Examples
    --------
    >>> info = BundleInfo(type="hsh", colorspace="rgb", width=1, height=1, nplanes=18,
    ...                   scale=np.ones(18), bias=np.zeros(18), lights=np.zeros((0, 3)))
    >>> check_info(info)
    Traceback (most recent call last):
    ...
    ValueError: hsh/rgb needs 12 or 27 planes, got 18
    >>> info.nplanes, info.scale, info.bias = 27, np.ones(27), np.zeros(27)
    >>> info.scale[3] = 1e308
    >>> check_info(info)
    Traceback (most recent call last):
    ...
    ValueError: materials[0].scale[3] = 1e+308 with bias[3] = 0 decodes plane 3 to 0..inf, beyond the ±1e+06 a coefficient may reach (0..255 units)
    """
    if not isinstance(info.type, str) or info.type not in TYPES:
        raise ValueError(f"unknown type {info.type!r} (expected one of {', '.join(TYPES)})")
    if not isinstance(info.format, str) or info.format not in PLANE_FORMATS:
        raise ValueError(f"format {_show(info.format)} is not a plane format (expected one of {', '.join(PLANE_FORMATS)})")
    if info.format == "webp" and _is_integer(info.width) and _is_integer(info.height) and \
            max(info.width, info.height) > MAX_WEBP_SIDE:
        raise ValueError(f"a webp bundle is at most {MAX_WEBP_SIDE} pixels a side, got {info.width}x{info.height}")
    spaces = TYPES[info.type]
    if not isinstance(info.colorspace, str) or info.colorspace not in spaces:
        raise ValueError(
            f"colorspace {info.colorspace!r} is not valid for type {info.type!r} "
            f"(expected one of {', '.join(spaces)})"
        )
    for name in ("width", "height"):
        _check_integer(name, getattr(info, name), 1, MAX_SIDE, " (the largest side of a JPEG plane)")
    _check_integer("nplanes", info.nplanes, 1, MAX_PLANES)
    counts = spaces[info.colorspace]
    if counts is not None and info.nplanes not in counts:
        raise ValueError(
            f"{info.type}/{info.colorspace} needs {' or '.join(map(str, counts))} planes, "
            f"got {info.nplanes}"
        )
    scale = _numbers("scale", info.scale, info.nplanes)
    bias = _numbers("bias", info.bias, info.nplanes)
    _check_planes(scale, bias)
    lights = _check_lights(info.lights)
    if info.colorspace == "mycc":
        ycc = info.yccplanes
        if (ycc is None or len(ycc) != 3 or not all(_is_integer(v) for v in ycc) or ycc[1] != ycc[2]
                or min(ycc) < 0):
            raise ValueError(f"yccplanes must be [ny, nc, nc], got {ycc!r}")
        if sum(ycc) != info.nplanes or ycc[0] < ycc[1]:
            raise ValueError(f"yccplanes {list(ycc)} must sum to nplanes {info.nplanes} with ny >= nc")
    if info.type == "bilinear":
        res = info.resolution
        if res is None or not _is_integer(res) or not MIN_RESOLUTION <= res <= MAX_RESOLUTION:
            raise ValueError(f"bilinear needs an integer resolution from {MIN_RESOLUTION} to {MAX_RESOLUTION}, "
                             f"got {_show(res)}")
    if info.type == "rbf":
        if lights.shape[0] == 0:
            raise ValueError("rbf needs the lights")
        sigma = info.sigma
        if sigma is not None and (isinstance(sigma, bool) or not isinstance(sigma, (int, float, np.number))
                                  or not (math.isfinite(sigma) and sigma > 0)):
            raise ValueError(f"sigma must be a positive number, got {_show(sigma)}")
    if info.type in PCA_TYPES:
        if info.range is None:
            raise ValueError(f"materials range must have {info.nplanes} entries, got none")
        rng = _numbers("range", info.range, info.nplanes)
        low, high = RANGE_LIMITS
        bad = np.flatnonzero(~((rng >= low) & (rng <= high)))
        if bad.size:
            raise ValueError(f"materials[0].range[{bad[0]}] must be a number from {low:g} to {high:g} "
                             f"(127/max|e| of a unit basis vector), got {_show(rng[bad[0]])}")
        expected = (info.nplanes + 1, info.ndim, 3)
        array = None if info.basis is None else np.asarray(info.basis)
        if basis and (array is None or array.shape != expected or array.dtype != np.uint8):
            got = "none" if array is None else f"{array.dtype} {array.shape}"
            raise ValueError(f"basis must be uint8 of shape {expected}, got {got}")
    low, high = QUALITY_RANGE
    if not _is_integer(info.quality) or not low <= info.quality <= high:
        raise ValueError(f"quality must be an integer in {low}..{high}, got {_show(info.quality)}")
    if info.colorprofile not in COLORPROFILES:
        raise ValueError(f"colorprofile must be one of {', '.join(COLORPROFILES)}, got {info.colorprofile!r}")
    size = info.pixel_size_mm
    if size is not None and (isinstance(size, bool) or not isinstance(size, (int, float, np.number))
                             or not 0 < size <= MAX_PIXEL_SIZE_MM):
        raise ValueError(f"pixelSizeInMM must be a positive number of millimetres per pixel up to "
                         f"{MAX_PIXEL_SIZE_MM:g}, got {_show(size)}")


def check_planes(bundle: Bundle) -> None:
    """Raise ValueError unless ``bundle.planes`` is uint8 of shape (height, width, 3·njpegs).

    Examples
    --------
    >>> info = BundleInfo(type="ptm", colorspace="rgb", width=2, height=1, nplanes=9,
    ...                   scale=np.ones(9), bias=np.zeros(9), lights=np.zeros((0, 3)))
    >>> check_planes(Bundle(info, np.zeros((1, 2, 9), np.uint8)))
    """
    info = bundle.info
    planes = bundle.planes
    expected = (info.height, info.width, 3 * info.njpegs)
    if not isinstance(planes, (np.ndarray, PlaneFile)) or planes.dtype != np.uint8 or planes.shape != expected:
        got = f"{planes.dtype} {planes.shape}" if isinstance(planes, (np.ndarray, PlaneFile)) else type(planes).__name__
        raise ValueError(f"planes must be uint8 of shape {expected}, got {got}")
    normals = bundle.normals
    if normals is not None and (not isinstance(normals, np.ndarray) or normals.dtype != np.uint8
                                or normals.shape != (info.height, info.width, 3)):
        got = f"{normals.dtype} {normals.shape}" if isinstance(normals, np.ndarray) else type(normals).__name__
        raise ValueError(f"normals must be uint8 of shape {(info.height, info.width, 3)}, got {got}")
