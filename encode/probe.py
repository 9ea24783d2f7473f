"""Image headers: size and bit depth of JPEG, PNG and TIFF files, read without decoding.

The encoder checks every input's header before decoding anything, so a stack whose images differ
in size or bit depth fails at once with the name of the first odd file.

Examples
--------
>>> import tempfile, pathlib, numpy as np, cv2
>>> path = pathlib.Path(tempfile.mkdtemp()) / "a.tif"
>>> _ = cv2.imwrite(str(path), np.zeros((2, 5, 3), np.uint16))
>>> probe_image(path)
ImageHeader(width=5, height=2, bits=16)
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

from PIL import Image

from encode.errors import InputError

__all__ = ["ImageHeader", "probe_image", "check_images"]


@dataclass(frozen=True)
class ImageHeader:
    """What an image file's header says: size and bits per sample (8, 16 or 32 for float)."""

    width: int
    height: int
    bits: int


def _png_header(data: bytes, path: Path) -> ImageHeader:
    if len(data) < 33 or data[12:16] != b"IHDR":
        raise InputError(f"{path}: not a readable PNG (no IHDR chunk)")
    width, height, bits = struct.unpack(">IIB", data[16:25])
    return ImageHeader(width, height, 16 if bits == 16 else 8)


_TIFF_TYPES = {3: ("H", 2), 4: ("I", 4)}


def _tiff_header(path: Path) -> ImageHeader:
    with open(path, "rb") as handle:
        head = handle.read(8)
        order = {b"II": "<", b"MM": ">"}.get(head[:2])
        if order is None or len(head) < 8 or struct.unpack(order + "H", head[2:4])[0] != 42:
            raise InputError(f"{path}: not a readable TIFF (bad header)")
        handle.seek(struct.unpack(order + "I", head[4:8])[0])
        count_bytes = handle.read(2)
        if len(count_bytes) < 2:
            raise InputError(f"{path}: not a readable TIFF (truncated directory)")
        (count,) = struct.unpack(order + "H", count_bytes)
        entries = handle.read(12 * count)
        tags = {}
        for k in range(len(entries) // 12):
            tag, kind, n = struct.unpack(order + "HHI", entries[12 * k : 12 * k + 8])
            if kind not in _TIFF_TYPES or n < 1:
                continue
            code, size = _TIFF_TYPES[kind]
            field = entries[12 * k + 8 : 12 * k + 12]
            if n * size > 4:  # the values live elsewhere; the field holds their offset
                handle.seek(struct.unpack(order + "I", field)[0])
                field = handle.read(size)
            if len(field) >= size:
                tags[tag] = struct.unpack(order + code, field[:size])[0]
    if 256 not in tags or 257 not in tags:
        raise InputError(f"{path}: not a readable TIFF (no image size)")
    bits = 32 if tags.get(339) == 3 else (16 if tags.get(258, 8) == 16 else 8)
    return ImageHeader(int(tags[256]), int(tags[257]), bits)


def probe_image(path) -> ImageHeader:
    """Read an image's size and bit depth from its header, without decoding it.

    Parameters
    ----------
    path : path-like
        A JPEG, PNG or TIFF file.

    Returns
    -------
    ImageHeader

    Raises
    ------
    InputError
        If the file is missing, empty or not an image of a supported kind.
    """
    path = Path(path)
    try:
        with open(path, "rb") as handle:
            start = handle.read(64)
    except FileNotFoundError:
        raise InputError(f"{path}: image not found") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read the image ({exc.strerror or exc})") from None
    if not start:
        raise InputError(f"{path}: empty file, not an image")
    if start.startswith(b"\x89PNG"):
        return _png_header(start, path)
    if start[:2] in (b"II", b"MM"):
        return _tiff_header(path)
    if start.startswith(b"\xff\xd8"):
        try:
            with Image.open(path) as image:
                width, height = image.size
        except Exception as exc:  # Pillow raises many kinds for a broken header
            raise InputError(f"{path}: corrupt JPEG header ({exc})") from None
        return ImageHeader(width, height, 8)
    raise InputError(f"{path}: not a JPEG, PNG or TIFF image")


def check_images(paths) -> ImageHeader:
    """Check that every image can be probed and that all share one size and one bit depth.

    Parameters
    ----------
    paths : sequence of path-like
        The stack's images.

    Returns
    -------
    ImageHeader
        The common header.

    Raises
    ------
    InputError
        Naming the first file that is missing, unreadable, or differs from the first image.
    """
    paths = [Path(p) for p in paths]
    if not paths:
        raise InputError("no input images")
    first = probe_image(paths[0])
    for path in paths[1:]:
        header = probe_image(path)
        if (header.width, header.height) != (first.width, first.height):
            raise InputError(
                f"{path}: image is {header.width}x{header.height} but {paths[0].name} is "
                f"{first.width}x{first.height}; all images must have the same size"
            )
        if header.bits != first.bits:
            raise InputError(
                f"{path}: {_depth(header.bits)} image but {paths[0].name} is {_depth(first.bits)}; "
                "all images must have the same bit depth"
            )
    return first


def _depth(bits: int) -> str:
    return "32-bit float" if bits == 32 else f"{bits}-bit"
