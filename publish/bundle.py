"""Checking a relight-format bundle before it is published.

:func:`check_bundle` reads a bundle folder's ``info.json`` and makes sure the viewer can open it:
a type and colorspace the viewer renders, consistent plane counts and quantisation arrays, a
basis of the right size for the PCA types, and every plane image present, decodable and of the
size ``info.json`` announces (flat ``plane_N.jpg`` or DeepZoom ``plane_N.dzi`` pyramids). A
problem raises :class:`~publish.errors.BundleCheckError` naming the file.

The bundle's ``info.json`` is checked against the one bundle schema, :mod:`formats.bundle` (the
keys of the reference ``relight-format.md`` §1.2), that the encoder writes too.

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
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from PIL import Image

from formats.bundle import PCA_TYPES, BundleInfo
from formats.info_json import bundle_folder, parse_info
from formats.jsonfile import read_json
from publish.errors import BundleCheckError
from publish.tiles import deepzoom_levels

__all__ = ["BundleSummary", "check_bundle", "read_dzi"]

#: Optional normals images a bundle may carry, in the order they are looked for.
NORMALS_NAMES = ("normals.jpg", "normals.png", "normals.dzi")

DZI_NAMESPACE = "http://schemas.microsoft.com/deepzoom/2008"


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


def _check_info(folder: Path) -> tuple[dict, BundleInfo, bool, list[str]]:
    """Read and check ``info.json`` against the bundle schema (:mod:`formats.bundle`).

    Returns the parsed JSON (with a legacy ``materials.bin`` basis put inline), the decoded
    info, whether the basis was inlined, and notes for the curator.
    """
    source = folder / "info.json"
    data = read_json(source, error=BundleCheckError, what="info.json")
    info = parse_info(data, folder=folder, source=source, error=BundleCheckError)
    notes = []
    if info.nplanes % 3 and info.colorspace in ("mrgb", "mycc"):
        notes.append(f"{info.nplanes} planes is not a multiple of 3; OpenLIME expects multiples of 3")
    if info.type == "rbf" and info.sigma is None:
        notes.append("no 'sigma': the viewer falls back to OpenLIME's adaptive RBF kernel")
    inlined = info.type in PCA_TYPES and "basis" not in data
    if inlined:
        data["basis"] = info.basis.ravel().tolist()
        notes.append("the basis was read from materials.bin and put inline in info.json")
    return data, info, inlined, notes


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
    folder = bundle_folder(path)
    data, info, inlined, notes = _check_info(folder)
    width, height, nplanes, njpegs = info.width, info.height, info.nplanes, info.njpegs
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
