"""The result of a calibration: per-frame directions, highlights, spheres and thumbnails.

Examples
--------
>>> import numpy as np
>>> crop = np.linspace(0, 0.5, 300 * 200, dtype=np.float32).reshape(300, 200)
>>> tile = thumbnail(crop, (40, 60))
>>> tile.image.shape, tile.image.dtype, tile.origin, round(tile.scale, 3)
((128, 85), dtype('uint8'), (40, 60), 0.427)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib import _cv
from calib.cues import Cues
from calib.direction import Camera, SphereGeometry
from calib.silhouette import Sphere

#: Side of a contact-sheet tile, pixels.
THUMBNAIL = 128


@dataclass(frozen=True)
class Thumbnail:
    """A display copy of one sphere crop: ``image`` (uint8), crop ``origin`` and ``scale``."""

    image: np.ndarray
    origin: tuple[int, int]
    scale: float


@dataclass(frozen=True)
class Calibration:
    """The result of :func:`calibrate`. Arrays are per sphere ``S`` and per frame ``N``.

    Attributes
    ----------
    names : tuple of str
    image_shape : tuple of int
        ``(H, W)``.
    camera : Camera
    spheres : tuple of Sphere
    geometries : tuple of SphereGeometry
        The spheres in 3D, object-plane pixel units.
    highlights : tuple of tuple
        ``highlights[i][s]``: the :class:`Highlight` (image coordinates) or
        :class:`FailedHighlight` of frame ``i`` on sphere ``s``.
    sphere_directions : ndarray of shape (S, N, 3)
        NaN where a sphere gave no direction.
    reflection_points : ndarray of shape (S, N, 3)
        Object-plane pixel units.
    directions : ndarray of shape (N, 3)
        The light directions (unit; NaN for rejected frames): from the image centre toward the
        triangulated position where there is one, else the weighted mean over spheres.
    spread_deg : ndarray of shape (N,)
        Largest angle between one sphere's direction and the mean.
    positions : ndarray of shape (N, 3) or None
        Triangulated light positions (two spheres or more), object-plane pixel units.
    position_residuals : ndarray of shape (N,) or None
        RMS distance of the rays from each position, same units.
    ray_angles_deg : ndarray of shape (N,) or None
    direction_sources : tuple of str
        Per frame: ``"position"`` (toward the triangulated light), ``"dome"`` (toward where one
        sphere's ray meets the dome), ``"mean"`` (mean over the spheres) or ``"rejected"``.
    rejected : dict
        Frame name -> reason, for the frames with no direction.
    pixel_size_mm : float or None
        Object-plane pixel size, when known (positions in mm then).
    thumbnails : tuple of tuple of Thumbnail
        ``thumbnails[i][s]`` for the contact sheet.
    gains : ndarray of shape (N,) or None
        Relative LED intensities from a white patch (see :func:`patch_gains`), when one was given.
    warnings : tuple of str
        Things a person should know (e.g. elliptical silhouettes under the orthographic model).
    cues : Cues or None
        Each sphere's highlight and shading cues and their uncertainties (:mod:`calib.cues`);
        ``sphere_directions`` is their combination.
    """

    names: tuple[str, ...]
    image_shape: tuple[int, int]
    camera: Camera
    spheres: tuple[Sphere, ...]
    geometries: tuple[SphereGeometry, ...]
    highlights: tuple
    sphere_directions: np.ndarray
    reflection_points: np.ndarray
    directions: np.ndarray
    spread_deg: np.ndarray
    positions: np.ndarray | None
    position_residuals: np.ndarray | None
    ray_angles_deg: np.ndarray | None
    direction_sources: tuple[str, ...]
    rejected: dict
    pixel_size_mm: float | None
    thumbnails: tuple
    gains: np.ndarray | None = None
    warnings: tuple[str, ...] = ()
    cues: Cues | None = None

    @property
    def valid(self) -> np.ndarray:
        """Get which frames have a direction, shape (N,)."""
        return np.all(np.isfinite(self.directions), axis=1)

    @property
    def positions_mm(self) -> np.ndarray | None:
        """Get the light positions in mm (None without two spheres or a pixel size)."""
        if self.positions is None or self.pixel_size_mm is None:
            return None
        return self.positions * self.pixel_size_mm

    def lp_entries(self) -> tuple[list[str], np.ndarray]:
        """Return the names and directions of the valid frames, for an ``.lp`` file."""
        keep = self.valid
        return [n for n, k in zip(self.names, keep) if k], self.directions[keep]


def thumbnail(crop, origin) -> Thumbnail:
    """A square-ish display copy of a crop, brightened (square root) to show the silhouette."""
    h, w = crop.shape
    scale = min(1.0, THUMBNAIL / max(h, w))
    shown = _cv.resize_area(crop, (max(1, round(h * scale)), max(1, round(w * scale)))) if scale < 1 else crop
    top = max(float(crop.max()), 1e-3)
    display = np.sqrt(np.clip(shown / top, 0, 1)) * 255
    return Thumbnail(display.astype(np.uint8), (int(origin[0]), int(origin[1])), shown.shape[0] / h)
