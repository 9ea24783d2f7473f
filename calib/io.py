"""File input for calibration: image folders, lazy image stacks, lens metadata, LED indices.

Images are 8/16-bit PNG, JPEG, TIFF (also float), TGA, or anything else OpenCV or Pillow
decodes; a folder is listed in plain sorted name order, as relight matches ``.lp`` lines. Every
image is held to the pixel limit (:func:`formats.images.check_pixels`) from its header, before
it is decoded; :meth:`ImageStack.check_headers` checks a whole stack's headers at once.

Examples
--------
>>> import tempfile, pathlib
>>> import numpy as np
>>> folder = pathlib.Path(tempfile.mkdtemp())
>>> for name in ("led-002.png", "led-001.png", "notes.txt"):
...     _ = (folder / name).write_bytes(b"")
>>> [p.name for p in list_images(folder)]
['led-001.png', 'led-002.png']
>>> led_indices(["led-001.png", "led-017.png"])
[1, 17]
"""

from __future__ import annotations

import fnmatch
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from calib.errors import CalibrationError, CalibrationFileError, ImageReadError
from formats.images import check_pixels, read_header
from formats.jsonfile import read_json
from formats.images import read_image as read_image_file

#: File extensions read as images (lower case).
IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".tga", ".bmp", ".pgm", ".ppm", ".exr")


def natural_key(name: str) -> tuple:
    """Sort key that orders the numbers in names by value: ``img-2`` before ``img-10``.

    Examples
    --------
    >>> sorted(["chrome.10.tga", "chrome.2.tga", "Chrome.1.tga"], key=natural_key)
    ['Chrome.1.tga', 'chrome.2.tga', 'chrome.10.tga']
    """
    parts = re.split(r"(\d+)", name)
    return tuple((0, int(p), p) if p.isdigit() else (1, p.lower(), p) for p in parts), name


def list_images(folder, *, exclude: Sequence[str] = ()) -> list[Path]:
    """Return the image files of a folder in natural name order (``2`` before ``10``), minus
    ``exclude`` glob patterns.

    Raises
    ------
    CalibrationError
        When the folder does not exist or holds no image.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise CalibrationError(f"{folder}: not a folder")
    paths = [
        p for p in sorted(folder.iterdir(), key=lambda p: natural_key(p.name))
        if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS and not p.name.startswith(".")
        and not any(fnmatch.fnmatch(p.name, pattern) for pattern in exclude)
    ]
    if not paths:
        raise CalibrationError(f"{folder}: no images ({', '.join(IMAGE_EXTENSIONS)}) found")
    return paths


def read_image(path) -> np.ndarray:
    """Read an image with its bit depth: ``(H, W)`` grey or ``(H, W, 3)`` RGB, dtype as stored.

    The reader is :func:`formats.images.read_image` (alpha dropped); TGA and other formats
    OpenCV lacks are decoded by Pillow.

    Raises
    ------
    ImageReadError
        When the file cannot be read or decoded, or its header claims more pixels than
        :func:`formats.images.max_pixels` (checked before decoding).
    """
    return read_image_file(path, channels="stored", error=ImageReadError)


class ImageStack(Sequence):
    """A lazy, read-only sequence of images: ``stack[i]`` reads file ``i`` when asked.

    Parameters
    ----------
    paths : sequence of path
    """

    def __init__(self, paths):
        self.paths = [Path(p) for p in paths]

    def __len__(self) -> int:
        return len(self.paths)

    def check_headers(self) -> None:
        """Check every image's header before any is decoded (:func:`formats.images.read_header`).

        Each must be under the pixel limit and have the first one's size, bit depth and kind
        (grey or colour); a file no header parser knows is left to its decoder.

        Raises
        ------
        ImageReadError
            Naming the first file that breaks one of these.
        """
        first = first_path = None
        for path in self.paths:
            header = read_header(path, error=ImageReadError)
            if header is None:
                continue
            check_pixels(header.width, header.height, path, error=ImageReadError)
            if first is None:
                first, first_path = header, path
                continue
            if (header.width, header.height) != (first.width, first.height):
                raise ImageReadError(
                    f"{path}: image is {header.width}x{header.height} but {first_path.name} is "
                    f"{first.width}x{first.height}: all frames must have one size"
                )
            if header.kind != first.kind:
                raise ImageReadError(
                    f"{path}: {header.kind} image but {first_path.name} is {first.kind}: all frames must "
                    "be of one kind"
                )

    def __getitem__(self, index):
        if isinstance(index, slice):
            return ImageStack(self.paths[index])
        return read_image(self.paths[index])

    @property
    def names(self) -> list[str]:
        """Get the file names."""
        return [p.name for p in self.paths]


def read_lens(path) -> tuple[float, float] | None:
    """Return ``(focal_mm, sensor_width_mm)`` from an image's EXIF, or None when not there.

    The sensor width comes from ``FocalPlaneXResolution`` and its unit with the image width;
    without those tags the lens is unknown (a 35 mm-equivalent focal alone is not used).
    """
    try:
        from PIL import Image

        with Image.open(path) as handle:
            exif = handle.getexif()
            width = handle.size[0]
            sub = exif.get_ifd(0x8769) if exif else {}
    except Exception:
        return None
    tags = {**dict(exif or {}), **dict(sub or {})}
    focal, resolution, unit = tags.get(0x920A), tags.get(0xA20E), tags.get(0xA210, 2)
    pixels = tags.get(0xA002, width)
    try:
        focal, resolution, pixels = float(focal), float(resolution), float(pixels)
    except (TypeError, ValueError, ZeroDivisionError):
        return None
    per_unit = {2: 25.4, 3: 10.0, 4: 1.0}.get(int(unit), 25.4)
    if not (focal > 0 and resolution > 0 and pixels > 0):
        return None
    return focal, pixels / resolution * per_unit


def led_indices(names: Sequence[str]) -> list[int]:
    """Return the LED index of each file: the last number in its name (``led-017.png`` -> 17).

    When a name has no number, or two names give the same one, the files are numbered by
    position instead (0, 1, 2...).
    """
    found = []
    for name in names:
        numbers = re.findall(r"\d+", Path(name).stem)
        found.append(int(numbers[-1]) if numbers else None)
    if None in found or len(set(found)) != len(found):
        return list(range(len(names)))
    return found


def _rc_to_xy(entry, old: str, new: str, path) -> None:
    if not isinstance(entry, dict) or old not in entry:
        return
    value = entry.pop(old)
    if value is not None and not (isinstance(value, list) and len(value) == 2):
        raise CalibrationFileError(f"{path}: {old} must be a [row, col] pair, not {value!r}")
    entry[new] = None if value is None else [value[1], value[0]]


def read_calib_document(path) -> dict:
    """Read a ``calib.json`` (:mod:`calib.report`), any version, as the current version.

    Version 1 gave image points as ``(row, col)`` (``center_rc``, ``highlight_rc``); they are
    turned into the ``[x, y]`` of version 2 (``center_xy``, ``highlight_xy``).

    Raises
    ------
    CalibrationFileError
        One line naming the file: not JSON, not a calib.json, or a version this release does not know.

    Examples
    --------
    >>> import json, tempfile, pathlib
    >>> old = {"format": "rtiflow-calib", "format_version": 1, "spheres": [{"center_rc": [40.0, 120.0]}],
    ...        "lights": [{"spheres": [{"highlight_rc": [35.5, 118.0]}, {"failed": "no highlight"}]}]}
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "calib.json"
    >>> _ = path.write_text(json.dumps(old))
    >>> document = read_calib_document(path)
    >>> document["format_version"], document["spheres"][0]["center_xy"], document["lights"][0]["spheres"][0]
    (2, [120.0, 40.0], {'highlight_xy': [118.0, 35.5]})
    """
    document = read_json(path, error=CalibrationFileError, what="calibration document")
    if document.get("format") != "rtiflow-calib":
        raise CalibrationFileError(f"{path}: not an rtiflow calib.json (format is {document.get('format')!r})")
    version = document.get("format_version")
    if version not in (1, 2):
        raise CalibrationFileError(f"{path}: calib.json format_version {version!r} is not one this rtiflow reads (1, 2)")
    if version == 1:
        for sphere in document.get("spheres", []):
            _rc_to_xy(sphere, "center_rc", "center_xy", path)
            if isinstance(sphere.get("ellipse"), dict):
                _rc_to_xy(sphere["ellipse"], "center_rc", "center_xy", path)
        for light in document.get("lights", []):
            for item in light.get("spheres", []):
                _rc_to_xy(item, "highlight_rc", "highlight_xy", path)
        document["format_version"] = 2
    return document
