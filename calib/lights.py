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
from calib.cues import Cues, combine_cues, linearise, noise_level, position_sigma_deg
from calib.direction import Camera, highlight_direction, upward_mask, visible_surface
from calib.errors import TooFewLightsError
from calib.frames import SphereCrop
from calib.highlight import FailedHighlight, Highlight, find_highlight
from calib.lobe import fit_lobe, lobe_model
from calib.result import thumbnail
from calib.shading import fit_shading
from calib.silhouette import Sphere, on_sphere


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
        Each sphere's light direction, its cues combined; NaN where it gave none.
    points : ndarray of shape (S, N, 3)
        The reflection points, object-plane pixel units.
    weights : ndarray of shape (S, N)
        Inverse variances of the directions (0 where none), per square radian.
    cues : Cues
        Each cue on its own (:mod:`calib.cues`).
    """

    highlights: tuple
    thumbnails: tuple
    directions: np.ndarray
    points: np.ndarray
    weights: np.ndarray
    cues: Cues | None = None


#: GGX alphas between which the lobe's mirror point takes over from the spot's centroid, for the
#: sphere's roughness (the median of its frames' fitted ``alpha``: a sphere has one roughness, and
#: a frame's own fit scatters, more so on 8-bit frames: from 0.003 to 0.055 on frames of a sphere
#: of ``alpha`` 0.02). A lobe narrower than the first is a mirror's (the image of the light: its
#: centroid is the mirror point, and a glossy centroid's bias is under 0.1 deg there); one wider
#: than the second is a resolved glossy lobe; in between the two positions are blended.
MIRROR_ROUGHNESS = (0.03, 0.05)
#: RMS residuals of the lobe fit, in noise levels (the sphere's median over its frames), between
#: which the lobe's mirror point gives way to the centroid. A mirror's highlight is the image of
#: the light, a blurred flat-topped disc that a GGX lobe fits only roughly (hundreds of noise
#: levels on a real chrome ball, with an ``alpha`` of 0.04 to 0.05 from the light's size and the
#: blur), while a glossy lobe fits to about the noise.
LOBE_RMS = (10.0, 30.0)
#: A frame whose best lobe, tried at the spot's centroid over a few roughnesses, leaves more than
#: this many noise levels is not fitted at all (:func:`calib.lobe.fit_lobe` ``give_up``): the spot
#: is a mirror's flat-topped disc. Measured: 205 to 400 on the real chrome ball and on rendered
#: chrome and black spheres, at most 46 on the glossy table's frames (8-bit sRGB frames whose
#: noise reads too low), under 6 on the rest.
LOBE_GIVE_UP = 100.0
#: How much of the lobe's correction of the centroid counts as its model error (how far the
#: GGX model is trusted): the glossy table's lobe errors stay under 3 % of the correction where
#: it is large (0.12 deg for 3.7 deg at alpha 0.2).
MODEL_SHARE = 0.05


def find_highlights(spheres: Sequence[SphereCrop], camera: Camera, image_shape, *,
                    max_radius: float = 0.92, tone: str = "linear") -> FrameHighlights:
    """Find each frame's highlight on each sphere, and the light direction it shows.

    For each sphere and frame: the spot (:func:`calib.highlight.find_highlight`); on a glossy
    sphere a specular lobe fitted around it, whose mirror point replaces the centroid
    (:func:`calib.lobe.fit_lobe`); the shading of the disc (:func:`calib.shading.fit_shading`);
    and both cues combined by their uncertainties (:func:`calib.cues.combine_cues`).

    Parameters
    ----------
    spheres : sequence of SphereCrop
        Fitted spheres, with their ``geometry`` (:func:`refine_spheres`).
    camera : Camera
    image_shape : (H, W)
    max_radius : float
        Highlights farther out than this fraction of the radius are rejected (rim).
    tone : {"linear", "srgb"}
        The frames' tone curve, undone before the lobe and shading fits (:func:`calib.cues.linearise`).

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
    >>> spot = found.highlights[1][0]                                   # frame 1, sphere 0
    >>> np.round(spot.centroid or spot.position, 2).tolist()
    [24.0, 36.0]
    >>> bool(np.hypot(spot.position[0] - 24.0, spot.position[1] - 36.0) < 0.1)   # a lobe moves it a little
    True
    >>> np.degrees(np.arccos(found.directions[0, :, 2])).round(0).tolist()   # from the camera axis
    [0.0, 50.0, 35.0]
    """
    count = len(spheres[0].stack) if spheres else 0
    directions = np.full((len(spheres), count, 3), np.nan)
    points = np.full((len(spheres), count, 3), np.nan)
    weights = np.zeros((len(spheres), count))
    cues = Cues.empty(len(spheres), count)
    highlights = [[None] * len(spheres) for _ in range(count)]
    thumbs = [[None] * len(spheres) for _ in range(count)]
    for s, crop in enumerate(spheres):
        sphere, geometry, stack, (r0, c0) = crop.sphere, crop.geometry, crop.stack, crop.origin
        local, median = crop.local, np.median(stack, axis=0)
        upward = upward_mask(geometry, stack.shape[1:], (r0, c0), camera, image_shape)
        rows, cols = np.mgrid[0 : stack.shape[1], 0 : stack.shape[2]]
        disc = on_sphere(local, np.stack([rows.ravel(), cols.ravel()], axis=1), fraction=0.9).reshape(rows.shape)
        surface = visible_surface(geometry, rows + r0, cols + c0, camera, image_shape)
        fit = 0.0 if not np.isfinite(sphere.rms) else sphere.rms**2 / max(1, len(sphere.edge_points))
        # pass 1: each frame's spot, and the lobe fitted around it
        spots = [None] * count
        for i in range(count):
            found = find_highlight(stack[i], local, median=median, max_radius=max_radius, upward=upward)
            thumbs[i][s] = thumbnail(stack[i], (r0, c0))
            if found:
                centroid = (found.position[0] + r0, found.position[1] + c0)
                light = highlight_direction(geometry, centroid, camera, image_shape)[0]
                if light is None:
                    found = FailedHighlight("the highlight's camera ray misses the sphere")
                else:
                    cues.centroid[s, i] = light
                    linear = linearise(stack[i], tone)
                    noise = max(noise_level(linear, disc), 1e-4)
                    top = float(linear[disc].max())
                    clipped = top * 0.995 if np.count_nonzero(linear[disc] >= top * 0.995) >= 4 else None
                    lobe = fit_lobe(linear, geometry, camera, image_shape, (r0, c0), centroid, noise=noise,
                                    saturation=clipped, give_up=LOBE_GIVE_UP)
                    spots[i] = (found, centroid, light, linear, noise, lobe)
            highlights[i][s] = found
        share = _lobe_share([spot[5] and (spot[5].roughness, spot[5].rms / spot[4]) for spot in spots if spot])
        # a mirror (most spots admit no lobe: flat-topped discs) has no shading to fit
        mirror = sum(spot[5] is None for spot in spots if spot) > 0.5 * sum(1 for spot in spots if spot)
        # pass 2: the highlight cue (the centroid, or the lobe's mirror point) and the shading cue
        for i, spot in enumerate(spots):
            if spot is None:
                continue
            found, lobe = _highlight_cue(spot, share, geometry, camera, image_shape, fit, cues, s, i)
            highlights[i][s] = found
            linear, noise = spot[3], spot[4]
            shading = None if mirror else _shading_cue(linear, noise, geometry, camera, image_shape, (r0, c0), disc,
                                                       surface, found, lobe)
            if shading is not None:
                cues.shading[s, i], cues.shading_sigma_deg[s, i] = shading.direction, shading.sigma_deg
            points[s, i] = highlight_direction(geometry, found.position, camera, image_shape)[1]
        # pass 3: the shading's measured bias counted in its error, and the cues combined
        cues.shading_sigma_deg[s] = _with_shading_bias(cues, s)
        for i, spot in enumerate(spots):
            if spot is None:
                continue
            light, sigma = combine_cues(cues.highlight[s, i], cues.highlight_sigma_deg[s, i],
                                        cues.shading[s, i], cues.shading_sigma_deg[s, i])
            directions[s, i], cues.sigma_deg[s, i] = light, sigma
            weights[s, i] = 1.0 / np.radians(sigma) ** 2
    return FrameHighlights(tuple(tuple(h) for h in highlights), tuple(tuple(t) for t in thumbs), directions, points,
                           weights, cues)


def _lobe_share(fits) -> float:
    """How far the lobes' mirror points replace the centroids on one sphere (0..1), from the
    median roughness and misfit of its frames' lobes (``fits``: ``(alpha, rms / noise)`` per
    frame with a spot, None where no lobe was fitted)."""
    fitted = [f for f in fits if f is not None and f[1] <= LOBE_GIVE_UP]
    if not fitted or len(fitted) < 0.5 * len(fits):
        return 0.0
    roughness, misfit = np.median(np.array(fitted), axis=0)
    low, high = MIRROR_ROUGHNESS
    share = float(np.clip((roughness - low) / (high - low), 0.0, 1.0))
    return share * float(np.clip((LOBE_RMS[1] - misfit) / (LOBE_RMS[1] - LOBE_RMS[0]), 0.0, 1.0))


def _highlight_cue(spot, share, geometry, camera, image_shape, fit, cues, s, i):
    """The highlight cue of one frame on one sphere: the centroid, or (``share`` of the way) the
    fitted lobe's mirror point; returns the Highlight and the lobe used (None: the centroid)."""
    found, centroid, light, _, noise, lobe = spot
    position, sigma_px, roughness, model = centroid, found.sigma, None, 0.0
    if lobe is not None and share > 0 and lobe.rms / noise <= LOBE_GIVE_UP:
        blended = tuple(c + share * (p - c) for c, p in zip(centroid, lobe.position))
        moved = highlight_direction(geometry, blended, camera, image_shape)[0]
        if moved is not None:
            position, roughness, light = blended, lobe.roughness, moved
            sigma_px = float(np.hypot(share * lobe.sigma_px, (1 - share) * found.sigma))
            model = MODEL_SHARE * float(np.hypot(blended[0] - centroid[0], blended[1] - centroid[1]))
    fraction = found.radius_fraction
    sigma_deg = position_sigma_deg(np.sqrt(sigma_px**2 + fit + 0.05**2 + model**2), geometry.radius, fraction)
    cues.highlight[s, i], cues.highlight_sigma_deg[s, i] = light, sigma_deg
    cues.roughness[s, i] = np.nan if roughness is None else roughness
    result = Highlight(position, found.peak, found.contrast, found.area, found.saturated, found.sigma, fraction,
                       centroid=centroid if roughness is not None else None, roughness=roughness)
    return result, (lobe if roughness is not None else None)


def _shading_cue(linear, noise, geometry, camera, image_shape, origin, disc, surface, found, lobe):
    """The shading cue of one frame on one sphere: the fitted lobe (its long tails) taken off,
    the highlight's surroundings left out."""
    rows, cols = np.mgrid[0 : linear.shape[0], 0 : linear.shape[1]]
    if lobe is not None:
        light = highlight_direction(geometry, lobe.position, camera, image_shape)[0]
        if light is not None:
            tails = lobe_model(geometry, rows + origin[0], cols + origin[1], camera, image_shape, light,
                               lobe.roughness, lobe.strength, 0.0, (0.0, 0.0, 0.0))
            linear = linear - tails.astype(np.float32)
    reach = max(6.0, 2.5 * np.sqrt(found.area / np.pi), geometry.radius / 4)
    spot = (rows + origin[0] - found.position[0]) ** 2 + (cols + origin[1] - found.position[1]) ** 2 <= reach * reach
    top = float(linear[disc].max())
    return fit_shading(linear, geometry, camera, image_shape, origin, exclude=spot, noise=noise, saturation=0.98 * top,
                       surface=surface)


def _with_shading_bias(cues: Cues, s: int) -> np.ndarray:
    """The shading cue's errors on sphere ``s`` with its measured bias added in quadrature.

    The jackknife over the disc (:func:`calib.shading.fit_shading`) cannot see an error common
    to the whole disc (a coat that is not quite Lambertian, light mirrored off the surroundings,
    a lobe's tails); the disagreement between the two cues over all the sphere's frames does:
    its median square, less the highlight's own variance, is that bias (0 when the cues agree
    as well as the highlight's error allows, and with fewer than three frames to measure it).
    """
    sigma = cues.shading_sigma_deg[s].copy()
    both = np.isfinite(sigma) & np.isfinite(cues.highlight_sigma_deg[s])
    if both.sum() < 3:
        return sigma
    cos = np.clip(np.sum(cues.shading[s, both] * cues.highlight[s, both], axis=-1), -1.0, 1.0)
    apart = np.degrees(np.arccos(cos))
    bias2 = max(0.0, float(np.median(apart**2 - cues.highlight_sigma_deg[s, both] ** 2)))
    return np.sqrt(sigma**2 + bias2)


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
