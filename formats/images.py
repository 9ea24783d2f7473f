"""One image reader for every package: 8/16-bit PNG and TIFF, 32-bit float TIFF, JPEG.

The library is OpenCV (``cv2.imdecode`` with ``IMREAD_UNCHANGED``), for four reasons:

- it keeps the bit depth of 16-bit *colour* PNG and TIFF files, the developed stacks rtiflow
  writes; Pillow opens those only as 8-bit RGB (it has no 16-bit RGB mode);
- it applies no EXIF orientation: every frame of a stack comes from one camera pose, and
  relight ignores the tag too;
- it has no decompression-bomb limit to lift for 24-megapixel captures;
- it decodes from a byte buffer, so a name with any character reads as it is.

Formats OpenCV lacks (TGA, as in the chrome-ball sets) fall back to Pillow. A JPEG whose last
scan has no end-of-image marker after it is refused (libjpeg would fill the missing rows grey
and say nothing), and so is a PNG whose chunks end before ``IEND`` or whose critical chunks fail
their CRC (libpng would print its own line on stderr before it fails).

**The pixel limit.** Before anything is decoded, :func:`read_header` reads the size the file
claims (PNG ``IHDR``, JPEG ``SOFn``, TIFF's first directory; Pillow's header parser for the
rest) and :func:`check_pixels` refuses more than :func:`max_pixels` pixels, so a crafted header
("100000x100000") is one error line, not a 30 GB allocation or a crash inside OpenCV (formats
only Pillow reads, such as TGA, also meet Pillow's own limit of about 179 megapixels). Every
package that reads image sizes first (the encoder's header check, its pixel stack, the
calibration's frames, the developer's RAW files) calls :func:`check_pixels` too.

What a stack may mix is decided by its readers, from :class:`Header`: the encoder and the
calibration take one size, one bit depth and one kind (all grey or all colour) per stack; an
all-grey stack is promoted to RGB; an alpha channel is dropped (RTI has no transparency).

Examples
--------
>>> import tempfile, pathlib, numpy as np, cv2
>>> path = pathlib.Path(tempfile.mkdtemp()) / "a.png"
>>> _ = cv2.imwrite(str(path), np.array([[[0, 0, 65535]]], np.uint16))  # OpenCV writes BGR
>>> image = read_image(path)
>>> image.dtype, image.shape, image[0, 0].tolist()
(dtype('uint16'), (1, 1, 3), [65535, 0, 0])
>>> read_header(path)
Header(width=1, height=1, channels=3, bits=16, format='PNG')
>>> read_image(path.with_name("none.png"))  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
formats.errors.ImageFileError: .../none.png: image not found
"""

from __future__ import annotations

import os
import struct
import warnings
import zlib
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from formats.errors import ImageFileError

__all__ = [
    "read_image",
    "read_header",
    "check_pixels",
    "max_pixels",
    "Header",
    "full_scale",
    "SAMPLE_TYPES",
    "MAX_PIXELS",
    "MAX_PIXELS_ENV",
]

#: The sample types an image may have once read.
SAMPLE_TYPES = (np.dtype(np.uint8), np.dtype(np.uint16), np.dtype(np.float32))

#: ``channels=`` choices: RGB, BGR (OpenCV's order, for code that stays in OpenCV), or as stored
#: (a grey image stays ``(H, W)``).
CHANNELS = ("rgb", "bgr", "stored")

#: The largest image, in pixels, any rtiflow reader accepts by default: 2**28 = 268 435 456
#: (268 megapixels). It is above every single-shot camera a museum uses (a 150-megapixel
#: medium-format back, a 100-megapixel GFX, a 61-megapixel full-frame body) with room to spare,
#: and below OpenCV's own decoder limit (2**30), past which it fails inside ``imdecode``. One
#: 16-bit RGB frame at the limit is 1.5 GiB decoded, a bundle of 18 planes 4.5 GiB: a header
#: claiming more is far more likely corrupt or hostile than a real capture. Larger stitched
#: captures set :data:`MAX_PIXELS_ENV`.
MAX_PIXELS = 1 << 28

#: The environment variable that replaces :data:`MAX_PIXELS` (a positive integer, read at every
#: check, so a test or a batch can change it without a restart).
MAX_PIXELS_ENV = "RTIFLOW_MAX_PIXELS"


@dataclass(frozen=True)
class Header:
    """What an image file's header claims, read without decoding the pixels.

    Attributes
    ----------
    width, height : int
        Size in pixels.
    channels : int
        Channels the reader gives before any conversion: 1 grey, 3 colour, 4 colour with alpha
        (a palette PNG counts 3, a grey+alpha PNG 4: OpenCV decodes them so).
    bits : int
        8, 16, or 32 for floating point samples.
    format : str
        ``"PNG"``, ``"JPEG"``, ``"TIFF"`` or Pillow's name of the format.
    """

    width: int
    height: int
    channels: int
    bits: int
    format: str

    @property
    def grey(self) -> bool:
        """Get whether the image is grey (one channel), not colour."""
        return self.channels == 1

    @property
    def kind(self) -> str:
        """Get ``"grey"`` or ``"colour"``, with the bit depth: ``"16-bit colour"``."""
        depth = "32-bit float" if self.bits == 32 else f"{self.bits}-bit"
        return f"{depth} {'grey' if self.grey else 'colour'}"


def max_pixels() -> int:
    """Return the pixel limit: :data:`MAX_PIXELS_ENV` when set, else :data:`MAX_PIXELS`.

    Raises
    ------
    ValueError
        The variable is set but is not a positive integer (``"300000000"``, ``"3e8"``).

    Examples
    --------
    >>> max_pixels() == int(os.environ.get(MAX_PIXELS_ENV) or MAX_PIXELS)
    True
    """
    raw = os.environ.get(MAX_PIXELS_ENV)
    if raw is None or not raw.strip():
        return MAX_PIXELS
    try:
        value = float(raw.strip().replace("_", ""))
    except ValueError:
        value = float("nan")
    if not (value >= 1 and value == int(value) and value < 2**63):
        raise ValueError(f"{MAX_PIXELS_ENV}={raw!r}: must be a positive integer number of pixels")
    return int(value)


def check_pixels(width, height, path, *, error: type[Exception] = ImageFileError,
                 what: str = "image claims") -> None:
    """Refuse an image of ``width`` × ``height`` unless it has 1 to :func:`max_pixels` pixels.

    Call it with the size a header claims, before any allocation of that size.

    Parameters
    ----------
    width, height : int
        The claimed size.
    path : str or path-like
        What the message names (a file, or ``"bundle/info.json"``).
    error : exception class, optional
        What to raise (a library passes its own type).
    what : str, optional
        The words between the name and the size in the message.

    Raises
    ------
    error
        ``"<path>: image claims 100000x100000 pixels (10000 megapixels), over the limit of
        268 megapixels (RTIFLOW_MAX_PIXELS raises it)"``, or an empty size; also when
        :data:`MAX_PIXELS_ENV` is not a positive integer.

    Examples
    --------
    >>> check_pixels(6000, 4000, "led-001.png")
    >>> check_pixels(100000, 100000, "led-001.png")
    Traceback (most recent call last):
    ...
    formats.errors.ImageFileError: led-001.png: image claims 100000x100000 pixels (10000 megapixels), over the limit of 268 megapixels (RTIFLOW_MAX_PIXELS raises it)
    """
    try:
        limit = max_pixels()
    except ValueError as exc:
        raise error(f"{path}: cannot check the image size: {exc}") from None
    width, height = int(width), int(height)
    if width < 1 or height < 1:
        raise error(f"{path}: {what} {width}x{height} pixels, an empty image")
    if width * height > limit:
        raise error(
            f"{path}: {what} {width}x{height} pixels ({_megapixels(width * height)} megapixels), over the "
            f"limit of {_megapixels(limit)} megapixels ({MAX_PIXELS_ENV} raises it)"
        )


def _megapixels(pixels: int) -> str:
    mega = pixels / 1e6
    return f"{mega:.0f}" if mega >= 10 else f"{mega:.3g}"


# --------------------------------------------------------------------------- headers

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_CHANNELS = {0: 1, 2: 3, 3: 3, 4: 4, 6: 4}  # colour type -> channels OpenCV gives
#: JPEG start-of-frame markers: C0..CF but DHT (C4), JPG (C8) and DAC (CC).
_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}


def _png_header(handle, path: Path, error) -> Header:
    head = handle.read(33)
    if len(head) < 33 or head[12:16] != b"IHDR" or struct.unpack(">I", head[8:12])[0] != 13:
        raise error(f"{path}: not a readable PNG (no IHDR chunk at its start)")
    width, height, depth, colour = struct.unpack(">IIBB", head[16:26])
    if colour not in _PNG_CHANNELS:
        raise error(f"{path}: not a readable PNG (colour type {colour})")
    return Header(width, height, _PNG_CHANNELS[colour], 16 if depth == 16 else 8, "PNG")


def _jpeg_header(handle, path: Path, error) -> Header | None:
    handle.seek(2)
    while True:
        byte = handle.read(1)
        if not byte:
            raise error(f"{path}: truncated JPEG (no frame header)")
        if byte != b"\xff":
            raise error(f"{path}: corrupt JPEG (no marker where one must be)")
        marker = handle.read(1)
        while marker == b"\xff":  # fill bytes
            marker = handle.read(1)
        if not marker:
            raise error(f"{path}: truncated JPEG (no frame header)")
        code = marker[0]
        if code == 0x01 or 0xD0 <= code <= 0xD8:  # markers without a length
            continue
        if code in (0xD9, 0xDA):
            raise error(f"{path}: corrupt JPEG (no frame header before the image data)")
        raw = handle.read(2)
        if len(raw) < 2 or struct.unpack(">H", raw)[0] < 2:
            raise error(f"{path}: truncated JPEG (a marker segment is cut short)")
        length = struct.unpack(">H", raw)[0]
        if code in _SOF:
            frame = handle.read(6)
            if len(frame) < 6:
                raise error(f"{path}: truncated JPEG (the frame header is cut short)")
            precision, height, width, components = struct.unpack(">BHHB", frame)
            if height == 0:  # the height comes later, in a DNL marker: the decoder decides
                return None
            return Header(width, height, 1 if components == 1 else 3, 8 if precision <= 8 else 16, "JPEG")
        handle.seek(length - 2, os.SEEK_CUR)


_TIFF_TYPES = {3: ("H", 2), 4: ("I", 4)}


def _tiff_header(handle, path: Path, error) -> Header | None:
    head = handle.read(8)
    order = {b"II": "<", b"MM": ">"}[head[:2]]
    magic = struct.unpack(order + "H", head[2:4])[0]
    if magic == 43:  # BigTIFF: left to the decoder (and OpenCV's own limit)
        return None
    if magic != 42:
        raise error(f"{path}: not a readable TIFF (bad header)")
    handle.seek(struct.unpack(order + "I", head[4:8])[0])
    count_bytes = handle.read(2)
    if len(count_bytes) < 2:
        raise error(f"{path}: not a readable TIFF (truncated directory)")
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
        raise error(f"{path}: not a readable TIFF (no image size)")
    samples = tags.get(277, 1)
    channels = 3 if tags.get(262) == 3 else (1 if samples == 1 else (4 if samples >= 4 or samples == 2 else 3))
    bits = 32 if tags.get(339) == 3 else (16 if tags.get(258, 8) == 16 else 8)
    return Header(int(tags[256]), int(tags[257]), channels, bits, "TIFF")


def _pillow_header(path: Path, error) -> Header | None:
    from PIL import Image

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path) as handle:
                (width, height), mode, name = handle.size, handle.mode, handle.format or "image"
    except Image.DecompressionBombError:
        limit = 2 * (Image.MAX_IMAGE_PIXELS or 0)
        raise error(f"{path}: image claims more than {limit} pixels ({_megapixels(limit)} megapixels), "
                    "over the limit of its decoder (Pillow)") from None
    except (OSError, ValueError, SyntaxError, struct.error):
        return None
    channels = 1 if mode in ("1", "L", "I", "F") or mode.startswith("I;") else 3
    bits = 32 if mode == "F" else (16 if mode.startswith("I") else 8)
    return Header(width, height, channels, bits, name)


def read_header(path, *, error: type[Exception] = ImageFileError) -> Header | None:
    """Read the size, channels and bit depth an image file's header claims, without decoding it.

    PNG, JPEG and TIFF headers are parsed here (a few hundred bytes read; no Pillow
    decompression-bomb check stands in the way); other formats through Pillow's header parser.

    Parameters
    ----------
    path : path-like
    error : exception class, optional
        What to raise (a library passes its own type).

    Returns
    -------
    Header or None
        None when no parser recognises the file (the decoder then decides).

    Raises
    ------
    error
        Missing, empty, a folder, or a PNG/JPEG/TIFF whose header is cut short or broken.

    Examples
    --------
    >>> import tempfile, pathlib, numpy as np, cv2
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "g.jpg"
    >>> _ = cv2.imwrite(str(path), np.zeros((4, 6), np.uint8))
    >>> read_header(path)
    Header(width=6, height=4, channels=1, bits=8, format='JPEG')
    """
    path = Path(path)
    try:
        with open(path, "rb") as handle:
            start = handle.read(8)
            if len(start) < 8:
                raise error(f"{path}: empty or truncated file, not an image")
            handle.seek(0)
            if start == _PNG_SIGNATURE:
                return _png_header(handle, path, error)
            if start[:2] == b"\xff\xd8":
                return _jpeg_header(handle, path, error)
            if start[:2] in (b"II", b"MM"):
                return _tiff_header(handle, path, error)
    except FileNotFoundError:
        raise error(f"{path}: image not found") from None
    except IsADirectoryError:
        raise error(f"{path}: is a folder, not an image") from None
    except OSError as exc:
        raise error(f"{path}: cannot read the image ({exc.strerror or exc})") from None
    return _pillow_header(path, error)


def full_scale(dtype) -> float:
    """Return the value of full white for a sample type: 255, 65535, or 1.0 for floats.

    Examples
    --------
    >>> full_scale(np.uint8), full_scale(np.uint16), full_scale(np.float32)
    (255.0, 65535.0, 1.0)
    """
    return {np.dtype(np.uint8): 255.0, np.dtype(np.uint16): 65535.0}.get(np.dtype(dtype), 1.0)


def _read_bytes(path: Path, error) -> np.ndarray:
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except FileNotFoundError:
        raise error(f"{path}: image not found") from None
    except IsADirectoryError:
        raise error(f"{path}: is a folder, not an image") from None
    except OSError as exc:
        raise error(f"{path}: cannot read the image ({exc.strerror or exc})") from None
    if data.size < 8:
        raise error(f"{path}: empty or truncated file, not an image")
    return data


def _decode_with_pillow(path: Path, error) -> np.ndarray | None:
    """Decode a format OpenCV does not read (TGA...); None if Pillow cannot either."""
    from PIL import Image

    try:
        with warnings.catch_warnings():  # the size was checked against rtiflow's own limit
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path) as handle:
                if handle.mode in ("P", "CMYK", "YCbCr", "LA", "PA", "RGBA"):
                    handle = handle.convert("RGB")
                image = np.asarray(handle)
    except (OSError, ValueError, SyntaxError, struct.error, Image.DecompressionBombError):
        return None
    return image[..., ::-1] if image.ndim == 3 else image  # BGR, as OpenCV gives


def _check_png_chunks(data: np.ndarray, path: Path, error) -> None:
    """Refuse a PNG (its bytes) cut short or damaged: see :func:`check_png_chunks`."""
    view = memoryview(data)
    check_png_chunks(lambda offset, length: view[offset : offset + length], data.size, path, error)


#: Bytes of a chunk checked at once (its CRC is computed piece by piece).
_CRC_PIECE = 1 << 20


def check_png_chunks(read, size: int, path, error) -> None:
    """Refuse a PNG cut short or damaged: its chunks must reach ``IEND`` inside the file, and
    every critical chunk (``IHDR``, ``PLTE``, ``IDAT``, ``IEND``) must match its CRC.

    libpng would refuse these too, but print its own line on stderr first. ``read(offset,
    length)`` gives the file's bytes (from memory, or ``os.pread`` for a file read in bands), at
    most a MiB at a time.
    """
    offset = 8
    while offset + 12 <= size:
        length, kind = struct.unpack(">I4s", bytes(read(offset, 8)))
        end = offset + 12 + length
        if end > size:
            break
        if kind[:1].isupper():  # a critical chunk: its CRC guards what the decoder reads
            crc = zlib.crc32(kind)
            for at in range(offset + 8, end - 4, _CRC_PIECE):
                crc = zlib.crc32(read(at, min(_CRC_PIECE, end - 4 - at)), crc)
            (stored,) = struct.unpack(">I", bytes(read(end - 4, 4)))
            if crc != stored:
                name = kind.decode("latin-1")
                raise error(f"{path}: corrupt or unreadable image (PNG chunk {name} at byte {offset} fails its CRC check)")
        if kind == b"IEND":
            return
        offset = end
    raise error(f"{path}: corrupt or unreadable image (truncated PNG: its chunks end before an IEND chunk)")


def read_image(path, *, channels: str = "rgb", error: type[Exception] = ImageFileError) -> np.ndarray:
    """Read an image file with its bit depth kept.

    Parameters
    ----------
    path : path-like
    channels : {"rgb", "bgr", "stored"}, optional
        ``"rgb"`` (default) and ``"bgr"`` always give ``(H, W, 3)`` (grey is repeated); ``"stored"``
        gives ``(H, W)`` for a grey image and ``(H, W, 3)`` RGB for a colour one. An alpha
        channel is dropped.
    error : exception class, optional
        What to raise (a library passes its own type); the message is the same.

    Returns
    -------
    ndarray of dtype uint8, uint16 or float32

    Raises
    ------
    error
        ``"<path>: <problem>"``: missing, empty, truncated JPEG, undecodable, unsupported
        channel count or sample type, or a header that claims more than :func:`max_pixels`
        pixels (checked before the file is decoded).
    """
    if channels not in CHANNELS:
        raise ValueError(f"channels must be one of {CHANNELS}, got {channels!r}")
    path = Path(path)
    header = read_header(path, error=error)
    if header is not None:
        check_pixels(header.width, header.height, path, error=error)
    data = _read_bytes(path, error)
    if data[:8].tobytes() == _PNG_SIGNATURE:
        _check_png_chunks(data, path, error)
    if data[0] == 0xFF and data[1] == 0xD8:
        raw = data.tobytes()
        if raw.rfind(b"\xff\xda") < 0:
            raise error(f"{path}: truncated JPEG (no image data after its header)")
        if raw.rfind(b"\xff\xd9") < raw.rfind(b"\xff\xda"):
            raise error(f"{path}: truncated JPEG (no end-of-image marker after the last scan)")
    try:
        image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    except cv2.error:  # OpenCV's own limits, a header its decoder refuses
        image = None
    if image is None:
        image = _decode_with_pillow(path, error)
    if image is None:
        raise error(f"{path}: corrupt or unreadable image (cannot decode it)")
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[..., 0]
    if image.ndim == 3 and image.shape[2] not in (3, 4):
        raise error(f"{path}: {image.shape[2]} channels, expected grey, RGB or RGBA")
    if image.dtype not in SAMPLE_TYPES:
        raise error(f"{path}: unsupported sample type {image.dtype}")
    grey = image.ndim == 2
    if grey and channels == "stored":
        return image
    conversion = {
        (True, "rgb"): cv2.COLOR_GRAY2RGB,
        (True, "bgr"): cv2.COLOR_GRAY2BGR,
        (False, "rgb"): cv2.COLOR_BGR2RGB if image.shape[-1] == 3 else cv2.COLOR_BGRA2RGB,
        (False, "stored"): cv2.COLOR_BGR2RGB if image.shape[-1] == 3 else cv2.COLOR_BGRA2RGB,
        (False, "bgr"): None if image.shape[-1] == 3 else cv2.COLOR_BGRA2BGR,
    }[grey, channels]
    return image if conversion is None else cv2.cvtColor(image, conversion)
