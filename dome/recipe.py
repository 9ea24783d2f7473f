"""The development recipe and one frame developed with it: linear, 16-bit, stack-consistent.

:data:`RECIPE` is rawpy's linear postprocess with the two settings that break stack
consistency fixed (``adjust_maximum_thr=0``, and the white balance given per stack, see
:func:`dome.develop.stack_white_balance`); nothing is flipped. :func:`develop_frame` develops
one RAW file with it — dark frame subtracted per raw sample first, clipped samples kept clipped
and counted — or decodes a JPEG/TIFF/PNG capture to linear (JPEG and 8-bit files from sRGB).
Whole sessions are :mod:`dome.develop`'s; the flat-field gain is :mod:`dome.flatfield`'s.

Examples
--------
>>> import shutil, tempfile
>>> import cv2
>>> from pathlib import Path
>>> tmp = Path(tempfile.mkdtemp())
>>> _ = cv2.imwrite(str(tmp / "led-001.png"), np.full((4, 6, 3), 30000, np.uint16))
>>> rgb, clipped = develop_frame(tmp / "led-001.png")
>>> rgb.shape, rgb.dtype.name, int(rgb[0, 0, 0]), clipped
((4, 6, 3), 'uint16', 30000, 0)
>>> shutil.rmtree(tmp)
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

from dome.errors import DevelopError
from dome.frames import IMAGE_SUFFIXES, RAW_SUFFIXES, check_raw_pixels
from formats.colour import srgb_decode
from formats.images import read_image

__all__ = ["RECIPE", "camera_white_balance", "develop_frame"]

#: The stack-consistent rawpy postprocess settings (white balance is added per stack).
RECIPE = dict(gamma=(1, 1), no_auto_bright=True, adjust_maximum_thr=0.0, output_bps=16,
              user_flip=0, highlight_mode=0)

_COLOR_SPACES = ("raw", "srgb")


def _read_raw(path: Path):
    import rawpy

    try:
        raw = rawpy.imread(io.BytesIO(path.read_bytes()))
    except (rawpy.LibRawError, OSError) as exc:
        raise DevelopError(f"{path}: cannot be read as RAW ({exc})") from None
    try:  # the header's size, before LibRaw allocates anything of that size
        check_raw_pixels(raw, path, error=DevelopError)
    except BaseException:
        raw.close()
        raise
    return raw


def camera_white_balance(path) -> list[float]:
    """Return the 4 camera white-balance multipliers of a RAW file, normalised to green = 1."""
    with _read_raw(Path(path)) as raw:
        wb = [float(v) for v in raw.camera_whitebalance]
    if wb[3] == 0:
        wb[3] = wb[1]
    if not all(math.isfinite(v) for v in wb) or min(wb) <= 0 \
            or not all(v / wb[1] <= 64 for v in wb):
        raise DevelopError(f"{path}: no usable camera white balance ({wb}); give one (--wb)")
    return [v / wb[1] for v in wb]


def develop_frame(path, *, wb=None, dark_path=None, output_color: str = "raw",
                  gain: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """Develop one frame; return ``(rgb, clipped)``.

    Parameters
    ----------
    path : path
        RAW or image file.
    wb : sequence of 4 float, optional
        White balance multipliers (RAW only; default the file's own camera white balance).
    dark_path : path, optional
        Dark frame of the same kind and size, subtracted first.
    output_color : {"raw", "srgb"}
        Linear camera colour space, or linear sRGB primaries (RAW only).
    gain : ndarray of shape (H, W), optional
        Flat-field gain multiplied in.

    Returns
    -------
    rgb : ndarray of shape (H, W, 3), uint16
        Linear.
    clipped : int
        Raw samples (or pixel values) at the white level.
    """
    path = Path(path)
    if output_color not in _COLOR_SPACES:
        raise ValueError(f"output_color must be one of {_COLOR_SPACES}, got {output_color!r}")
    suffix = path.suffix.lower()
    if suffix in RAW_SUFFIXES:
        rgb, clipped = _develop_raw(path, wb, dark_path, output_color)
    elif suffix in IMAGE_SUFFIXES:
        rgb, clipped = _develop_image(path, dark_path)
    else:
        raise DevelopError(f"{path}: {suffix} is neither a RAW nor an image type")
    if gain is not None:
        if gain.shape != rgb.shape[:2]:
            raise DevelopError(f"{path}: flat field is {gain.shape}, frame is {rgb.shape[:2]}")
        rgb = np.clip(rgb.astype(np.float32) * gain[..., None] + 0.5, 0, 65535).astype(np.uint16)
    return rgb, clipped


def _develop_raw(path: Path, wb, dark_path, output_color: str) -> tuple[np.ndarray, int]:
    import rawpy

    # LibRaw reads lazily: a truncated file fails on the first pixel access, not on open, and
    # its errors (LibRawIOError(b'Input/output error')...) name no file
    try:
        return _develop_raw_unchecked(path, wb, dark_path, output_color)
    except rawpy.LibRawError as exc:
        detail = exc.args[0].decode("ascii", "replace") if exc.args and isinstance(
            exc.args[0], bytes) else str(exc)
        problem = "truncated or damaged" if isinstance(exc, rawpy.LibRawIOError) else "unreadable"
        raise DevelopError(f"{path}: LibRaw could not develop it, the RAW data is {problem} "
                           f"({type(exc).__name__}: {detail})") from None


def _develop_raw_unchecked(path: Path, wb, dark_path, output_color: str) -> tuple[np.ndarray, int]:
    import rawpy

    with _read_raw(path) as raw:
        white = raw.white_level
        visible = raw.raw_image_visible
        clipped = int(np.count_nonzero(visible >= white))
        if dark_path is not None:
            with _read_raw(Path(dark_path)) as dark_raw:
                try:
                    dark = dark_raw.raw_image_visible.astype(np.int32)
                except rawpy.LibRawError as exc:
                    raise DevelopError(f"{dark_path}: dark frame cannot be read "
                                       f"({type(exc).__name__}: {exc})") from None
            if dark.shape != visible.shape:
                raise DevelopError(f"{dark_path}: dark frame is {dark.shape}, {path} is "
                                   f"{visible.shape}")
            black = np.asarray(raw.black_level_per_channel, np.int32)[raw.raw_colors_visible]
            values = visible.astype(np.int32)
            subtracted = np.clip(values - dark + black, 0, white)
            visible[:] = np.where(values >= white, white, subtracted).astype(visible.dtype)
        if wb is None:
            wb = list(raw.camera_whitebalance)
            wb[3] = wb[3] or wb[1]
        space = rawpy.ColorSpace.raw if output_color == "raw" else rawpy.ColorSpace.sRGB
        rgb = raw.postprocess(user_wb=[float(v) for v in wb], output_color=space, **RECIPE)
    return rgb, clipped


def _read_image(path: Path) -> tuple[np.ndarray, bool]:
    image = read_image(path, channels="rgb", error=DevelopError)
    if image.dtype == np.uint16 and path.suffix.lower() not in (".jpg", ".jpeg"):
        return image.astype(np.float32) / 65535.0, image.max() >= 65535
    return srgb_decode(image.astype(np.float32) / np.float32(255.0)), False


def _develop_image(path: Path, dark_path) -> tuple[np.ndarray, int]:
    linear, _ = _read_image(path)
    clipped = int(np.count_nonzero(linear >= 1.0))
    if dark_path is not None:
        dark, _ = _read_image(Path(dark_path))
        if dark.shape != linear.shape:
            raise DevelopError(f"{dark_path}: dark frame is {dark.shape[:2]}, {path} is "
                               f"{linear.shape[:2]}")
        linear = np.where(linear >= 1.0, 1.0, np.clip(linear - dark, 0.0, 1.0))
    return (linear * 65535 + 0.5).astype(np.uint16), clipped

