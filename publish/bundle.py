"""Checking a relight-format bundle before it is published.

:func:`check_bundle` reads a bundle folder's ``info.json`` and makes sure the viewer can open it:
a type and colorspace the viewer renders, consistent plane counts and quantisation arrays, a
basis of the right size for the PCA types, and every plane image present, decodable and of the
size ``info.json`` announces (flat ``plane_N.jpg`` or DeepZoom ``plane_N.dzi`` pyramids). A
problem raises :class:`~publish.errors.BundleCheckError` naming the file.

Only the files the bundle format names are read, each a regular file opened without following
any link (:mod:`publish.bundlefiles`: a symlink inside a bundle is refused by name, wherever it
points) and each checked to be what its name says: ``info.json`` JSON, ``.jpg`` a JPEG and
``.png`` a PNG by their first bytes, ``.dzi`` a DeepZoom XML descriptor. Anything else in the
folder (notes, an extra plane, a stray tile, a link) is never read nor published: it is listed
in :attr:`BundleSummary.skipped` and the curator is told in one note.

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
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from PIL import Image

from formats.bundle import PCA_TYPES, BundleInfo
from formats.info_json import bundle_folder, parse_info
from formats.jsonfile import decode_json
from publish.bundlefiles import check_kind, open_file, read_file, shown, unnamed_files
from publish.errors import BundleCheckError
from publish.tiles import deepzoom_levels

__all__ = ["BundleSummary", "check_bundle", "read_dzi"]

#: Optional normals images a bundle may carry: flat ones for flat planes, a pyramid for pyramids.
NORMALS_NAMES = ("normals.jpg", "normals.png", "normals.dzi")

DZI_NAMESPACE = "http://schemas.microsoft.com/deepzoom/2008"
#: Tile formats of a DeepZoom pyramid that can be checked (and that the viewer loads).
DZI_FORMATS = ("jpg", "jpeg", "png")
#: Size limits of the small files of a bundle.
MAX_INFO_BYTES = 64 << 20
MAX_DZI_BYTES = 64 << 10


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
        ``"image"`` (flat ``plane_N.jpg``, or the ``plane_J_C`` images of WebP/AVIF planes) or
        ``"deepzoom"`` (``plane_N.dzi`` pyramids).
    planes : list of str
        The plane file names, ``plane_0.jpg`` …, ``plane_0_0.avif`` … or ``plane_0.dzi`` ….
    format : str
        ``info.json``'s plane format: ``jpg``, ``webp`` or ``avif``.
    normals : str or None
        The normals image (``normals.jpg``, ``normals.png`` or ``normals.dzi``), when present.
    basis_inlined : bool
        The basis came from ``materials.bin``.
    notes : list of str
        Things worth telling the curator that are not errors.
    info_bytes : bytes
        The text of ``info.json`` exactly as checked (what publish copies).
    files : dict of str to list of str
        For each raster of ``planes`` (and ``normals``), every bundle file it is made of, as
        ``/``-separated paths: the image itself, or the ``.dzi`` and each of its tiles.
    dzi : dict or None
        The descriptor of ``plane_0.dzi`` (tile size, overlap, format) for a DeepZoom bundle.
    skipped : list of str
        Entries of the folder the bundle format does not name: never read, never published.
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
    format: str = "jpg"
    basis_inlined: bool = False
    notes: list[str] = field(default_factory=list)
    info_bytes: bytes = b""
    files: dict[str, list[str]] = field(default_factory=dict)
    dzi: dict | None = None
    skipped: list[str] = field(default_factory=list)


def _fail(path: Path, message: str) -> BundleCheckError:
    return BundleCheckError(f"{path}: {message}")


def _check_info(folder: Path) -> tuple[dict, BundleInfo, bool, list[str], bytes]:
    """Read and check ``info.json`` against the bundle schema (:mod:`formats.bundle`).

    Returns the parsed JSON (with a legacy ``materials.bin`` basis put inline), the decoded
    info, whether the basis was inlined, notes for the curator and the bytes of the file.
    """
    source = folder / "info.json"
    if not os.path.lexists(source):
        raise _fail(source, "no such file")
    raw = read_file(folder, "info.json", what="info.json", limit=MAX_INFO_BYTES)
    data = decode_json(raw, source=source, error=BundleCheckError, what="info.json")
    legacy = None
    if data.get("type") in PCA_TYPES and "basis" not in data and os.path.lexists(folder / "materials.bin"):
        # formats reads materials.bin itself: first make sure it is a regular file, not a link.
        legacy = read_file(folder, "materials.bin", what="materials.bin", limit=MAX_INFO_BYTES)
    info = parse_info(data, folder=folder, source=source, error=BundleCheckError)
    notes = []
    if info.nplanes % 3 and info.colorspace in ("mrgb", "mycc"):
        notes.append(f"{info.nplanes} planes is not a multiple of 3; OpenLIME expects multiples of 3")
    if info.type == "rbf" and info.sigma is None:
        notes.append("no 'sigma': the viewer falls back to OpenLIME's adaptive RBF kernel")
    inlined = info.type in PCA_TYPES and "basis" not in data
    if inlined:
        if legacy is None or info.basis.tobytes() != legacy:
            raise _fail(folder / "materials.bin", "changed while it was being read")
        data["basis"] = info.basis.ravel().tolist()
        notes.append("the basis was read from materials.bin and put inline in info.json")
    return data, info, inlined, notes, raw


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


def _check_image(folder: Path, name: str, width: int, height: int, what: str) -> None:
    """Check that ``folder/name`` is a regular, decodable RGB image of ``width`` × ``height`` pixels."""
    path = folder / name
    with open_file(folder, name, what=what) as handle:
        check_kind(path, handle.read(16), what=what)
        handle.seek(0)
        try:
            with _pixel_limit(width * height), Image.open(handle) as image:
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


def _parse_dzi(data: bytes, path: Path) -> dict:
    """Decode the bytes of a DeepZoom ``.dzi`` descriptor (see :func:`read_dzi`)."""
    check_kind(path, data[:64], what="DeepZoom descriptor")
    if b"<!DOCTYPE" in data or b"<!ENTITY" in data:
        raise _fail(path, "not a DeepZoom descriptor (it declares a DOCTYPE or entities)")
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise _fail(path, f"not a DeepZoom descriptor: {exc}") from exc
    if root.tag not in ("Image", f"{{{DZI_NAMESPACE}}}Image"):
        raise _fail(path, f"not a DeepZoom descriptor (its root element is {shown(root.tag, 40)}, not Image)")
    size = root.find(f"{{{DZI_NAMESPACE}}}Size")
    if size is None:
        size = root.find("Size")
    try:
        texts = (size.get("Width"), size.get("Height"), root.get("TileSize"), root.get("Overlap", "0"))
        if any(len(t.strip()) > 12 for t in texts):
            raise ValueError("a number too large")
        out = {
            "width": int(texts[0]),
            "height": int(texts[1]),
            "tile_size": int(texts[2]),
            "overlap": int(texts[3]),
            "format": str(root.get("Format", "jpg")),
        }
    except (AttributeError, TypeError, ValueError):
        raise _fail(path, "not a DeepZoom descriptor (Size, TileSize or Overlap missing or not a number)") from None
    if out["tile_size"] < 1 or out["overlap"] < 0 or out["width"] < 1 or out["height"] < 1:
        raise _fail(path, "DeepZoom descriptor has a non-positive size")
    if out["format"].lower() not in DZI_FORMATS:
        raise _fail(path, f"DeepZoom tile format {shown(out['format'], 20)} is not one of {', '.join(DZI_FORMATS)}")
    return out


def read_dzi(path) -> dict:
    """Read a DeepZoom ``.dzi`` descriptor.

    Parameters
    ----------
    path : str or Path
        The descriptor; it must be a regular file, not a link.

    Returns
    -------
    dict
        ``width``, ``height``, ``tile_size``, ``overlap`` (int) and ``format`` (str: jpg,
        jpeg or png).

    Raises
    ------
    BundleCheckError
        If the file is missing, a link, larger than 64 KiB or not a DeepZoom descriptor.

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
    data = read_file(path.parent, path.name, what="DeepZoom descriptor", limit=MAX_DZI_BYTES)
    return _parse_dzi(data, path)


def _pyramid_files(folder: Path, name: str, width: int, height: int, what: str) -> tuple[dict, list[str]]:
    """Check ``folder/name`` (a ``.dzi``) and every tile of its onetile pyramid; return it and its files."""
    dzi_path = folder / name
    dzi = _parse_dzi(read_file(folder, name, what="DeepZoom descriptor", limit=MAX_DZI_BYTES), dzi_path)
    if (dzi["width"], dzi["height"]) != (width, height):
        raise _fail(dzi_path, f"{what} is {dzi['width']}x{dzi['height']}, info.json says {width}x{height}")
    files = [name]
    base = f"{name[:-4]}_files"
    for level, (w, h, cols, rows) in enumerate(deepzoom_levels(width, height, dzi["tile_size"])):
        for row in range(rows):
            for col in range(cols):
                rel = f"{base}/{level}/{col}_{row}.{dzi['format']}"
                with open_file(folder, rel, what=f"tile of the {what}") as handle:
                    check_kind(folder / rel, handle.read(16), what=f"tile of the {what}")
                files.append(rel)
    return dzi, files


def _same_geometry(first: dict, other: dict) -> bool:
    return all(first[k] == other[k] for k in ("tile_size", "overlap", "format"))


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
        missing, undecodable or wrongly sized plane, a file that is not what its name says, a
        symbolic link where the format names a file, a basis of the wrong size, a type the
        viewer does not render, pyramids whose tile geometry differs.

    Examples
    --------
    >>> check_bundle("/nonexistent")
    Traceback (most recent call last):
    ...
    publish.errors.BundleCheckError: /nonexistent/info.json: no such file
    """
    folder = bundle_folder(path)
    if not folder.exists() and not folder.is_symlink():
        raise _fail(folder / "info.json", "no such file")
    if not folder.is_dir():
        raise _fail(folder, "not a folder (a bundle is a folder with info.json and plane images)")
    data, info, inlined, notes, raw = _check_info(folder)
    width, height, nplanes, njpegs = info.width, info.height, info.nplanes, info.njpegs
    files: dict[str, list[str]] = {}
    dzi = None
    flat = [name for name, _ in info.images]  # plane_J.jpg, or plane_J_C.webp/.avif
    first, first_dzi = flat[0], flat[0].rsplit(".", 1)[0] + ".dzi"
    if (folder / first).is_symlink() or (folder / first).exists() or not (
        (folder / first_dzi).exists() or (folder / first_dzi).is_symlink()
    ):
        layout = "image"
        planes = flat
        for name in planes:
            _check_image(folder, name, width, height, "plane image")
            files[name] = [name]
    else:
        if info.format != "jpg":
            raise _fail(folder / first_dzi, f"DeepZoom pyramids of {info.format} planes are not supported "
                        "(publish the flat bundle, or encode with --codec jpeg)")
        layout = "deepzoom"
        planes = [f"plane_{j}.dzi" for j in range(njpegs)]
        for name in planes:
            found, files[name] = _pyramid_files(folder, name, width, height, "plane pyramid")
            dzi = dzi or found
            if not _same_geometry(dzi, found):
                raise _fail(folder / name, "tile size, overlap or format differs from plane_0.dzi's")
    normals = None
    for name in NORMALS_NAMES if layout == "image" else ("normals.dzi",):
        if name.endswith(".dzi") and layout == "image":
            continue  # a pyramid of normals beside flat planes is not one the viewer loads
        candidate = folder / name
        if candidate.exists() or candidate.is_symlink():
            if name.endswith(".dzi"):
                found, files[name] = _pyramid_files(folder, name, width, height, "normals pyramid")
                if not _same_geometry(dzi, found):
                    raise _fail(candidate, "tile size, overlap or format differs from plane_0.dzi's")
            else:
                _check_image(folder, name, width, height, "normals image")
                files[name] = [name]
            normals = name
            break
    named = {"info.json", *(rel for group in files.values() for rel in group)}
    if inlined:
        named.add("materials.bin")
    skipped = unnamed_files(folder, named)
    if skipped:
        listed = ", ".join(shown(s, 60) for s in skipped[:3]) + (", …" if len(skipped) > 3 else "")
        notes.append(f"not published: {len(skipped)} file{'s' if len(skipped) != 1 else ''} "
                     f"the bundle format does not name ({listed})")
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
        format=info.format,
        basis_inlined=inlined,
        notes=notes,
        info_bytes=raw,
        files=files,
        dzi=dzi,
        skipped=skipped,
    )
