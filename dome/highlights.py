"""Where the light is on the chrome spheres of a frame: the host's own evidence of which LED shone.

A controller-driven run (:mod:`dome.autorun`) cannot trust the order of the camera's files, so
each frame is also read for the light it shows. Chrome (or black glossy) calibration spheres
look like dark discs with one small bright highlight, and the highlight moves with the light.
This module finds both from the frames alone — it knows nothing of the scene:

* :func:`frame_grey` — a RAW (rawpy) or image file as one float32 grey image, black-subtracted
  and white-balanced per Bayer site, box-filtered 3x3;
* :func:`find_discs` — the spheres: round dark blobs of the per-pixel median of several frames
  (the median removes the moving highlight);
* :func:`locate_highlights` — the brightest spot inside each disc, with its contrast.

These are deliberately small: ``calib/`` has the full sphere fits and highlight models for the
calibration, which ``dome`` may not import (docs/architecture.md, "Layers").

Examples
--------
>>> import numpy as np
>>> grey = np.full((60, 80), 100.0, np.float32)
>>> rows, cols = np.mgrid[:60, :80]
>>> grey[(rows - 30) ** 2 + (cols - 20) ** 2 <= 10 ** 2] = 5.0     # a dark sphere
>>> grey[27, 22] = 400.0                                          # its highlight
>>> discs = find_discs([grey])
>>> [(round(d.center[0]), round(d.center[1]), round(d.radius)) for d in discs]  # blur: a bit small
[(30, 20, 9)]
>>> spot = locate_highlights(grey, discs)[0]
>>> spot.position, spot.contrast > 10
((27.0, 22.0), True)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from dome.frames import RAW_SUFFIXES

__all__ = ["Disc", "Spot", "find_discs", "frame_grey", "locate_highlights"]

#: A disc is darker than this fraction of the frame's median brightness.
DARK_FRACTION = 0.35
#: Smallest disc area in pixels, and the least a blob must fill its bounding circle.
MIN_AREA, MIN_FILL = 40, 0.55
#: The highlight is searched within this fraction of the disc's radius (beyond it a chrome
#: sphere mirrors the lit table, and the rim is blurred).
SEARCH_FRACTION = 0.8


@dataclasses.dataclass(frozen=True)
class Disc:
    """A sphere as the frames show it: centre ``(row, col)`` and radius, in pixels."""

    center: tuple[float, float]
    radius: float


@dataclasses.dataclass(frozen=True)
class Spot:
    """The brightest spot of a disc: ``(row, col)``, and its level over the disc's median."""

    position: tuple[float, float]
    contrast: float


def frame_grey(path) -> np.ndarray:
    """Return a frame as a float32 grey image, black-subtracted, white-balanced, blurred 3x3.

    A RAW file is read with rawpy at the sensor's own resolution (no demosaicing: each site is
    scaled by its white-balance gain, so a white highlight is equally bright on every site);
    another image with OpenCV, as the mean of its channels.

    Raises
    ------
    ValueError
        The file cannot be read as an image (naming it).
    """
    path = Path(path)
    if path.suffix.lower() in RAW_SUFFIXES:
        import rawpy

        try:
            with rawpy.imread(str(path)) as raw:
                visible = raw.raw_image_visible.astype(np.float32)
                colors = raw.raw_colors_visible.copy()
                black = np.asarray(raw.black_level_per_channel, np.float32)[colors]
                wb = np.asarray(raw.camera_whitebalance, np.float32)
        except (rawpy.LibRawError, OSError) as exc:
            raise ValueError(f"{path}: not a readable RAW frame ({exc})") from None
        wb[3] = wb[3] or wb[1]
        wb = wb / (wb[1] or 1.0)
        grey = (visible - black) * wb[colors]
    else:
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise ValueError(f"{path}: not a readable image")
        grey = image.astype(np.float32)
        if grey.ndim == 3:
            grey = grey[..., :3].mean(axis=2)
    return cv2.blur(grey, (3, 3))


def find_discs(greys: Sequence[np.ndarray], *, max_discs: int = 4) -> list[Disc]:
    """Return the dark round blobs of the median of ``greys``, largest first (at most ``max_discs``).

    Parameters
    ----------
    greys : sequence of ndarray of shape (H, W)
        Frames of the same scene under different lights (:func:`frame_grey`); a few suffice.
    max_discs : int
        How many discs to return at most.
    """
    if not greys:
        raise ValueError("greys must hold at least one frame")
    median = np.median(np.stack(greys), axis=0) if len(greys) > 1 else greys[0]
    median = cv2.blur(median, (5, 5))
    level = float(np.median(median))
    mask = (median < DARK_FRACTION * level).astype(np.uint8)
    count, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
    discs = []
    for label in range(1, count):
        x, y, w, h, area = stats[label]
        if area < MIN_AREA or min(w, h) < 0.7 * max(w, h):
            continue
        radius = max(w, h) / 2
        if area < MIN_FILL * np.pi * radius**2:
            continue
        row, col = centroids[label][1], centroids[label][0]
        discs.append((area, Disc((float(row), float(col)), float(np.sqrt(area / np.pi)))))
    discs.sort(key=lambda item: -item[0])
    return [d for _, d in discs[:max_discs]]


def _vertex(values: np.ndarray) -> float:
    """The sub-pixel offset of a peak from three samples around it (a parabola's vertex)."""
    if len(values) != 3:
        return 0.0
    left, mid, right = (float(v) for v in values)
    curve = left - 2 * mid + right
    return 0.0 if curve >= 0 else float(np.clip(0.5 * (left - right) / curve, -0.5, 0.5))


def locate_highlights(grey: np.ndarray, discs: Sequence[Disc]) -> list[Spot]:
    """Return the brightest spot inside each disc of ``grey`` (in the order of ``discs``)."""
    rows, cols = np.mgrid[: grey.shape[0], : grey.shape[1]]
    spots = []
    for disc in discs:
        r0, c0 = disc.center
        inside = (rows - r0) ** 2 + (cols - c0) ** 2 <= (SEARCH_FRACTION * disc.radius) ** 2
        if not inside.any():
            spots.append(Spot((r0, c0), 0.0))
            continue
        masked = np.where(inside, grey, -np.inf)
        row, col = np.unravel_index(int(np.argmax(masked)), masked.shape)
        floor = float(np.median(grey[inside]))
        spots.append(Spot((float(row + _vertex(grey[row - 1:row + 2, col])),
                           float(col + _vertex(grey[row, col - 1:col + 2]))),
                          float(grey[row, col]) - floor))
    return spots
