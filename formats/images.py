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
and say nothing).

Examples
--------
>>> import tempfile, pathlib, numpy as np, cv2
>>> path = pathlib.Path(tempfile.mkdtemp()) / "a.png"
>>> _ = cv2.imwrite(str(path), np.array([[[0, 0, 65535]]], np.uint16))  # OpenCV writes BGR
>>> image = read_image(path)
>>> image.dtype, image.shape, image[0, 0].tolist()
(dtype('uint16'), (1, 1, 3), [65535, 0, 0])
>>> read_image(path.with_name("none.png"))  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
formats.errors.ImageFileError: .../none.png: image not found
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from formats.errors import ImageFileError

__all__ = ["read_image", "full_scale", "SAMPLE_TYPES"]

#: The sample types an image may have once read.
SAMPLE_TYPES = (np.dtype(np.uint8), np.dtype(np.uint16), np.dtype(np.float32))

#: ``channels=`` choices: RGB, BGR (OpenCV's order, for code that stays in OpenCV), or as stored
#: (a grey image stays ``(H, W)``).
CHANNELS = ("rgb", "bgr", "stored")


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
        with Image.open(path) as handle:
            if handle.mode in ("P", "CMYK", "YCbCr", "LA", "PA", "RGBA"):
                handle = handle.convert("RGB")
            image = np.asarray(handle)
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError):
        return None
    return image[..., ::-1] if image.ndim == 3 else image  # BGR, as OpenCV gives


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
        channel count or sample type.
    """
    if channels not in CHANNELS:
        raise ValueError(f"channels must be one of {CHANNELS}, got {channels!r}")
    path = Path(path)
    data = _read_bytes(path, error)
    if data[0] == 0xFF and data[1] == 0xD8:
        raw = data.tobytes()
        if raw.rfind(b"\xff\xd9") < raw.rfind(b"\xff\xda"):
            raise error(f"{path}: truncated JPEG (no end-of-image marker after the last scan)")
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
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
