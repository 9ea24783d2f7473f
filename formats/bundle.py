"""The relight bundle schema: types, plane counts, :class:`BundleInfo` and :class:`Bundle`, their checks.

This is the one definition of what a bundle may hold; the encoder writes it, the publisher
checks it and the viewer renders it (reference ``relight-format.md`` §1). The text of
``info.json`` lives in :mod:`formats.info_json`; the plane JPEGs in :mod:`encode.bundle`.

Examples
--------
>>> jpeg_count(18), sorted(TYPES["rbf"])
(6, ['mrgb', 'mycc'])
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "TYPES",
    "PCA_TYPES",
    "QUALITY_RANGE",
    "MIN_RESOLUTION",
    "BundleInfo",
    "Bundle",
    "jpeg_count",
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

#: The limits of the other fields: JPEG quality of the planes, and the side of the octahedral
#: grid of a bilinear bundle.
QUALITY_RANGE = (1, 100)
MIN_RESOLUTION = 2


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

    @property
    def njpegs(self) -> int:
        """Get the number of plane JPEGs."""
        return jpeg_count(self.nplanes)

    @property
    def ndim(self) -> int | None:
        """Get the basis length per slot: lights (rbf), grid nodes (bilinear), else None."""
        if self.type == "rbf":
            return int(np.asarray(self.lights).reshape(-1, 3).shape[0])
        if self.type == "bilinear" and self.resolution:
            return int(self.resolution) ** 2
        return None


@dataclass
class Bundle:
    """A bundle in memory: its info and the plane bytes.

    Attributes
    ----------
    info : BundleInfo
    planes : ndarray of shape (H, W, 3·J), uint8
        Channel p is coefficient plane p (JPEG ``p // 3``, channel ``p % 3``); channels past
        ``nplanes`` are padding.
    """

    info: BundleInfo
    planes: np.ndarray


def check_info(info: BundleInfo) -> None:
    """Raise ValueError naming the first inconsistent field of ``info``.

    Examples
    --------
    >>> info = BundleInfo(type="hsh", colorspace="rgb", width=1, height=1, nplanes=18,
    ...                   scale=np.ones(18), bias=np.zeros(18), lights=np.zeros((0, 3)))
    >>> check_info(info)
    Traceback (most recent call last):
    ...
    ValueError: hsh/rgb needs 12 or 27 planes, got 18
    """
    if info.type not in TYPES:
        raise ValueError(f"unknown type {info.type!r} (expected one of {', '.join(TYPES)})")
    spaces = TYPES[info.type]
    if info.colorspace not in spaces:
        raise ValueError(
            f"colorspace {info.colorspace!r} is not valid for type {info.type!r} "
            f"(expected one of {', '.join(spaces)})"
        )
    for name in ("width", "height", "nplanes"):
        value = getattr(info, name)
        if isinstance(value, bool) or int(value) != value or value < 1:
            raise ValueError(f"{name} must be a positive integer, got {value!r}")
    counts = spaces[info.colorspace]
    if counts is not None and info.nplanes not in counts:
        raise ValueError(
            f"{info.type}/{info.colorspace} needs {' or '.join(map(str, counts))} planes, "
            f"got {info.nplanes}"
        )
    for name in ("scale", "bias"):
        array = np.asarray(getattr(info, name), dtype=np.float64)
        if array.shape != (info.nplanes,):
            raise ValueError(f"materials {name} must have {info.nplanes} entries, got {array.size}")
        if not np.all(np.isfinite(array)):
            raise ValueError(f"materials {name} must be finite")
    lights = np.asarray(info.lights, dtype=np.float64)
    if lights.ndim != 2 or lights.shape[1] != 3 or not np.all(np.isfinite(lights)):
        raise ValueError(f"lights must be finite with shape (N, 3), got shape {lights.shape}")
    if info.colorspace == "mycc":
        ycc = info.yccplanes
        if ycc is None or len(ycc) != 3 or ycc[1] != ycc[2] or min(ycc) < 0:
            raise ValueError(f"yccplanes must be [ny, nc, nc], got {ycc!r}")
        if sum(ycc) != info.nplanes or ycc[0] < ycc[1]:
            raise ValueError(f"yccplanes {list(ycc)} must sum to nplanes {info.nplanes} with ny >= nc")
    if info.type == "bilinear":
        res = info.resolution
        if res is None or isinstance(res, bool) or int(res) != res or res < MIN_RESOLUTION:
            raise ValueError(f"bilinear needs an integer resolution >= {MIN_RESOLUTION}, got {res!r}")
    if info.type == "rbf":
        if lights.shape[0] == 0:
            raise ValueError("rbf needs the lights")
        if info.sigma is not None and not (math.isfinite(info.sigma) and info.sigma > 0):
            raise ValueError(f"sigma must be a positive number, got {info.sigma!r}")
    if info.type in PCA_TYPES:
        rng = None if info.range is None else np.asarray(info.range, dtype=np.float64)
        if rng is None or rng.shape != (info.nplanes,):
            size = "none" if rng is None else rng.size
            raise ValueError(f"materials range must have {info.nplanes} entries, got {size}")
        if not np.all(np.isfinite(rng)) or np.any(rng == 0):
            raise ValueError("materials range must be finite and non-zero")
        expected = (info.nplanes + 1, info.ndim, 3)
        basis = None if info.basis is None else np.asarray(info.basis)
        if basis is None or basis.shape != expected or basis.dtype != np.uint8:
            got = "none" if basis is None else f"{basis.dtype} {basis.shape}"
            raise ValueError(f"basis must be uint8 of shape {expected}, got {got}")
    low, high = QUALITY_RANGE
    if isinstance(info.quality, bool) or int(info.quality) != info.quality or not low <= info.quality <= high:
        raise ValueError(f"quality must be an integer in {low}..{high}, got {info.quality!r}")
    if not isinstance(info.colorprofile, str):
        raise ValueError(f"colorprofile must be a string, got {info.colorprofile!r}")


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
    if not isinstance(planes, np.ndarray) or planes.dtype != np.uint8 or planes.shape != expected:
        got = f"{planes.dtype} {planes.shape}" if isinstance(planes, np.ndarray) else type(planes).__name__
        raise ValueError(f"planes must be uint8 of shape {expected}, got {got}")
