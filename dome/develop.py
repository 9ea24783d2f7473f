"""Developing a session's frames into linear 16-bit images that agree with each other.

RTI needs every frame of a stack developed the same way and linearly: twice the light must give
twice the pixel value. The recipe (:data:`RECIPE`) is rawpy's linear one with the two settings
that break stack consistency fixed: ``adjust_maximum_thr=0`` (LibRaw otherwise lowers the white
point per image to that image's own maximum) and one white balance for the whole stack (the first
frame's camera white balance, or a given one). Nothing is flipped (``user_flip=0``) and the
output stays in the camera's linear colour space by default.

Before demosaicing, the dark frame (``raw/dark.*``) is subtracted per raw sample; clipped samples
stay clipped and are counted. A white-target capture of the same dome (another session, same
LED indices) gives an optional flat field: per LED, a smooth polynomial fit of the white
target's brightness, turned into the gain that makes it uniform (its value at the image centre
is kept). JPEG and TIFF captures are accepted too (JPEG and 8-bit files are decoded from sRGB).

Output: ``developed/led-NNN.png`` (or ``.tiff``), 16-bit linear RGB, one per LED and nothing
else, plus sRGB previews in ``developed/previews/``; the folder is built aside and swapped in.

Examples
--------
>>> import numpy as np
>>> gain = flat_gain(np.dstack([np.linspace(0.5, 1.0, 64)[None, :].repeat(48, 0)] * 3))
>>> gain.shape, round(float(gain[24, 0]), 2), round(float(gain[24, 63]), 2)
((48, 64), 1.5, 0.75)
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import io
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from dome.errors import DevelopError, SessionError
from dome.frames import IMAGE_SUFFIXES, RAW_SUFFIXES
from dome.session import RAW_DIR, load_session, update_session

__all__ = ["DevelopResult", "RECIPE", "develop_frame", "develop_frames", "develop_session",
           "flat_gain", "srgb_encode", "stack_white_balance"]

#: The stack-consistent rawpy postprocess settings (white balance is added per stack).
RECIPE = dict(gamma=(1, 1), no_auto_bright=True, adjust_maximum_thr=0.0, output_bps=16,
              user_flip=0, highlight_mode=0)

_COLOR_SPACES = ("raw", "srgb")
_FORMATS = {"png": ".png", "tiff": ".tiff"}


@dataclasses.dataclass
class DevelopResult:
    """What :func:`develop_session` wrote.

    Attributes
    ----------
    files : dict of int to Path
        LED → developed image.
    previews : dict of int to Path
    clipped : dict of int to int
        LED → raw samples at the white level (before dark subtraction).
    white_balance : list of float
        The four multipliers used for the whole stack.
    dark : bool
        Whether a dark frame was subtracted.
    flat : str or None
        The white-target session used as flat field.
    """

    files: dict[int, Path]
    previews: dict[int, Path]
    clipped: dict[int, int]
    white_balance: list[float]
    dark: bool
    flat: str | None


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """Return the sRGB encoding (0..1) of linear values (clipped to 0..1).

    Examples
    --------
    >>> [round(float(v), 4) for v in srgb_encode(np.array([0.0, 0.0031308, 0.5, 1.0]))]
    [0.0, 0.0404, 0.7354, 1.0]
    """
    x = np.clip(np.asarray(linear, np.float32), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def _srgb_decode(encoded: np.ndarray) -> np.ndarray:
    x = np.asarray(encoded, np.float32)
    return np.where(x <= 0.04045, x / 12.92, np.power((x + 0.055) / 1.055, 2.4))


def _read_raw(path: Path):
    import rawpy

    try:
        return rawpy.imread(io.BytesIO(path.read_bytes()))
    except (rawpy.LibRawError, OSError) as exc:
        raise DevelopError(f"{path}: cannot be read as RAW ({exc})") from None


def camera_white_balance(path) -> list[float]:
    """Return the 4 camera white-balance multipliers of a RAW file, normalised to green = 1."""
    with _read_raw(Path(path)) as raw:
        wb = [float(v) for v in raw.camera_whitebalance]
    if wb[3] == 0:
        wb[3] = wb[1]
    if min(wb[:3]) <= 0:
        raise DevelopError(f"{path}: no usable camera white balance ({wb}); give one")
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
    import cv2

    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise DevelopError(f"{path}: not a readable image")
    if image.ndim == 2:
        image = np.dstack([image] * 3)
    image = cv2.cvtColor(image[..., :3], cv2.COLOR_BGR2RGB)
    if image.dtype == np.uint16 and path.suffix.lower() not in (".jpg", ".jpeg"):
        return image.astype(np.float32) / 65535.0, image.max() >= 65535
    return _srgb_decode(image.astype(np.float32) / 255.0), False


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


def flat_gain(white: np.ndarray, *, degree: int = 4) -> np.ndarray:
    """Return the smooth gain ``(H, W)`` that makes a white-target frame uniform.

    The brightness (mean of the channels) is fitted with a 2-D polynomial of ``degree`` on a
    coarse grid; the gain is the fit's value at the image centre divided by the fit.
    """
    white = np.asarray(white, np.float32)
    if white.ndim == 3:
        white = white.mean(axis=2)
    if white.ndim != 2 or min(white.shape) < 4:
        raise ValueError(f"white must be an image (H, W[, 3]), got shape {white.shape}")
    h, w = white.shape
    step = max(1, min(h, w) // 32)
    ys, xs = np.mgrid[0:h:step, 0:w:step]
    v = white[ys, xs].ravel()
    u = lambda a, n: 2.0 * a / max(n - 1, 1) - 1.0  # noqa: E731 - coordinates in [-1, 1]
    terms = [(i, j) for i in range(degree + 1) for j in range(degree + 1 - i)]
    design = np.stack([u(xs.ravel(), w) ** i * u(ys.ravel(), h) ** j for i, j in terms], axis=1)
    coef, *_ = np.linalg.lstsq(design, v, rcond=None)
    yy, xx = np.mgrid[0:h, 0:w]
    fit = sum(c * u(xx, w) ** i * u(yy, h) ** j for c, (i, j) in zip(coef, terms))
    center = sum(c * u((w - 1) / 2, w) ** i * u((h - 1) / 2, h) ** j for c, (i, j) in zip(coef, terms))
    fit = np.maximum(fit, 1e-3 * max(abs(center), 1e-6))
    return (center / fit).astype(np.float32)


def _frames(folder: Path) -> tuple[dict[int, Path], Path | None]:
    frames, dark = {}, None
    raw = folder / RAW_DIR
    for path in sorted(raw.iterdir()) if raw.is_dir() else []:
        if not path.is_file() or path.suffix.lower() not in RAW_SUFFIXES | IMAGE_SUFFIXES:
            continue
        if path.stem == "dark":
            dark = path
        elif path.stem.startswith("led-") and path.stem[4:].isdigit():
            frames[int(path.stem[4:])] = path
    return frames, dark


def _write(path: Path, rgb: np.ndarray) -> None:
    import cv2

    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise DevelopError(f"could not write {path}")


def stack_white_balance(session_dir) -> list[float] | None:
    """Return the white balance a session's stack is developed with: its first frame's.

    Every frame of a stack gets the same multipliers, so this is what workers developing parts
    of the stack (:func:`develop_frames`) must all be given. None for a JPEG/TIFF capture.
    """
    frames, _ = _frames(Path(session_dir))
    if not frames:
        raise SessionError(f"{Path(session_dir) / RAW_DIR}: no led-NNN frames to develop")
    first = frames[min(frames)]
    return camera_white_balance(first) if first.suffix.lower() in RAW_SUFFIXES else None


def _check_options(*, workers, fmt, output_color, wb) -> None:
    """Raise ValueError, naming the parameter, before anything is read or written."""
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    if fmt not in _FORMATS:
        raise ValueError(f"fmt must be one of {sorted(_FORMATS)}, got {fmt!r}")
    if output_color not in _COLOR_SPACES:
        raise ValueError(f"output_color must be one of {_COLOR_SPACES}, got {output_color!r}")
    if wb is not None and (len(wb) != 4 or min(wb) <= 0):
        raise ValueError(f"wb must be 4 positive multipliers (R, G, B, G2), got {wb}")


def develop_frames(session_dir, leds, *, out_dir, wb=None, flat=None, dark: bool = True,
                   output_color: str = "raw", fmt: str = "png", previews: bool = True,
                   workers: int = 1, progress: Callable[[int, int], None] | None = None
                   ) -> dict[int, int]:
    """Develop the frames of ``leds`` of a session into ``out_dir``; return LED → clipped.

    The unit of work of :func:`develop_session`, public so that a stack can be spread over
    processes or Dask workers: give each the same ``wb`` (:func:`stack_white_balance`) and
    its own ``leds``; ``out_dir`` (created) gets ``led-NNN.png`` and ``previews/led-NNN.jpg``.
    Files are written in place: point ``out_dir`` at a staging folder and rename it when
    every part is done.

    Parameters
    ----------
    session_dir : path
        A capture session folder.
    leds : sequence of int
        LEDs whose ``raw/led-NNN.*`` to develop.
    out_dir : path
        Where the developed files go.
    wb, flat, dark, output_color, fmt, previews, workers, progress
        As in :func:`develop_session`; ``wb`` default :func:`stack_white_balance`.
    """
    folder = Path(session_dir)
    _check_options(workers=workers, fmt=fmt, output_color=output_color, wb=wb)
    all_frames, dark_path = _frames(folder)
    leds = [int(i) for i in leds]
    absent = [i for i in leds if i not in all_frames]
    if absent:
        raise SessionError(f"{folder / RAW_DIR}: no frame for LEDs {absent[:10]}")
    frames = {i: all_frames[i] for i in leds}
    dark_path = dark_path if dark else None
    if wb is None:
        wb = stack_white_balance(folder)
    gains = _flat_gains(Path(flat), frames, wb=wb, output_color=output_color) if flat else {}
    out = Path(out_dir)
    (out / "previews").mkdir(parents=True, exist_ok=True)

    def one(led: int) -> tuple[int, int]:
        rgb, n = develop_frame(frames[led], wb=wb, dark_path=dark_path,
                               output_color=output_color, gain=gains.get(led))
        name = f"led-{led:03d}"
        _write(out / f"{name}{_FORMATS[fmt]}", rgb)
        if previews:
            preview = (srgb_encode(rgb.astype(np.float32) / 65535.0) * 255 + 0.5).astype(np.uint8)
            _write(out / "previews" / f"{name}.jpg", preview)
        return led, n

    clipped = {}
    with concurrent.futures.ThreadPoolExecutor(max_workers=workers) as pool:
        for done, (led, n) in enumerate(pool.map(one, leds), 1):
            clipped[led] = n
            if progress:
                progress(done, len(leds))
    return clipped


def develop_session(session_dir, *, workers: int = 2, wb=None, flat=None, dark: bool = True,
                    output_color: str = "raw", fmt: str = "png", previews: bool = True,
                    progress: Callable[[int, int], None] | None = None) -> DevelopResult:
    """Develop every ``raw/led-NNN.*`` of a session into ``developed/``.

    Parameters
    ----------
    session_dir : path
        A capture session folder.
    workers : int
        Frames developed at once (threads: LibRaw releases the GIL).
    wb : sequence of 4 float, optional
        White balance for the whole stack; default the first frame's camera white balance.
    flat : path, optional
        Session folder of a white-target capture with the same LED indices.
    dark : bool
        Subtract ``raw/dark.*`` when the session has one.
    output_color : {"raw", "srgb"}
    fmt : {"png", "tiff"}
    previews : bool
        Also write sRGB JPEG previews to ``developed/previews/``.
    progress : callable, optional
        ``progress(done, total)``.
    """
    folder = Path(session_dir)
    load_session(folder)
    _check_options(workers=workers, fmt=fmt, output_color=output_color, wb=wb)
    frames, dark_path = _frames(folder)
    if not frames:
        raise SessionError(f"{folder / RAW_DIR}: no led-NNN frames to develop")
    dark_path = dark_path if dark else None
    if wb is None:
        wb = stack_white_balance(folder)
    out = folder / "developed"
    work = Path(tempfile.mkdtemp(prefix=".developed-", dir=folder))
    files, shots = {}, {}
    try:
        clipped = develop_frames(folder, sorted(frames), out_dir=work, wb=wb, flat=flat,
                                 dark=dark, output_color=output_color, fmt=fmt,
                                 previews=previews, workers=workers, progress=progress)
        old = folder / ".developed-old"
        if out.exists():
            os.replace(out, old)
        os.replace(work, out)
        shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    for led in sorted(frames):
        files[led] = out / f"led-{led:03d}{_FORMATS[fmt]}"
        shots[led] = out / "previews" / f"led-{led:03d}.jpg"
    wb_list = [float(v) for v in wb] if wb is not None else None
    update_session(folder, develop={
        "recipe": {**{k: list(v) if isinstance(v, tuple) else v for k, v in RECIPE.items()},
                   "output_color": output_color, "format": fmt},
        "white_balance": wb_list, "dark": dark_path is not None and dark_path.name,
        "flat": str(flat) if flat else None,
        "frames": [{"led": led, "file": f"developed/{files[led].name}", "clipped": clipped[led]}
                   for led in sorted(frames)]})
    return DevelopResult(files, shots if previews else {}, clipped, wb_list or [], dark_path is not None,
                         str(flat) if flat else None)


def _flat_gains(flat_dir: Path, frames: dict[int, Path], *, wb, output_color) -> dict[int, np.ndarray]:
    load_session(flat_dir)
    white_frames, white_dark = _frames(flat_dir)
    missing = sorted(set(frames) - set(white_frames))
    if missing:
        raise DevelopError(f"flat-field session {flat_dir} has no frame for LEDs {missing[:10]}")
    gains = {}
    for led in frames:
        rgb, _ = develop_frame(white_frames[led], wb=wb, dark_path=white_dark,
                               output_color=output_color)
        gains[led] = flat_gain(rgb.astype(np.float32))
    return gains
