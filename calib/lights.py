"""Stages 4 to 6 of :func:`calib.calibrate.calibrate`: highlights, one direction per frame, gains.

The highlights of every frame on every sphere (:func:`find_highlights`), made into one light
direction (and, with two spheres or more, a 3D position) per frame (:func:`solve_lights`), and
the lights' relative intensities from a white patch (:func:`patch_gains`).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from calib.combine import light_directions
from calib.direction import Camera, highlight_direction, upward_mask
from calib.errors import TooFewLightsError
from calib.frames import SphereCrop
from calib.highlight import FailedHighlight, Highlight, find_highlight
from calib.result import thumbnail
from calib.silhouette import Sphere


# --------------------------------------------------------------------------- 4. highlights


@dataclass(frozen=True)
class FrameHighlights:
    """Every frame's highlight on every sphere (``S`` spheres, ``N`` frames).

    Attributes
    ----------
    highlights : tuple of tuple
        ``highlights[i][s]``: :class:`Highlight` (image coordinates) or :class:`FailedHighlight`.
    thumbnails : tuple of tuple of Thumbnail
        ``thumbnails[i][s]``.
    directions : ndarray of shape (S, N, 3)
        Each sphere's light direction; NaN where it gave none.
    points : ndarray of shape (S, N, 3)
        The reflection points, object-plane pixel units.
    weights : ndarray of shape (S, N)
        Inverse variances of the directions (0 where none).
    """

    highlights: tuple
    thumbnails: tuple
    directions: np.ndarray
    points: np.ndarray
    weights: np.ndarray


def find_highlights(spheres: Sequence[SphereCrop], camera: Camera, image_shape, *,
                    max_radius: float = 0.92) -> FrameHighlights:
    """Find each frame's highlight on each sphere, and the light direction it shows.

    Parameters
    ----------
    spheres : sequence of SphereCrop
        Fitted spheres, with their ``geometry`` (:func:`refine_spheres`).
    camera : Camera
    image_shape : (H, W)
    max_radius : float
        Highlights farther out than this fraction of the radius are rejected (rim).

    Returns
    -------
    FrameHighlights
        A highlight whose camera ray misses the sphere becomes a :class:`FailedHighlight`.

    Examples
    --------
    >>> rows, cols = np.mgrid[0:61, 0:61]
    >>> def frame(r, c):
    ...     disc = (rows - 30) ** 2 + (cols - 30) ** 2 < 20**2
    ...     return np.where(disc, 0.02, 0.5) + np.exp(-((rows - r) ** 2 + (cols - c) ** 2) / 3.0)
    >>> from calib.direction import sphere_geometry
    >>> sphere = Sphere((30.0, 30.0), 20.0)
    >>> stack = np.array([frame(30, 30), frame(24, 36), frame(36, 30)], np.float32)
    >>> crop = SphereCrop(sphere, (0, 0, 61, 61), stack, sphere_geometry(sphere, Camera(), (61, 61)))
    >>> found = find_highlights([crop], Camera(), (61, 61))
    >>> np.round(found.highlights[1][0].position, 2).tolist()          # frame 1, sphere 0
    [24.0, 36.0]
    >>> np.degrees(np.arccos(found.directions[0, :, 2])).round(1).tolist()   # from the camera axis
    [0.0, 50.2, 34.9]
    """
    count = len(spheres[0].stack) if spheres else 0
    directions = np.full((len(spheres), count, 3), np.nan)
    points = np.full((len(spheres), count, 3), np.nan)
    weights = np.zeros((len(spheres), count))
    highlights = [[None] * len(spheres) for _ in range(count)]
    thumbs = [[None] * len(spheres) for _ in range(count)]
    for s, crop in enumerate(spheres):
        sphere, geometry, stack, (r0, c0) = crop.sphere, crop.geometry, crop.stack, crop.origin
        local, median = crop.local, np.median(stack, axis=0)
        upward = upward_mask(geometry, stack.shape[1:], (r0, c0), camera, image_shape)
        fit = 0.0 if not np.isfinite(sphere.rms) else sphere.rms**2 / max(1, len(sphere.edge_points))
        for i in range(count):
            found = find_highlight(stack[i], local, median=median, max_radius=max_radius, upward=upward)
            thumbs[i][s] = thumbnail(stack[i], (r0, c0))
            if found:
                position = (found.position[0] + r0, found.position[1] + c0)
                light, point = highlight_direction(geometry, position, camera, image_shape)
                if light is None:
                    found = FailedHighlight("the highlight's camera ray misses the sphere")
                else:
                    found = Highlight(position, found.peak, found.contrast, found.area, found.saturated,
                                      found.sigma, found.radius_fraction)
                    directions[s, i], points[s, i] = light, point
                    weights[s, i] = geometry.radius**2 / (found.sigma**2 + fit + 0.05**2)
            highlights[i][s] = found
    return FrameHighlights(tuple(tuple(h) for h in highlights), tuple(tuple(t) for t in thumbs), directions, points, weights)


# --------------------------------------------------------------------------- 5. directions


@dataclass(frozen=True)
class Lights:
    """One direction per frame (see :class:`Calibration` for the fields' meaning)."""

    directions: np.ndarray
    spread_deg: np.ndarray
    sources: tuple[str, ...]
    positions: np.ndarray | None
    residuals: np.ndarray | None
    ray_angles_deg: np.ndarray | None
    rejected: dict


def solve_lights(found: FrameHighlights, names: Sequence[str], *, min_lights: int = 3,
                 pixel_size_mm: float | None = None, dome_radius_mm: float | None = None) -> Lights:
    """Combine the spheres' directions into each frame's light (:func:`calib.combine.light_directions`).

    Parameters
    ----------
    found : FrameHighlights
    names : sequence of str
        One per frame, the keys of ``rejected``.
    min_lights : int
        Fewer frames with a direction is an error.
    pixel_size_mm, dome_radius_mm : float, optional
        Both given, lights that one sphere sees are placed on the dome.

    Returns
    -------
    Lights
        ``rejected`` gives, per frame without a direction, its spheres' reasons.

    Raises
    ------
    TooFewLightsError
        Fewer than ``min_lights`` frames have a direction.

    Examples
    --------
    >>> found = FrameHighlights(((None,), (FailedHighlight("no highlight"),)), ((None,), (None,)),
    ...                         np.array([[[0.0, 0.6, 0.8], [np.nan] * 3]]), np.zeros((1, 2, 3)), np.array([[1.0, 0.0]]))
    >>> lights = solve_lights(found, ("a", "b"), min_lights=1)
    >>> lights.directions[0].tolist(), lights.sources, lights.rejected
    ([0.0, 0.6, 0.8], ('mean', 'rejected'), {'b': 'no highlight'})
    >>> solve_lights(found, ("a", "b"))
    Traceback (most recent call last):
    ...
    calib.errors.TooFewLightsError: only 1 of 2 frames gave a usable highlight, 3 needed (most often: no highlight)
    """
    count = len(names)
    dome_px = dome_radius_mm / pixel_size_mm if dome_radius_mm is not None and pixel_size_mm is not None else None
    final_dirs, spread, sources, positions, residuals, angles = light_directions(
        found.directions, found.points, found.weights, dome_px=dome_px)
    rejected = {}
    for i in range(count):
        if sources[i] == "rejected":
            reasons = [h.reason for h in found.highlights[i] if not h]
            rejected[names[i]] = "; ".join(dict.fromkeys(reasons)) or "no direction"
    valid = int(np.all(np.isfinite(final_dirs), axis=1).sum())
    if valid < min_lights:
        common = Counter(r for r in rejected.values()).most_common(1)
        why = f" (most often: {common[0][0]})" if common else ""
        raise TooFewLightsError(f"only {valid} of {count} frames gave a usable highlight, {min_lights} needed{why}")
    return Lights(final_dirs, spread, tuple(sources), positions, residuals, angles, rejected)


def lens_warnings(spheres: Sequence[Sphere], camera: Camera) -> list[str]:
    """Return a warning per elliptical silhouette under the orthographic model (a wide lens).

    Examples
    --------
    >>> from calib.geometry import CurveFit
    >>> wide = Sphere((50.0, 50.0), 30.0, CurveFit((50.0, 50.0), (31.0, 29.0), 0.0, 0.1, 100))
    >>> lens_warnings([wide], Camera())[0][:48]
    "sphere 1's silhouette is elliptical (axes ratio "
    """
    warnings = []
    if camera.orthographic:
        for k, sphere in enumerate(spheres):
            if sphere.ellipse is not None and sphere.ellipse.axes[1] < 0.98 * sphere.ellipse.axes[0]:
                ratio = sphere.ellipse.axes[1] / sphere.ellipse.axes[0]
                warnings.append(f"sphere {k + 1}'s silhouette is elliptical (axes ratio {ratio:.3f}): the lens is "
                                "wide; give its focal length and sensor width for the perspective model")
    return warnings


# --------------------------------------------------------------------------- 6. gains


def patch_gains(patch_means, directions, *, min_cosine: float = 0.1) -> np.ndarray:
    """Relative light intensities from a flat white (Lambertian) patch's mean brightness.

    ``gain = mean / cos(incidence)``, divided by the median over the lights, so 1 is a typical
    light; lights that graze the patch (cosine below ``min_cosine``) or have no direction get NaN.

    Parameters
    ----------
    patch_means : sequence of float
        The patch's mean brightness per frame (:func:`calib.frames.patch_mean`).
    directions : ndarray of shape (N, 3)
        The light directions (NaN rows for frames without one).
    min_cosine : float
        Lights more grazing than this get no gain.

    Returns
    -------
    ndarray of shape (N,)

    Examples
    --------
    >>> patch_gains([0.9, 0.45, 0.6], [[0, 0, 1], [0.8, 0, 0.6], [0, 0, 1]]).round(3).tolist()
    [1.2, 1.0, 0.8]
    """
    means = np.asarray(patch_means, np.float64)
    directions = np.asarray(directions, np.float64)
    cos = directions[:, 2] / np.linalg.norm(directions, axis=1)
    raw = np.where(np.isfinite(cos) & (cos >= min_cosine), means / np.where(cos > 0, cos, 1.0), np.nan)
    if not np.isfinite(raw).any():
        return raw
    return raw / np.nanmedian(raw)
