"""Finding the light's highlight on a sphere in one frame, to sub-pixel accuracy.

The highlight is the brightest compact spot inside the sphere that is absent from the stack's
per-pixel median and stands out of the frame's smooth background (a morphological opening), so
the environment mirrored by the sphere, its bright rim and static reflections are ignored. Its
position is the centroid of the spot weighted by how far each pixel rises above a tenth of the
spot's height (or above the noise), which for a clipped (saturated) spot is the centroid of the clipped blob with soft
edges. Spots on the outer rim of the sphere are rejected.

A frame without a usable highlight gives a :class:`FailedHighlight`, a falsy value that says
why; it never raises.

Examples
--------
>>> import numpy as np
>>> rows, cols = np.mgrid[0:80, 0:80]
>>> frame = 0.02 + 0.8 * np.exp(-((rows - 30.3) ** 2 + (cols - 45.8) ** 2) / 4.0)
>>> sphere = Sphere((40.0, 40.0), 30.0)
>>> spot = find_highlight(frame.astype(np.float32), sphere)
>>> np.round(spot.position, 1).tolist(), spot.saturated
([30.3, 45.8], False)
>>> bool(find_highlight(np.full((80, 80), 0.02, np.float32), sphere))
False
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from calib import _cv
from calib.silhouette import Sphere, on_sphere


@dataclass(frozen=True)
class Highlight:
    """A highlight found in a frame.

    Attributes
    ----------
    position : tuple of float
        ``(row, col)`` in the coordinates of the image searched.
    peak : float
        The brightest value of the spot.
    contrast : float
        How far the spot rises above its background.
    area : int
        Pixels above half-height.
    saturated : bool
        Whether the spot is clipped.
    sigma : float
        Estimated standard error of the position from image noise, pixels.
    radius_fraction : float
        Distance from the sphere's centre, in sphere radii.
    centroid : tuple of float or None
        The spot's centroid when ``position`` is a fitted lobe's mirror point instead
        (:func:`calib.lobe.fit_lobe`); None when ``position`` is the centroid.
    roughness : float or None
        The fitted lobe's GGX ``alpha``, when one was fitted.
    """

    position: tuple[float, float]
    peak: float
    contrast: float
    area: int
    saturated: bool
    sigma: float
    radius_fraction: float
    centroid: tuple[float, float] | None = None
    roughness: float | None = None

    def __bool__(self) -> bool:
        return True


@dataclass(frozen=True)
class FailedHighlight:
    """No usable highlight in a frame; ``reason`` says why. Always falsy."""

    reason: str

    def __bool__(self) -> bool:
        return False


def find_highlight(
    image,
    sphere: Sphere,
    *,
    median=None,
    max_radius: float = 0.92,
    min_contrast: float = 0.05,
    saturation: float = 0.98,
    upward=None,
) -> Highlight | FailedHighlight:
    """Find the light's highlight on one sphere in one frame.

    Parameters
    ----------
    image : ndarray of shape (H, W)
        The frame (or a crop of it), grey, about 0..1.
    sphere : Sphere
        The sphere, in the same coordinates as ``image``.
    median : ndarray of shape (H, W), optional
        The per-pixel median of the stack over the same area: what stays when the light moves.
    max_radius : float
        Spots farther than this from the centre, in radii, are on the rim and are rejected.
    min_contrast : float
        A spot must rise this much above its background (in units of full scale).
    saturation : float
        Values at or above this are clipped.
    upward : ndarray of bool, shape (H, W), optional
        Where the sphere mirrors the space above the object plane (see
        :func:`calib.direction.upward_mask`); a spot mostly outside it mirrors the table (a bright
        patch of table under a near, low light), not a light, and is rejected.

    Returns
    -------
    Highlight or FailedHighlight
    """
    if not 0 < max_radius <= 1:
        raise ValueError(f"max_radius must be in (0, 1], not {max_radius}")
    image = np.asarray(image, np.float32)
    if image.ndim != 2:
        raise ValueError(f"image must be 2-D (grey), not of shape {image.shape}")
    radius = sphere.radius
    size = int(np.clip(0.35 * radius, 5, 151))
    background = _cv.grey_opening(image, size)
    if median is not None:
        background = np.maximum(background, np.asarray(median, np.float32))
    residual = image - background
    rows, cols = np.mgrid[0 : image.shape[0], 0 : image.shape[1]]
    grid = np.stack([rows.ravel(), cols.ravel()], axis=1)
    disc = on_sphere(sphere, grid, fraction=max_radius).reshape(image.shape)
    whole = on_sphere(sphere, grid, fraction=1.0).reshape(image.shape)
    if not disc.any():
        return FailedHighlight("the sphere lies outside the image searched")
    inside = np.where(whole, residual, 0.0)
    peak = float(inside.max())
    # the noise level: the spread of neighbouring pixels' differences (the pixel noise alone),
    # or of the residual over the sphere when smaller. The residual's spread alone (as before)
    # counts a glossy or matte sphere's shading as noise: a spot under a low light (20 to 35
    # deg) then fails to clear it, and 8 to 12 of the glossy table's 20 frames were rejected.
    # Its higher floor would keep a wide lobe's centroid nearer its top (0.29 deg from the
    # mirror point at alpha 0.1, against 0.45), but there the lobe fit replaces the centroid
    # (the same 0.010 deg either way), while a nearly mirror-like glossy sphere (alpha 0.02),
    # whose centroid stands, loses by it (0.079 deg against 0.045)
    shaded = 1.4826 * float(np.median(np.abs(residual[whole] - np.median(residual[whole])))) + 1e-6
    noise = shaded
    both = whole[:, 1:] & whole[:, :-1]
    steps = (image[:, 1:] - image[:, :-1])[both]
    if len(steps) > 10:
        noise = min(shaded, 1.4826 * float(np.median(np.abs(steps - np.median(steps)))) / np.sqrt(2.0) + 1e-6)
    if peak < max(min_contrast, 6 * noise):
        brightest = float(image[whole].max())
        return FailedHighlight(
            f"no highlight: the brightest spot rises {peak:.3f} above its background "
            f"(needs {max(min_contrast, 6 * noise):.3f}; brightest value {brightest:.3f}) - in shadow or occluded?"
        )
    level = 0.5 * peak
    labels, areas, _ = _cv.connected_components(inside > level)
    count = len(areas)
    index = np.arange(1, count + 1)
    masses = np.asarray(ndimage.sum(np.clip(inside - level, 0, None), labels, index))
    peaks_at = ndimage.maximum_position(inside, labels, index)
    on_disc = np.array([disc[p] for p in peaks_at])
    if not on_disc.any():
        return FailedHighlight("the only bright spots are on the sphere's rim")
    if upward is not None:
        up = np.asarray(ndimage.sum(np.clip(inside - level, 0, None) * upward, labels, index))
        mirrors_light = up >= 0.5 * masses
        if not (on_disc & mirrors_light).any():
            return FailedHighlight("the only bright spots mirror the table below the horizon, not a light")
        on_disc = on_disc & mirrors_light
    order = np.argsort(np.where(on_disc, masses, -1.0))[::-1]
    best = order[0]
    if areas[best] > 0.2 * np.pi * radius**2:
        return FailedHighlight(f"the brightest area ({areas[best]} px) is too large for a highlight")
    if count > 1 and on_disc[order[1]] and masses[order[1]] > 0.6 * masses[best]:
        second = peaks_at[order[1]]
        return FailedHighlight(f"two highlights of similar strength (another at row {second[0]}, col {second[1]})")
    # weights: how far each pixel rises above a floor (a tenth of the peak, or above the noise)
    floor = min(max(0.1 * peak, 4 * noise), level)
    footprint, _ = ndimage.label(inside > floor)
    blob = footprint == footprint[peaks_at[best]]
    weights = np.clip(inside - floor, 0, None) * blob
    total = float(weights.sum())
    r = float((weights * rows).sum() / total)
    c = float((weights * cols).sum() / total)
    spread = float(np.sqrt((weights * ((rows - r) ** 2 + (cols - c) ** 2)).sum() / total))
    sigma = noise * np.sqrt(float(blob.sum())) * max(spread, 0.5) / total
    distance = float(on_sphere_fraction(sphere, (r, c)))
    if distance > max_radius:
        return FailedHighlight(f"the highlight is on the rim ({distance:.2f} radii from the centre)")
    values = image[labels == best + 1]
    return Highlight(
        (r, c), float(values.max()), peak, int(areas[best]), bool(values.max() >= saturation), float(sigma), distance
    )


def on_sphere_fraction(sphere: Sphere, point) -> float:
    """Return how far ``point`` ``(row, col)`` is from the sphere's centre, in radii."""
    if sphere.ellipse is not None:
        e = sphere.ellipse
        dr, dc = point[0] - e.center[0], point[1] - e.center[1]
        ca, sa = np.cos(e.angle), np.sin(e.angle)
        u, v = dc * ca + dr * sa, -dc * sa + dr * ca
        return float(np.hypot(u / e.axes[0], v / e.axes[1]))
    return float(np.hypot(point[0] - sphere.center[0], point[1] - sphere.center[1]) / sphere.radius)
