"""Checking a camera file before it becomes a frame: complete, readable, the right size, lit.

:func:`inspect_frame` reads a RAW (rawpy; DNG, NEF, CR2, ARW...) or an image (JPEG, TIFF, PNG)
and returns a :class:`FrameInfo` with its sha256, size and a brightness measure, or raises
:class:`FrameError` with a short ``reason`` (``truncated``, ``unreadable``, ``size``). A file
still being written is caught before any decoder sees it (TIFF strip offsets past the end of
the file, a JPEG without its end marker).

Examples
--------
>>> import numpy as np, tempfile, pathlib
>>> from dome.dng import encode_dng
>>> data = encode_dng(np.full((32, 48), 2000, np.uint16), black=256, white=4095)
>>> with tempfile.TemporaryDirectory() as tmp:
...     path = pathlib.Path(tmp, "IMG_0001.DNG"); _ = path.write_bytes(data)
...     info = inspect_frame(path, expected_size=(48, 32))
...     short = pathlib.Path(tmp, "IMG_0002.DNG"); _ = short.write_bytes(data[:-100])
...     try:
...         inspect_frame(short)
...     except FrameError as exc:
...         reason = exc.reason
>>> info.kind, (info.width, info.height), round(info.signal, 3), reason
('raw', (48, 32), 0.454, 'truncated')
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
from pathlib import Path

import numpy as np

from dome.dng import tiff_complete
from dome.errors import CaptureError
from formats.errors import ImageFileError
from formats.images import check_pixels

__all__ = ["FRAME_SUFFIXES", "IMAGE_SUFFIXES", "RAW_SUFFIXES", "FrameError", "FrameInfo",
           "check_raw_pixels", "inspect_frame", "sha256_bytes"]

RAW_SUFFIXES = frozenset({".dng", ".nef", ".nrw", ".cr2", ".cr3", ".arw", ".raf", ".orf", ".rw2",
                          ".pef", ".srw", ".3fr", ".iiq", ".erf", ".raw"})
IMAGE_SUFFIXES = frozenset({".jpg", ".jpeg", ".tif", ".tiff", ".png"})
FRAME_SUFFIXES = RAW_SUFFIXES | IMAGE_SUFFIXES


class FrameError(CaptureError):
    """A camera file that cannot be a frame; ``reason`` is a short code for the journal."""

    def __init__(self, reason: str, message: str) -> None:
        self.reason = reason
        super().__init__(message)


@dataclasses.dataclass(frozen=True)
class FrameInfo:
    """What :func:`inspect_frame` found.

    Attributes
    ----------
    path : Path
    sha256 : str
        Of the file's bytes.
    nbytes : int
    kind : {"raw", "image"}
    width, height : int
        Of the visible raw area or of the image.
    signal : float
        Mean level above black, as a fraction of the range (0 = black frame).
    clipped : int
        Raw samples (or pixel values) at the white level.
    """

    path: Path
    sha256: str
    nbytes: int
    kind: str
    width: int
    height: int
    signal: float
    clipped: int


def sha256_bytes(data: bytes) -> str:
    """Return the hex sha256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def check_raw_pixels(raw, path, *, error: type[Exception] = ImageFileError) -> None:
    """Refuse an open RAW whose header claims more pixels than the limit, before it is unpacked.

    LibRaw reads the header on open and allocates the image only when the pixels are asked
    for; ``raw.sizes`` (the sensor's and the output's) are checked with
    :func:`formats.images.check_pixels` (:func:`formats.images.max_pixels`, 268 megapixels
    unless ``RTIFLOW_MAX_PIXELS`` says otherwise).

    Raises
    ------
    error
        ``"<path>: RAW header claims 100000x100000 pixels ..."``.
    """
    sizes = raw.sizes
    for width, height in ((sizes.raw_width, sizes.raw_height), (sizes.width, sizes.height)):
        check_pixels(width, height, path, error=error, what="RAW header claims")


def _raw_stats(data: bytes, path: Path) -> tuple[int, int, float, int]:
    import rawpy

    try:
        with rawpy.imread(io.BytesIO(data)) as raw:
            try:
                check_raw_pixels(raw, path)
            except ImageFileError as exc:
                raise FrameError("size", str(exc)) from None
            visible = raw.raw_image_visible.astype(np.float32)
            colors = raw.raw_colors_visible.copy()
            black = np.asarray(raw.black_level_per_channel, np.float32)[colors]
            white = float(raw.white_level)
    except (rawpy.LibRawError, ValueError, OSError) as exc:
        raise FrameError("unreadable", f"{path}: not a readable RAW file ({exc})") from None
    height, width = visible.shape
    level = np.clip((visible - black) / np.maximum(white - black, 1.0), 0.0, None)
    return width, height, float(level.mean()), int(np.count_nonzero(visible >= white))


def _image_stats(data: bytes, path: Path) -> tuple[int, int, float, int]:
    import cv2

    suffix = path.suffix.lower()
    if suffix in (".jpg", ".jpeg") and not data.rstrip(b"\x00").endswith(b"\xff\xd9"):
        raise FrameError("truncated", f"{path}: JPEG has no end-of-image marker (incomplete)")
    if suffix == ".png" and b"IEND" not in data[-16:]:
        raise FrameError("truncated", f"{path}: PNG has no IEND chunk (incomplete)")
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise FrameError("unreadable", f"{path}: not a readable image")
    full = 65535.0 if image.dtype == np.uint16 else 255.0
    height, width = image.shape[:2]
    return width, height, float(image.mean() / full), int(np.count_nonzero(image >= full))


def inspect_frame(path, *, expected_size: tuple[int, int] | None = None,
                  data: bytes | None = None) -> FrameInfo:
    """Check one camera file and return its :class:`FrameInfo`.

    Parameters
    ----------
    path : path
        The file (its suffix picks the reader).
    expected_size : (int, int), optional
        Required ``(width, height)``.
    data : bytes, optional
        The file's bytes, if already read.

    Raises
    ------
    FrameError
        ``reason`` is ``missing``, ``type``, ``truncated``, ``unreadable`` or ``size``.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FRAME_SUFFIXES:
        raise FrameError("type", f"{path}: {suffix or 'no suffix'} is not a camera file type")
    if data is None:
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise FrameError("missing", f"{path}: cannot be read ({exc})") from None
    if suffix in (".dng", ".tif", ".tiff") and data[:4] not in (b"II*\x00", b"MM\x00*"):
        raise FrameError("unreadable", f"{path}: not a TIFF/DNG file")
    if suffix in (".dng", ".tif", ".tiff") and not tiff_complete(data):
        raise FrameError("truncated", f"{path}: image data runs past the end of the file "
                                      f"({len(data)} bytes: still being written or cut short)")
    if suffix in RAW_SUFFIXES:
        kind, (width, height, signal, clipped) = "raw", _raw_stats(data, path)
    else:
        kind, (width, height, signal, clipped) = "image", _image_stats(data, path)
    if expected_size is not None and (width, height) != tuple(expected_size):
        raise FrameError("size", f"{path}: frame is {width}x{height}, the session expects "
                                 f"{expected_size[0]}x{expected_size[1]}")
    return FrameInfo(path, sha256_bytes(data), len(data), kind, width, height, signal, clipped)
