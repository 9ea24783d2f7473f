"""Reading and writing relight-format web bundles (``info.json`` + ``plane_N.jpg``).

The writer follows relight's current layout (reference ``relight-format.md`` §1): the basis inline
in ``info.json``, one ``materials`` entry with per-plane ``scale``/``bias`` (and ``range`` for the
PCA types), keys in relight's order, and coefficient planes three per JPEG, stored as RGB 4:4:4
JPEGs (Adobe transform 0, no chroma subsampling, no ICC profile, no EXIF). Writing is atomic: the
bundle is built in a temporary folder beside the target and renamed into place.

The reader takes any relight bundle, including the reference tool's older ones (one shared
``scale``, ``sigma`` on every type, no ``quality``/``colorprofile``, the basis in
``materials.bin``).

Examples
--------
>>> import tempfile, pathlib
>>> import numpy as np
>>> info = BundleInfo(type="ptm", colorspace="rgb", width=4, height=2, nplanes=9,
...                   scale=np.ones(9), bias=np.zeros(9), lights=np.array([[0.0, 0.0, 1.0]]))
>>> planes = np.full((2, 4, 9), 128, np.uint8)
>>> out = write_bundle(pathlib.Path(tempfile.mkdtemp()) / "coin", Bundle(info, planes))
>>> sorted(p.name for p in out.iterdir())
['info.json', 'plane_0.jpg', 'plane_1.jpg', 'plane_2.jpg']
>>> back = read_bundle(out)
>>> back.info.type, back.planes.shape, int(back.planes[0, 0, 0])
('ptm', (2, 4, 9), 128)
"""

from __future__ import annotations

import json
import math
import os
import secrets
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image

from encode.errors import BundleError

__all__ = ["BundleInfo", "Bundle", "write_bundle", "read_bundle", "read_info", "jpeg_count"]

#: Bundle types this package reads and renders, with their colorspaces and plane counts
#: (``None``: any count).
TYPES = {
    "ptm": {"rgb": (9, 18), "lrgb": (6, 9)},
    "hsh": {"rgb": (12, 27), "lrgb": (7, 12)},
    "sh": {"rgb": (12, 27)},
    "rbf": {"mrgb": None, "mycc": None},
    "bilinear": {"mrgb": None, "mycc": None},
}
PCA_TYPES = ("rbf", "bilinear")
COLORPROFILES = ("sRGB", "RGB", "P3")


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


# --------------------------------------------------------------------------- validation


def _check_info(info: BundleInfo) -> None:
    """Raise ValueError naming the first inconsistent field of ``info``."""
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
        if res is None or isinstance(res, bool) or int(res) != res or res < 2:
            raise ValueError(f"bilinear needs an integer resolution >= 2, got {res!r}")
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
    if isinstance(info.quality, bool) or int(info.quality) != info.quality or not 1 <= info.quality <= 100:
        raise ValueError(f"quality must be an integer in 1..100, got {info.quality!r}")
    if not isinstance(info.colorprofile, str):
        raise ValueError(f"colorprofile must be a string, got {info.colorprofile!r}")


def _check_planes(bundle: Bundle) -> None:
    info = bundle.info
    planes = bundle.planes
    expected = (info.height, info.width, 3 * info.njpegs)
    if not isinstance(planes, np.ndarray) or planes.dtype != np.uint8 or planes.shape != expected:
        got = f"{planes.dtype} {planes.shape}" if isinstance(planes, np.ndarray) else type(planes).__name__
        raise ValueError(f"planes must be uint8 of shape {expected}, got {got}")


# --------------------------------------------------------------------------- writing


def _num(value) -> str:
    """Format a float with the shortest text that reads back exactly."""
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"cannot write the non-finite number {number!r} to info.json")
    if number == int(number) and abs(number) < 1e15:
        return str(int(number))
    return repr(number)


def _num_list(values) -> str:
    return ",".join(_num(v) for v in np.asarray(values, dtype=np.float64).ravel())


def _jsonable(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"info.extra holds a {type(value).__name__}, which JSON cannot store")


def format_info(info: BundleInfo) -> str:
    """Return the text of ``info.json`` for ``info``, laid out as relight writes it.

    Examples
    --------
    >>> info = BundleInfo(type="ptm", colorspace="rgb", width=2, height=1, nplanes=9,
    ...                   scale=np.full(9, 0.5), bias=np.zeros(9), lights=np.zeros((0, 3)))
    >>> print(format_info(info).splitlines()[3])
    "type":"ptm",
    """
    _check_info(info)
    out = ["{", f'"width": {int(info.width)}, "height": {int(info.height)},', '"format": "jpg",']
    if info.pixel_size_mm:
        out.append(f'"pixelSizeInMM": {_num(info.pixel_size_mm)},')
    out.append(f'"type":"{info.type}",')
    if info.type == "bilinear":
        out.append(f'"resolution": {int(info.resolution)},')
    out.append(f'"colorspace":"{info.colorspace}",')
    if info.type == "rbf" and info.sigma is not None:
        out.append(f'"sigma": {_num(info.sigma)},')
    lights = np.asarray(info.lights, dtype=np.float64)
    if lights.size:
        out.append(f'"lights": [{", ".join(_num(v) for v in lights.ravel())}],')
    if info.colorspace == "mycc":
        out.append(f'"yccplanes": [{", ".join(str(int(v)) for v in info.yccplanes)}],')
    else:
        out.append(f'"nplanes": {int(info.nplanes)},')
    out.append(f'"quality": {int(info.quality)},')
    out.append(f'"colorprofile": {json.dumps(info.colorprofile)},')
    if info.type in PCA_TYPES:
        flat = np.asarray(info.basis, dtype=np.uint8).ravel().tolist()
        lines = [",".join(map(str, flat[i : i + 80])) for i in range(0, len(flat), 80)]
        out.append('"basis": [\n' + ",\n".join(lines) + "],")
    material = []
    if info.type in PCA_TYPES:
        material.append(f' "range": [{_num_list(info.range)}]')
    material.append(f' "scale": [{_num_list(info.scale)}]')
    material.append(f' "bias": [{_num_list(info.bias)}] }}')
    out.append('"materials": [\n{\n' + ",\n".join(material) + "\n]" + ("," if info.extra else ""))
    if info.extra:
        out.append('"rtiflow": ' + json.dumps(info.extra, default=_jsonable, allow_nan=False))
    out.append("}")
    return "\n".join(out) + "\n"


def _save_jpeg(path: Path, rgb: np.ndarray, quality: int) -> None:
    # keep_rgb: store R, G, B as they are (Adobe transform 0) instead of converting to YCbCr;
    # subsampling=0: 4:4:4. No icc_profile and no exif are passed, so none are written.
    Image.fromarray(np.ascontiguousarray(rgb)).save(
        path, format="JPEG", quality=int(quality), subsampling=0, optimize=True, keep_rgb=True
    )


def write_bundle(path, bundle: Bundle, *, overwrite: bool = False) -> Path:
    """Write ``bundle`` to the folder ``path`` atomically and return the folder.

    The files are written into a temporary folder beside ``path`` and renamed into place, so a
    failure never leaves a partial bundle; an existing folder is replaced only with
    ``overwrite=True`` (and then only once the new bundle is complete).

    Parameters
    ----------
    path : str or Path
        The bundle folder to create.
    bundle : Bundle
        Info and planes; checked before anything is written.
    overwrite : bool, optional
        Replace an existing folder at ``path``.

    Returns
    -------
    Path

    Raises
    ------
    ValueError
        If the bundle is inconsistent (wrong plane count, basis size, ...).
    BundleError
        If ``path`` exists and ``overwrite`` is false, or the files cannot be written.

    Examples
    --------
    >>> import tempfile
    >>> info = BundleInfo(type="ptm", colorspace="rgb", width=1, height=1, nplanes=9,
    ...                   scale=np.ones(9), bias=np.zeros(9), lights=np.zeros((0, 3)))
    >>> target = Path(tempfile.mkdtemp()) / "b"
    >>> _ = write_bundle(target, Bundle(info, np.zeros((1, 1, 9), np.uint8)))
    >>> write_bundle(target, Bundle(info, np.zeros((1, 1, 9), np.uint8)))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    encode.errors.BundleError: ...: already exists (pass overwrite=True to replace it)
    """
    _check_info(bundle.info)
    _check_planes(bundle)
    text = format_info(bundle.info)
    target = Path(path)
    if target.exists() and not overwrite:
        raise BundleError(f"{target}: already exists (pass overwrite=True to replace it)")
    if target.exists() and not target.is_dir():
        raise BundleError(f"{target}: exists and is not a folder")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        temp = target.parent / f".{target.name}.tmp-{secrets.token_hex(4)}"
        temp.mkdir()
    except OSError as exc:
        raise BundleError(f"{target}: cannot create the bundle folder: {exc}") from exc
    try:
        for j in range(bundle.info.njpegs):
            _save_jpeg(temp / f"plane_{j}.jpg", bundle.planes[..., 3 * j : 3 * j + 3], bundle.info.quality)
        (temp / "info.json").write_text(text, encoding="utf-8")
        if target.exists():
            old = target.parent / f".{target.name}.old-{secrets.token_hex(4)}"
            os.rename(target, old)
            try:
                os.rename(temp, target)
            except OSError:
                os.rename(old, target)
                raise
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(temp, target)
    except OSError as exc:
        shutil.rmtree(temp, ignore_errors=True)
        raise BundleError(f"{target}: cannot write the bundle: {exc}") from exc
    except BaseException:
        shutil.rmtree(temp, ignore_errors=True)
        raise
    return target


# --------------------------------------------------------------------------- reading


def _folder_of(path) -> Path:
    p = Path(path)
    return p.parent if p.name == "info.json" and not p.is_dir() else p


def _int_field(data: dict, key: str, source: Path, *, default=None):
    value = data.get(key, default)
    if value is None:
        raise BundleError(f"{source}: missing {key!r}")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or int(value) != value:
        raise BundleError(f"{source}: {key!r} must be an integer, got {value!r}")
    return int(value)


def _float_list(value, key: str, source: Path) -> np.ndarray:
    if not isinstance(value, list) or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
    ):
        raise BundleError(f"{source}: {key!r} must be a list of numbers")
    return np.asarray(value, dtype=np.float64)


def _read_basis(data: dict, folder: Path, source: Path, size: int) -> np.ndarray:
    if "basis" in data:
        raw = data["basis"]
        if not isinstance(raw, list) or not all(isinstance(v, int) and 0 <= v <= 255 for v in raw):
            raise BundleError(f"{source}: 'basis' must be a list of integers 0..255")
        if len(raw) != size:
            raise BundleError(f"{source}: 'basis' has {len(raw)} values, expected {size}")
        return np.asarray(raw, dtype=np.uint8)
    legacy = folder / "materials.bin"
    if not legacy.is_file():
        raise BundleError(f"{source}: no 'basis' and no materials.bin beside it")
    raw = np.fromfile(legacy, dtype=np.uint8)
    if raw.size != size:
        raise BundleError(f"{legacy}: has {raw.size} bytes, expected {size}")
    return raw


def parse_info(data, *, folder, source=None) -> BundleInfo:
    """Decode the parsed JSON of an ``info.json`` (``folder`` is where ``materials.bin`` would be).

    Examples
    --------
    >>> data = {"width": 1, "height": 1, "type": "ptm", "colorspace": "rgb", "nplanes": 9,
    ...         "materials": [{"scale": [1] * 9, "bias": [0] * 9}]}
    >>> parse_info(data, folder=".").quality
    95
    """
    folder = Path(folder)
    source = Path(source) if source is not None else folder / "info.json"
    if not isinstance(data, dict):
        raise BundleError(f"{source}: the top level must be a JSON object")
    kind = data.get("type")
    if kind not in TYPES:
        raise BundleError(f"{source}: unknown type {kind!r} (expected one of {', '.join(TYPES)})")
    colorspace = data.get("colorspace")
    if not isinstance(colorspace, str):
        raise BundleError(f"{source}: missing 'colorspace'")
    width = _int_field(data, "width", source)
    height = _int_field(data, "height", source)
    ycc = None
    if "yccplanes" in data:
        raw = data["yccplanes"]
        if not isinstance(raw, list) or len(raw) != 3 or not all(isinstance(v, int) for v in raw):
            raise BundleError(f"{source}: 'yccplanes' must be [ny, nc, nc]")
        ycc = tuple(raw)
        nplanes = sum(ycc)
    else:
        nplanes = _int_field(data, "nplanes", source)
    materials = data.get("materials")
    if not isinstance(materials, list) or not materials or not isinstance(materials[0], dict):
        raise BundleError(f"{source}: 'materials' must be a list holding one object")
    material = materials[0]
    for key in ("scale", "bias"):
        if key not in material:
            raise BundleError(f"{source}: materials[0] has no {key!r}")
    lights = _float_list(data.get("lights", []), "lights", source)
    if lights.size % 3:
        raise BundleError(f"{source}: 'lights' has {lights.size} numbers, not a multiple of 3")
    lights = lights.reshape(-1, 3)
    sigma = data.get("sigma")
    if sigma is not None and (isinstance(sigma, bool) or not isinstance(sigma, (int, float))):
        raise BundleError(f"{source}: 'sigma' must be a number, got {sigma!r}")
    resolution = _int_field(data, "resolution", source) if "resolution" in data else None
    extra = data.get("rtiflow", {})
    if not isinstance(extra, dict):
        raise BundleError(f"{source}: 'rtiflow' must be an object")
    info = BundleInfo(
        type=kind,
        colorspace=colorspace,
        width=width,
        height=height,
        nplanes=nplanes,
        scale=_float_list(material["scale"], "scale", source),
        bias=_float_list(material["bias"], "bias", source),
        lights=lights,
        range=_float_list(material["range"], "range", source) if "range" in material else None,
        sigma=None if sigma is None else float(sigma),
        resolution=resolution,
        yccplanes=ycc,
        quality=_int_field(data, "quality", source, default=95),
        colorprofile=str(data.get("colorprofile", "sRGB")),
        extra=extra,
        pixel_size_mm=float(data["pixelSizeInMM"]) if data.get("pixelSizeInMM") else None,
    )
    if kind in PCA_TYPES:
        if kind == "bilinear" and resolution is None:
            raise BundleError(f"{source}: bilinear bundle has no 'resolution'")
        if kind == "rbf" and lights.shape[0] == 0:
            raise BundleError(f"{source}: rbf bundle has no 'lights'")
        ndim = info.ndim
        flat = _read_basis(data, folder, source, (nplanes + 1) * ndim * 3)
        info.basis = flat.reshape(nplanes + 1, ndim, 3)
    try:
        _check_info(info)
    except ValueError as exc:
        raise BundleError(f"{source}: {exc}") from exc
    return info


def read_info(path) -> BundleInfo:
    """Read a bundle's ``info.json`` (and ``materials.bin`` when the basis is not inline).

    Parameters
    ----------
    path : str or Path
        The bundle folder, or its ``info.json``.

    Returns
    -------
    BundleInfo

    Raises
    ------
    BundleError
        Naming the file and the problem.

    Examples
    --------
    >>> read_info("/nonexistent")
    Traceback (most recent call last):
    ...
    encode.errors.BundleError: /nonexistent/info.json: no such file
    """
    folder = _folder_of(path)
    source = folder / "info.json"
    try:
        text = source.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise BundleError(f"{source}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise BundleError(f"{source}: cannot read: {exc}") from exc
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise BundleError(f"{source}: not valid JSON: {exc}") from exc
    return parse_info(data, folder=folder, source=source)


def _load_plane(path: Path, info: BundleInfo) -> np.ndarray:
    try:
        with Image.open(path) as image:
            image.load()
            if image.mode not in ("RGB", "L"):
                raise BundleError(f"{path}: unexpected image mode {image.mode} (expected RGB)")
            array = np.asarray(image.convert("RGB"))
    except FileNotFoundError:
        raise BundleError(f"{path}: missing plane image") from None
    except BundleError:
        raise
    except (OSError, ValueError, Image.DecompressionBombError) as exc:
        raise BundleError(f"{path}: cannot decode the plane image: {exc}") from exc
    if array.shape[:2] != (info.height, info.width):
        raise BundleError(
            f"{path}: plane is {array.shape[1]}x{array.shape[0]}, info.json says "
            f"{info.width}x{info.height}"
        )
    return array


def read_bundle(path) -> Bundle:
    """Read a whole bundle: its info and every plane image.

    Parameters
    ----------
    path : str or Path
        The bundle folder, or its ``info.json``.

    Returns
    -------
    Bundle

    Raises
    ------
    BundleError
        Naming the file and the problem (missing or undecodable plane, wrong size, ...).

    Examples
    --------
    >>> import tempfile
    >>> folder = Path(tempfile.mkdtemp())
    >>> _ = (folder / "info.json").write_text('{"type": "ptm", "width": 1')
    >>> read_bundle(folder)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    encode.errors.BundleError: .../info.json: not valid JSON: ...
    """
    info = read_info(path)
    folder = _folder_of(path)
    Image.MAX_IMAGE_PIXELS = max(Image.MAX_IMAGE_PIXELS or 0, info.width * info.height + 1)
    planes = np.empty((info.height, info.width, 3 * info.njpegs), dtype=np.uint8)
    for j in range(info.njpegs):
        planes[..., 3 * j : 3 * j + 3] = _load_plane(folder / f"plane_{j}.jpg", info)
    return Bundle(info, planes)
