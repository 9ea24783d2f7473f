"""Checking a relight-format bundle before it is published.

:func:`check_bundle` reads a bundle folder's ``info.json`` and makes sure the viewer can open it:
a type and colorspace the viewer renders, consistent plane counts and quantisation arrays, a
basis of the right size for the PCA types, and every plane image present, decodable and of the
size ``info.json`` announces (flat ``plane_N.jpg`` or DeepZoom ``plane_N.dzi`` pyramids). A
problem raises :class:`~publish.errors.BundleCheckError` naming the file.

The bundle's ``info.json`` is read as plain JSON (publish does not import ``encode``); the keys
are those of the reference ``relight-format.md`` §1.2.

Examples
--------
>>> import json, tempfile
>>> from pathlib import Path
>>> folder = Path(tempfile.mkdtemp())
>>> info = {"width": 8, "height": 4, "type": "ptm", "colorspace": "rgb", "nplanes": 9,
...         "materials": [{"scale": [1] * 9, "bias": [0] * 9}]}
>>> _ = (folder / "info.json").write_text(json.dumps(info))
>>> check_bundle(folder)  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
publish.errors.BundleCheckError: .../plane_0.jpg: missing plane image
"""

from __future__ import annotations

import contextlib
import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from PIL import Image

from publish.errors import BundleCheckError
from publish.tiles import deepzoom_levels

__all__ = ["BundleSummary", "check_bundle", "read_dzi", "jpeg_count", "VIEWER_TYPES"]

#: Types and colorspaces the rtiflow viewer renders, with the plane counts each allows
#: (``None``: any count). Legacy ``ycc`` (yptm/yhsh) is not among them (reference §2.8).
VIEWER_TYPES = {
    "ptm": {"rgb": (9, 18), "lrgb": (6, 9)},
    "hsh": {"rgb": (12, 27), "lrgb": (7, 12)},
    "sh": {"rgb": (12, 27)},
    "rbf": {"mrgb": None, "mycc": None},
    "bilinear": {"mrgb": None, "mycc": None},
}

#: Optional normals images a bundle may carry, in the order they are looked for.
NORMALS_NAMES = ("normals.jpg", "normals.png", "normals.dzi")

DZI_NAMESPACE = "http://schemas.microsoft.com/deepzoom/2008"


def jpeg_count(nplanes: int) -> int:
    """Return the number of plane images for ``nplanes`` coefficient planes, ``⌈nplanes/3⌉``.

    Examples
    --------
    >>> jpeg_count(18), jpeg_count(10)
    (6, 4)
    """
    return (int(nplanes) + 2) // 3


@dataclass
class BundleSummary:
    """What :func:`check_bundle` found in a bundle folder.

    Attributes
    ----------
    folder : Path
        The bundle folder.
    info : dict
        The parsed ``info.json``; for legacy bundles the basis read from ``materials.bin`` is
        put inline under ``"basis"`` (and ``basis_inlined`` is true).
    width, height, nplanes, njpegs : int
        Image size, coefficient planes and plane images.
    type, colorspace : str
        As in ``info.json``.
    layout : str
        ``"image"`` (flat ``plane_N.jpg``) or ``"deepzoom"`` (``plane_N.dzi`` pyramids).
    planes : list of str
        The plane file names, ``plane_0.jpg`` … or ``plane_0.dzi`` ….
    normals : str or None
        The normals image (``normals.jpg``, ``normals.png`` or ``normals.dzi``), when present.
    basis_inlined : bool
        The basis came from ``materials.bin``.
    notes : list of str
        Things worth telling the curator that are not errors.
    """

    folder: Path
    info: dict
    width: int
    height: int
    type: str
    colorspace: str
    nplanes: int
    njpegs: int
    layout: str
    planes: list[str]
    normals: str | None = None
    basis_inlined: bool = False
    notes: list[str] = field(default_factory=list)


def _fail(path: Path, message: str) -> BundleCheckError:
    return BundleCheckError(f"{path}: {message}")


def _positive_int(data: dict, key: str, source: Path, *, minimum: int = 1) -> int:
    value = data.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or int(value) != value:
        raise _fail(source, f"{key!r} must be an integer, got {value!r}")
    if value < minimum:
        raise _fail(source, f"{key!r} must be at least {minimum}, got {value!r}")
    return int(value)


def _numbers(value, key: str, source: Path, length: int) -> list:
    if not isinstance(value, list) or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value
    ):
        raise _fail(source, f"{key!r} must be a list of finite numbers")
    if len(value) != length:
        raise _fail(source, f"{key!r} has {len(value)} values, expected {length}")
    return value


def _read_info(folder: Path) -> dict:
    source = folder / "info.json"
    try:
        text = source.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise _fail(source, "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise _fail(source, f"cannot read: {exc}") from exc
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise _fail(source, f"not valid JSON: {exc}") from exc
    if not isinstance(data, dict):
        raise _fail(source, "the top level must be a JSON object")
    return data


def _check_basis(data: dict, folder: Path, source: Path, size: int) -> bool:
    """Check the PCA basis; put a legacy ``materials.bin`` inline. Return True if inlined."""
    if "basis" in data:
        raw = data["basis"]
        if not isinstance(raw, list) or not all(
            isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 255 for v in raw
        ):
            raise _fail(source, "'basis' must be a list of integers 0..255")
        if len(raw) != size:
            raise _fail(source, f"'basis' has {len(raw)} values, expected {size}")
        return False
    legacy = folder / "materials.bin"
    if not legacy.is_file():
        raise _fail(source, "no 'basis' and no materials.bin beside it")
    raw = legacy.read_bytes()
    if len(raw) != size:
        raise _fail(legacy, f"has {len(raw)} bytes, expected {size}")
    data["basis"] = list(raw)
    return True


def _check_info(data: dict, folder: Path) -> tuple[int, int, int, bool, list[str]]:
    """Validate the fields of ``info.json``; return (width, height, nplanes, inlined, notes)."""
    source = folder / "info.json"
    notes = []
    width = _positive_int(data, "width", source)
    height = _positive_int(data, "height", source)
    kind = data.get("type")
    if kind not in VIEWER_TYPES:
        raise _fail(source, f"type {kind!r} is not one the viewer renders ({', '.join(VIEWER_TYPES)})")
    colorspace = data.get("colorspace")
    if colorspace not in VIEWER_TYPES[kind]:
        allowed = ", ".join(VIEWER_TYPES[kind])
        raise _fail(source, f"colorspace {colorspace!r} is not valid for type {kind!r} ({allowed})")
    if colorspace == "mycc":
        ycc = data.get("yccplanes")
        if (
            not isinstance(ycc, list)
            or len(ycc) != 3
            or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in ycc)
            or ycc[1] != ycc[2]
            or ycc[0] < ycc[1]
        ):
            raise _fail(source, f"'yccplanes' must be [ny, nc, nc] with ny >= nc, got {ycc!r}")
        nplanes = sum(ycc)
    else:
        nplanes = _positive_int(data, "nplanes", source)
    allowed = VIEWER_TYPES[kind][colorspace]
    if allowed is not None and nplanes not in allowed:
        counts = " or ".join(map(str, allowed))
        raise _fail(source, f"{kind}/{colorspace} needs {counts} planes, got {nplanes}")
    if nplanes % 3 and colorspace in ("mrgb", "mycc"):
        notes.append(f"{nplanes} planes is not a multiple of 3; OpenLIME expects multiples of 3")
    materials = data.get("materials")
    if not isinstance(materials, list) or not materials or not isinstance(materials[0], dict):
        raise _fail(source, "'materials' must be a list holding one object")
    material = materials[0]
    for key in ("scale", "bias"):
        _numbers(material.get(key), f"materials[0].{key}", source, nplanes)
    lights = data.get("lights", [])
    if not isinstance(lights, list) or len(lights) % 3:
        raise _fail(source, "'lights' must be a flat list of x, y, z triples")
    _numbers(lights, "lights", source, len(lights))
    inlined = False
    if kind in ("rbf", "bilinear"):
        _numbers(material.get("range"), "materials[0].range", source, nplanes)
        if any(v == 0 for v in material["range"]):
            raise _fail(source, "'materials[0].range' must not hold zeros")
        if kind == "rbf":
            ndim = len(lights) // 3
            if ndim == 0:
                raise _fail(source, "an rbf bundle needs its 'lights'")
            sigma = data.get("sigma")
            if sigma is None:
                notes.append("no 'sigma': the viewer falls back to OpenLIME's adaptive RBF kernel")
            elif isinstance(sigma, bool) or not isinstance(sigma, (int, float)) or not sigma > 0:
                raise _fail(source, f"'sigma' must be a positive number, got {sigma!r}")
        else:
            ndim = _positive_int(data, "resolution", source, minimum=2) ** 2
        inlined = _check_basis(data, folder, source, (nplanes + 1) * ndim * 3)
        if inlined:
            notes.append("the basis was read from materials.bin and put inline in info.json")
    return width, height, nplanes, inlined, notes


@contextlib.contextmanager
def _pixel_limit(pixels: int):
    """Let Pillow open images of ``pixels`` pixels (our own planes, not untrusted uploads)."""
    old = Image.MAX_IMAGE_PIXELS
    if old is not None:
        Image.MAX_IMAGE_PIXELS = max(old, pixels + 1)
    try:
        yield
    finally:
        Image.MAX_IMAGE_PIXELS = old


def _check_image(path: Path, width: int, height: int, what: str) -> None:
    """Check that ``path`` is a decodable RGB image of ``width`` × ``height`` pixels."""
    if not path.is_file():
        raise _fail(path, f"missing {what}")
    try:
        with _pixel_limit(width * height), Image.open(path) as image:
            size = image.size
            if size != (width, height):
                raise _fail(path, f"{what} is {size[0]}x{size[1]}, info.json says {width}x{height}")
            if image.mode not in ("RGB", "L"):
                raise _fail(path, f"{what} has mode {image.mode}, expected RGB")
            # Decode at reduced scale (JPEG draft): cheap, and it catches truncated files.
            image.draft("RGB", (max(1, width // 8), max(1, height // 8)))
            image.load()
    except BundleCheckError:
        raise
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as exc:
        raise _fail(path, f"cannot decode the {what}: {exc}") from exc


def read_dzi(path) -> dict:
    """Read a DeepZoom ``.dzi`` descriptor.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    dict
        ``width``, ``height``, ``tile_size``, ``overlap`` (int) and ``format`` (str).

    Raises
    ------
    BundleCheckError
        If the file is missing or is not a DeepZoom descriptor.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> p = Path(tempfile.mkdtemp()) / "plane_0.dzi"
    >>> _ = p.write_text('<Image xmlns="http://schemas.microsoft.com/deepzoom/2008" '
    ...                  'Format="jpg" Overlap="0" TileSize="256"><Size Height="3" Width="5"/></Image>')
    >>> read_dzi(p)
    {'width': 5, 'height': 3, 'tile_size': 256, 'overlap': 0, 'format': 'jpg'}
    """
    path = Path(path)
    try:
        root = ET.fromstring(path.read_bytes())
    except FileNotFoundError:
        raise _fail(path, "missing DeepZoom descriptor") from None
    except (OSError, ET.ParseError) as exc:
        raise _fail(path, f"not a DeepZoom descriptor: {exc}") from exc
    size = root.find(f"{{{DZI_NAMESPACE}}}Size")
    if size is None:
        size = root.find("Size")
    try:
        out = {
            "width": int(size.get("Width")),
            "height": int(size.get("Height")),
            "tile_size": int(root.get("TileSize")),
            "overlap": int(root.get("Overlap", "0")),
            "format": str(root.get("Format", "jpg")),
        }
    except (AttributeError, TypeError, ValueError):
        raise _fail(path, "not a DeepZoom descriptor (Size, TileSize or Overlap missing)") from None
    if out["tile_size"] < 1 or out["overlap"] < 0 or out["width"] < 1 or out["height"] < 1:
        raise _fail(path, "DeepZoom descriptor has a non-positive size")
    return out


def _check_pyramid(dzi_path: Path, width: int, height: int, what: str) -> None:
    """Check a ``.dzi`` and that every tile of its onetile pyramid exists."""
    dzi = read_dzi(dzi_path)
    if (dzi["width"], dzi["height"]) != (width, height):
        raise _fail(dzi_path, f"{what} is {dzi['width']}x{dzi['height']}, info.json says {width}x{height}")
    files = dzi_path.with_name(dzi_path.stem + "_files")
    for level, (w, h, cols, rows) in enumerate(deepzoom_levels(width, height, dzi["tile_size"])):
        for row in range(rows):
            for col in range(cols):
                tile = files / str(level) / f"{col}_{row}.{dzi['format']}"
                if not tile.is_file():
                    raise _fail(tile, f"missing tile of the {what}")


def check_bundle(path) -> BundleSummary:
    """Check that the bundle folder ``path`` is complete and consistent, and describe it.

    Parameters
    ----------
    path : str or Path
        A bundle folder (``info.json`` plus plane images), or its ``info.json``.

    Returns
    -------
    BundleSummary

    Raises
    ------
    BundleCheckError
        Naming the first file with a problem: unreadable or inconsistent ``info.json``, a
        missing, undecodable or wrongly sized plane, a basis of the wrong size, a type the
        viewer does not render.

    Examples
    --------
    >>> check_bundle("/nonexistent")
    Traceback (most recent call last):
    ...
    publish.errors.BundleCheckError: /nonexistent/info.json: no such file
    """
    folder = Path(path)
    if folder.name == "info.json" and folder.is_file():
        folder = folder.parent
    data = _read_info(folder)
    width, height, nplanes, inlined, notes = _check_info(data, folder)
    njpegs = jpeg_count(nplanes)
    if (folder / "plane_0.jpg").exists() or not (folder / "plane_0.dzi").exists():
        layout = "image"
        planes = [f"plane_{j}.jpg" for j in range(njpegs)]
        for name in planes:
            _check_image(folder / name, width, height, "plane image")
    else:
        layout = "deepzoom"
        planes = [f"plane_{j}.dzi" for j in range(njpegs)]
        for name in planes:
            _check_pyramid(folder / name, width, height, "plane pyramid")
    normals = None
    for name in NORMALS_NAMES:
        candidate = folder / name
        if candidate.is_file():
            if name.endswith(".dzi"):
                _check_pyramid(candidate, width, height, "normals pyramid")
            else:
                _check_image(candidate, width, height, "normals image")
            normals = name
            break
    return BundleSummary(
        folder=folder,
        info=data,
        width=width,
        height=height,
        type=data["type"],
        colorspace=data["colorspace"],
        nplanes=nplanes,
        njpegs=njpegs,
        layout=layout,
        planes=planes,
        normals=normals,
        basis_inlined=inlined,
        notes=notes,
    )
