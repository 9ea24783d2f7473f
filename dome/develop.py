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

One frame's development is :mod:`dome.recipe` (:func:`develop_frame`, :data:`RECIPE`), the
flat-field gain :mod:`dome.flatfield` (:func:`flat_gain`); both are re-exported here.

Output: ``developed/led-NNN.png`` (or ``.tiff``), 16-bit linear RGB, one per LED, plus sRGB
previews in ``developed/previews/``. The folder is built aside and swapped in whole, and every
file of the old one that develop does not write itself (``lights.lp``, ``calib.json``,
``calib-contact.png``...) is kept, byte for byte (:mod:`dome.developed`).

Before anything is developed, every frame the journal records is checked against its journaled
sha256: a captured frame that is missing, damaged or replaced (a corrupt RAW would otherwise
develop into a black image without a word) is refused, naming the file; so are two files for
one LED, and a RAW whose header claims more pixels than :func:`formats.images.max_pixels`.

Examples
--------
>>> develop_frames("session", [1, 2], out_dir="out", workers=0)
Traceback (most recent call last):
...
ValueError: workers must be a positive integer, got 0
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from dome.developed import check_target, replacing
from dome.errors import DevelopError, SessionError
from dome.flatfield import flat_gain
from dome.frames import IMAGE_SUFFIXES, RAW_SUFFIXES, sha256_bytes
from dome.recipe import _COLOR_SPACES, RECIPE, camera_white_balance, develop_frame
from dome.session import RAW_DIR, journaled_frames, load_session, update_session
from formats.colour import srgb_encode

__all__ = ["DevelopResult", "MAX_WB", "RECIPE", "camera_white_balance", "develop_frame",
           "develop_frames", "develop_session", "flat_gain", "stack_white_balance", "verify_frames"]

_FORMATS = {"png": ".png", "tiff": ".tiff"}
#: The largest white-balance multiplier accepted (LibRaw's own are a few units).
MAX_WB = 64.0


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


def _frames(folder: Path) -> tuple[dict[int, Path], Path | None]:
    """The ``raw/led-NNN.*`` frames by LED and ``raw/dark.*``; two files for one LED are refused."""
    frames, dark = {}, None
    raw = folder / RAW_DIR
    for path in sorted(raw.iterdir()) if raw.is_dir() else []:
        if not path.is_file() or path.suffix.lower() not in RAW_SUFFIXES | IMAGE_SUFFIXES:
            continue
        if path.stem == "dark":
            if dark is not None:
                raise DevelopError(f"{raw}: two dark frames, {dark.name} and {path.name}; keep one")
            dark = path
        elif path.stem.startswith("led-") and path.stem[4:].isdigit():
            led = int(path.stem[4:])
            if led in frames:
                raise DevelopError(f"{raw}: two frames for LED {led}, {frames[led].name} and "
                                   f"{path.name}; keep one")
            frames[led] = path
    return frames, dark


def verify_frames(session_dir) -> None:
    """Check every frame the journal records against the file in ``raw/``.

    A frame is developed only as it was captured: one whose file is missing, or whose bytes no
    longer have the journaled sha256 (damaged, truncated, replaced), is refused. Frames the
    journal does not know (a session put together by hand) are developed as they are.

    Raises
    ------
    DevelopError
        Naming the first such frame.
    SessionError
        The journal itself is damaged.
    """
    folder = Path(session_dir)
    records, dark_record, _ = journaled_frames(folder)
    for what, record in sorted(records.items()) + ([("dark", dark_record)] if dark_record else []):
        path = folder / record["file"]
        label = "dark frame" if what == "dark" else f"LED {what}"
        if not path.is_file():
            raise DevelopError(f"{path}: missing, but the journal records it as the captured "
                               f"{label}; restore it, or shoot it again with rtiflow capture --resume")
        if sha256_bytes(path.read_bytes()) != record["sha256"]:
            raise DevelopError(f"{path}: its sha256 no longer matches the journal: the captured "
                               f"{label} was damaged or replaced after the capture; restore it "
                               f"from a backup (nothing was developed)")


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
    if wb is not None:
        try:
            values = [float(v) for v in wb]
        except (TypeError, ValueError):
            raise ValueError(f"wb must be 4 positive multipliers (R, G, B, G2), got {wb}") from None
        if len(values) != 4 or not all(math.isfinite(v) and 0 < v <= MAX_WB for v in values):
            raise ValueError(f"wb must be 4 positive multipliers (R, G, B, G2), each finite and at "
                             f"most {MAX_WB:g}, got {wb}")


def develop_frames(session_dir, leds, *, out_dir, wb=None, flat=None, dark: bool = True,
                   output_color: str = "raw", fmt: str = "png", previews: bool = True,
                   workers: int = 1, progress: Callable[[int, int], None] | None = None
                   ) -> dict[int, int]:
    """Develop the frames of ``leds`` of a session into ``out_dir``; return LED → clipped.

    The unit of work of :func:`develop_session`, public so that a stack can be spread over
    processes or Dask workers: give each the same ``wb`` (:func:`stack_white_balance`) and
    its own ``leds``; ``out_dir`` (created) gets ``led-NNN.png`` and ``previews/led-NNN.jpg``.
    Files are written in place: point ``out_dir`` at a staging folder and rename it when
    every part is done. The frames are not checked against the journal here: call
    :func:`verify_frames` first (:func:`develop_session` does).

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
    out = folder / "developed"
    check_target(out)
    frames, dark_path = _frames(folder)
    if not frames:
        raise SessionError(f"{folder / RAW_DIR}: no led-NNN frames to develop")
    verify_frames(folder)
    if flat:
        load_session(flat)
        verify_frames(flat)
    dark_path = dark_path if dark else None
    if wb is None:
        wb = stack_white_balance(folder)
    files, shots = {}, {}
    with replacing(out) as work:
        clipped = develop_frames(folder, sorted(frames), out_dir=work, wb=wb, flat=flat,
                                 dark=dark, output_color=output_color, fmt=fmt,
                                 previews=previews, workers=workers, progress=progress)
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
