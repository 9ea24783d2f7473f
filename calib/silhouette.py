"""A sphere's silhouette: the :class:`Sphere` record and its sub-pixel fit.

Radial profiles are sampled across the expected outline; on each, the edge is where the profile
crosses halfway between its levels either side of the steepest step (the sphere's side taken as
its extreme within 1.5 px, so a thin dark band along the limb counts as inside); a circle and an
ellipse are fitted to the points. :func:`fit_silhouette` fits the stack's per-pixel maximum
first, then every frame's own edges (:func:`refine_on_frames`), whose per-direction median is
free of the maximum image's mixing of frames along the sphere's rim.

Examples
--------
>>> import numpy as np
>>> rows, cols = np.mgrid[0:120, 0:160]
>>> image = np.where((rows - 60.3) ** 2 + (cols - 70.6) ** 2 < 30.0 ** 2, 0.05, 0.6)
>>> sphere = refine_sphere(image.astype(np.float32), (60.0, 71.0), 28.0)
>>> np.round(sphere.center, 1).tolist(), round(sphere.radius, 1)
([60.3, 70.6], 30.0)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from calib.errors import SphereNotFoundError
from calib.geometry import CurveFit, ellipse_distance, fit_circle, fit_ellipse


#: Pixels inside the steepest edge where the inner level is read (outer level: 1.5 px out).
_INNER_LEVEL = 1.5
_OUTER_LEVEL = 1.5
_MAX_RAMP = 0.05
#: An edge counts as the silhouette when at least this fraction of the profile's steepest step.
_OUTERMOST = 0.08


@dataclass(frozen=True)
class Sphere:
    """A calibration sphere's silhouette in the image.

    Attributes
    ----------
    center : tuple of float
        ``(row, col)`` of the silhouette's centre, pixels.
    radius : float
        Radius of the fitted circle, pixels.
    ellipse : CurveFit or None
        The fitted ellipse (``axes``, ``angle``), when enough edge points were found.
    rms : float
        RMS distance of the edge points to the circle, pixels (NaN when not refined).
    edge_points : ndarray of shape (M, 2)
        The sub-pixel silhouette points used (inliers), ``(row, col)``.
    source : str
        ``"auto"`` (found), ``"user"`` (given as is) or ``"user-refined"``.
    """

    center: tuple[float, float]
    radius: float
    ellipse: CurveFit | None = None
    rms: float = float("nan")
    edge_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    source: str = "auto"

    @property
    def elliptical(self) -> bool:
        """Get whether the silhouette is measurably elliptical (axes differ by over 0.5 %)."""
        return self.ellipse is not None and self.ellipse.axes[1] < 0.995 * self.ellipse.axes[0]

    def box(self, shape, margin: float = 1.25) -> tuple[int, int, int, int]:
        """Return the crop ``(row0, col0, row1, col1)`` around the sphere, clipped to ``shape``."""
        extent = margin * (self.ellipse.axes[0] if self.ellipse is not None else self.radius) + 3
        r0 = max(0, int(np.floor(self.center[0] - extent)))
        c0 = max(0, int(np.floor(self.center[1] - extent)))
        r1 = min(int(shape[0]), int(np.ceil(self.center[0] + extent)) + 1)
        c1 = min(int(shape[1]), int(np.ceil(self.center[1] + extent)) + 1)
        return r0, c0, r1, c1

    def inside_frame(self, shape, margin: float = 1.0) -> bool:
        """Return whether the whole silhouette lies inside an image of ``shape``."""
        extent = (self.ellipse.axes[0] if self.ellipse is not None else self.radius) + margin
        r, c = self.center
        return extent <= r <= shape[0] - 1 - extent and extent <= c <= shape[1] - 1 - extent

    def shifted(self, dr: float, dc: float) -> "Sphere":
        """Return the same sphere in coordinates shifted by ``(dr, dc)`` (e.g. into a crop)."""
        ellipse = self.ellipse
        if ellipse is not None:
            ellipse = CurveFit((ellipse.center[0] + dr, ellipse.center[1] + dc), ellipse.axes, ellipse.angle, ellipse.rms, ellipse.inliers)
        return Sphere(
            (self.center[0] + dr, self.center[1] + dc), self.radius, ellipse, self.rms,
            self.edge_points + [dr, dc], self.source,
        )


# --------------------------------------------------------------------------- sub-pixel silhouette


def radial_edges(image, center, radius, *, inner: float = 0.85, outer: float = 1.15, smooth: float = 0.5):
    """Sub-pixel silhouette points on radial profiles from ``center``; see :func:`edge_profiles`."""
    theta, r_edge, strength, ramp = edge_profiles(image, center, radius, inner=inner, outer=outer, smooth=smooth)
    points = np.stack([center[0] + r_edge * np.sin(theta), center[1] + r_edge * np.cos(theta)], axis=1)
    return points, strength, ramp


def edge_profiles(image, center, radius, *, inner: float = 0.85, outer: float = 1.15, smooth: float = 0.5,
                  beyond_blur: bool = False):
    """Sub-pixel silhouette distances on radial profiles from ``center``.

    Parameters
    ----------
    image : ndarray of shape (H, W)
    center : (row, col)
    radius : float or callable
        The expected radius, or a function of the angle (radians, from +col toward +row).
    inner, outer : float
        The profiles run from ``inner * radius`` to ``outer * radius``.
    smooth : float
        Gaussian smoothing along the profile, pixels.
    beyond_blur : bool
        Read ``ramp`` beyond the edge's own blur (see below) instead of 1.5 to 3 px inside.

    Returns
    -------
    theta : ndarray of shape (K,)
        The profiles' angles (radians, from +col toward +row).
    distance : ndarray of shape (K,)
        Distance from ``center`` of the steepest edge on each profile (in the polarity most
        profiles share), where the profile crosses halfway between its levels either side.
    strength : ndarray of shape (K,)
        The edge's gradient along the profile, in that polarity.
    ramp : ndarray of shape (K,)
        How much the profile still changes 1.5 to 3 pixels inside the edge (with
        ``beyond_blur``, from 2.5 to 5 of the edge's widths when that is deeper), relative to the
        step (large where the sphere's rim brightens or darkens toward the limb).
    """
    image = np.asarray(image, np.float32)
    base = radius if np.isscalar(radius) else float(np.mean([radius(t) for t in np.linspace(0, 6.28, 16)]))
    count = int(np.clip(2 * np.pi * base / 1.0, 90, 1440))
    theta = np.linspace(0.0, 2 * np.pi, count, endpoint=False)
    local = np.full(count, float(radius)) if np.isscalar(radius) else np.array([radius(t) for t in theta])
    step = 0.25
    inner, outer = min(inner, 1 - 4.0 / base), max(outer, 1 + 4.0 / base)  # room for the levels
    samples = np.arange(max(inner, 0.05), outer, step / base)
    # the edge is searched on ``samples``; its side is read up to 8 px deeper (a blurred edge)
    extra = int(min(8.0 / step, np.floor((samples[0] - 0.05) * base / step))) if beyond_blur else 0
    deep = samples[0] - step / base * np.arange(extra, 0, -1)

    def sampled(at):
        dist = local[:, None] * at[None, :]
        rows = center[0] + dist * np.sin(theta)[:, None]
        cols = center[1] + dist * np.cos(theta)[:, None]
        values = ndimage.map_coordinates(image, [rows, cols], order=1, mode="nearest")
        return ndimage.gaussian_filter1d(values, smooth / step, axis=1, mode="nearest") if smooth > 0 else values

    profiles = sampled(samples)
    longer = sampled(np.concatenate([deep, samples])) if extra > 0 else profiles
    deriv = np.gradient(profiles, axis=1)
    strongest = np.take_along_axis(deriv, np.abs(deriv).argmax(axis=1)[:, None], axis=1)[:, 0]
    polarity = 1.0 if np.sum(strongest) >= 0 else -1.0
    deriv = deriv * polarity
    width = deriv.shape[1]
    reach = max(2, int(round(_OUTER_LEVEL / step)))
    near = max(1, int(round(_INNER_LEVEL / step)))
    # the outermost clear step: the silhouette is the sphere's outer edge, and a stronger edge
    # inside it (a chrome sphere's mirrored horizon) must not be taken for it
    peak = deriv.max(axis=1, keepdims=True)
    noise = 1.4826 * np.median(np.abs(deriv - np.median(deriv)))
    steps = (deriv >= np.roll(deriv, 1, axis=1)) & (deriv >= np.roll(deriv, -1, axis=1))
    steps &= (deriv >= np.maximum(_OUTERMOST * peak, 4 * noise)) & (deriv > 0)
    steps[:, :reach] = steps[:, -reach:] = False
    outermost = np.where(steps.any(axis=1), width - 1 - np.argmax(steps[:, ::-1], axis=1), deriv.argmax(axis=1))
    index = np.clip(outermost, reach, width - 1 - reach)
    k = np.arange(count)
    strength = deriv[k, index] / step
    # the edge is where the profile crosses halfway between its levels: outside, 1.5 px out;
    # inside, the extreme within 1.5 px (a thin dark or bright band along the limb is the inside)
    inside = profiles[k[:, None], index[:, None] + np.arange(-near, 1)[None, :]] * polarity
    low, high = inside.min(axis=1) * polarity, profiles[k, index + reach]
    mid = 0.5 * (low + high)
    window = np.arange(-near, reach)
    before = profiles[k[:, None], index[:, None] + window[None, :]] - mid[:, None]
    after = profiles[k[:, None], index[:, None] + window[None, :] + 1] - mid[:, None]
    crossing = (before * after <= 0) & (before != after)
    nearest = np.where(crossing, np.abs(window + 0.5)[None, :], np.inf).argmin(axis=1)
    b, a = before[k, nearest], after[k, nearest]
    frac = np.where(a != b, b / np.where(a != b, b - a, 1.0), 0.5)
    position = index + window[nearest] + np.clip(frac, 0.0, 1.0)
    position = np.where(crossing.any(axis=1), position, index)
    # how much the inner side still slopes (a rim whose brightness changes toward the limb
    # makes the crossing ambiguous), relative to the step; read beyond the edge's blur, which
    # spreads a clean edge over a few pixels (a lens of 1 px still lacks 7 % of the step 1.5 px
    # in, and would fail every edge): from 2.5 of its widths in (a Gaussian's sigma: the step
    # over the peak slope and sqrt(2 pi)), or 1.5 px for a sharp edge, to twice as deep
    sigma = np.abs(high - low) / np.maximum(strength * np.sqrt(2 * np.pi), 1e-9)
    at = index + extra  # the edge in ``longer``
    depth = np.maximum(near, np.minimum(np.round(2.5 * sigma / step), at // 2)).astype(int)
    if extra == 0 or np.all(depth == near):
        side, deeper = low, profiles[k, np.clip(index - 2 * near, 0, None)]
    else:
        side = longer[k[:, None], (at - depth)[:, None] + np.arange(0, near + 1)[None, :]] * polarity
        side = np.where(depth == near, low, side.min(axis=1) * polarity)
        deeper = np.where(depth == near, profiles[k, np.clip(index - 2 * near, 0, None)], longer[k, at - 2 * depth])
    ramp = np.abs(side - deeper) / np.maximum(np.abs(high - low), 1e-9)
    r_edge = (samples[0] + position * (samples[1] - samples[0])) * local
    return theta, r_edge, strength, ramp


def _select_strong(points, strength, ramp):
    """The points with a clear edge; of those, the ones with a flat inner side when most are."""
    if len(strength) == 0:
        return points[:0]
    strong = strength > max(0.0, 0.3 * np.percentile(strength, 80))
    flat = strong & (ramp <= _MAX_RAMP)
    return points[flat] if flat.sum() >= 0.5 * strong.sum() else points[strong]


def refine_sphere(image, center, radius, *, ellipse: CurveFit | None = None, source: str = "auto",
                  search: float = 0.15) -> Sphere:
    """Fit the silhouette near a guess: radial sub-pixel edges, then a circle and an ellipse.

    Parameters
    ----------
    image : ndarray of shape (H, W)
        An image where the silhouette shows: best the stack's per-pixel maximum, where the rim
        of a sphere resting on a table is not darkened by the sphere's own shadow.
    center : (row, col)
        The guessed centre.
    radius : float
        The guessed radius, good to about ``search``.
    ellipse : CurveFit, optional
        A guessed elliptical outline, searched along instead of the circle.
    source : str
        Recorded in the result.
    search : float
        Relative half-width of the band searched around the guess.

    Raises
    ------
    SphereNotFoundError
        When too few edge points are found to fit a circle.
    """
    if not radius > 2:
        raise ValueError(f"radius must be larger than 2 pixels, not {radius}")
    if ellipse is not None:
        center, guess = ellipse.center, _along(ellipse)
    else:
        guess = radius
    points = _select_strong(*radial_edges(image, center, guess, inner=1 - search, outer=1 + search))
    if len(points) < 8:
        raise SphereNotFoundError(f"no silhouette edge found around ({center[0]:.1f}, {center[1]:.1f}) r={radius:.1f}")
    # second pass: a narrower band around the fitted circle, or ellipse when it is one
    circle = fit_circle(points, ransac=max(1.0, 0.02 * radius))
    points = points[circle.inliers]
    center, guess = circle.center, circle.radius
    if len(points) >= 20:
        try:
            first = fit_ellipse(points)
            if first.axes[1] < 0.995 * first.axes[0] and 0.8 * circle.radius < first.axes[1] <= first.axes[0] < 1.25 * circle.radius:
                center, guess = first.center, _along(first)
        except Exception:  # degenerate points: the circle it is
            pass
    points = _select_strong(*radial_edges(image, center, guess, inner=0.94, outer=1.06))
    if len(points) < 8:
        raise SphereNotFoundError(f"no silhouette edge found around ({center[0]:.1f}, {center[1]:.1f}) r={radius:.1f}")
    return _fit_outline(points, image, source)


def _fit_outline(points, image, source) -> Sphere:
    """Circle and ellipse fits of silhouette points (the ellipse refitted along itself)."""
    circle = fit_circle(points)
    ellipse = None
    if len(points) >= 20:
        try:
            ellipse = fit_ellipse(points)
        except Exception:  # degenerate points: keep the circle
            ellipse = None
        if ellipse is not None and not (0.8 * circle.radius < ellipse.axes[1] <= ellipse.axes[0] < 1.25 * circle.radius):
            ellipse = None
    if image is not None and ellipse is not None and ellipse.axes[1] < 0.995 * ellipse.axes[0]:
        # refit the edges along the ellipse, whose centre is better than the circle's
        e = ellipse

        def along(t):
            return _ellipse_radius(e, t)

        pts = _select_strong(*radial_edges(image, e.center, along, inner=0.95, outer=1.05))
        if len(pts) >= 20:
            try:
                ellipse = fit_ellipse(pts)
                points = pts[ellipse.inliers]
            except Exception:
                pass
    inliers = points[circle.inliers] if len(circle.inliers) == len(points) else points
    center = ellipse.center if ellipse is not None and ellipse.axes[1] < 0.995 * ellipse.axes[0] else circle.center
    return Sphere(center, circle.radius, ellipse, circle.rms, inliers, source)


def refine_on_frames(frames, sphere: Sphere, *, band: float = 0.05) -> Sphere | None:
    """Refit a silhouette from every frame's own edges: the median per direction of the clean ones.

    The per-pixel maximum of a stack mixes frames, which shifts an anti-aliased edge where the
    sphere's rim is lit in some frames and shadowed in others; each frame alone is consistent.
    A frame's edge counts where it is clear (strong, and the sphere's side is flat near the limb,
    beyond the edge's blur: a lens blur of a pixel leaves a clean edge 7 % short of its level
    1.5 px in, so that read there every lit edge would fail, and only the weak, ambiguous edges
    of an unlit glossy rim, a few pixels inside the silhouette, would be left).

    Parameters
    ----------
    frames : ndarray of shape (N, H, W)
    sphere : Sphere
        The silhouette to refine (e.g. from :func:`refine_sphere` on the maximum image).
    band : float
        Relative half-width of the band searched around the outline.

    Returns
    -------
    Sphere or None
        None when too few directions have a clean edge in any frame.
    """
    e = sphere.ellipse if sphere.elliptical else None
    center = e.center if e is not None else sphere.center

    def along(t):
        return _ellipse_radius(e, t) if e is not None else sphere.radius

    distances, clean = [], []
    for frame in frames:
        theta, r_edge, strength, ramp = edge_profiles(np.asarray(frame, np.float32), center,
                                                      along if e is not None else sphere.radius,
                                                      inner=1 - band, outer=1 + band, beyond_blur=True)
        good = (strength > max(1e-6, 0.3 * np.percentile(strength, 80))) & (ramp <= _MAX_RAMP)
        distances.append(r_edge)
        clean.append(good)
    distances, clean = np.array(distances), np.array(clean)
    counts = clean.sum(axis=0)
    usable = counts >= max(1, int(0.1 * len(frames)))
    if usable.sum() < 0.4 * len(theta):
        return None
    median = np.array([np.median(distances[clean[:, k], k]) for k in np.nonzero(usable)[0]])
    angles = theta[usable]
    points = np.stack([center[0] + median * np.sin(angles), center[1] + median * np.cos(angles)], axis=1)
    return _fit_outline(points, None, sphere.source)


def _along(ellipse: CurveFit):
    """The ellipse's radius as a function of the angle."""
    return lambda t: _ellipse_radius(ellipse, t)


def _ellipse_radius(ellipse: CurveFit, t: float) -> float:
    a, b = ellipse.axes
    phi = t - ellipse.angle
    return a * b / np.hypot(b * np.cos(phi), a * np.sin(phi))


def log_image(image):
    """A logarithmic copy, so faint silhouettes in dark images show as well as bright ones."""
    floor = max(float(np.percentile(image, 1)), 2.0 / 255)
    return np.log(np.clip(image, 0, None) + floor).astype(np.float32)


def fit_silhouette(maximum, median, center, radius, *, ellipse: CurveFit | None = None, frames=None,
                   source: str = "auto", search: float = 0.1) -> Sphere | None:
    """Fit a sphere's silhouette near a guess; None when no fit is trustworthy.

    The guess is refined on the stack's per-pixel maximum (else on log images of the median and
    the maximum, for faint silhouettes in dark images), then, when ``frames`` are given, on every
    frame's own edges (:func:`refine_on_frames`). See :func:`good_fit`.
    """
    for image in (maximum, log_image(median), log_image(maximum)):
        try:
            sphere = refine_sphere(image, tuple(center), radius, ellipse=ellipse, source=source, search=search)
        except SphereNotFoundError:
            continue
        if not good_fit(sphere, radius):
            continue
        if frames is not None and image is maximum:
            better = refine_on_frames(frames, sphere)
            if better is not None and good_fit(better, radius):
                return better
        return sphere
    return None


def good_fit(sphere: Sphere, expected: float) -> bool:
    """Whether a refined silhouette is trustworthy: edges on most of it, a small residual
    (to the circle, or to the ellipse when the silhouette is elliptical), the expected size."""
    count = int(np.clip(2 * np.pi * sphere.radius, 90, 1440))
    rms = sphere.rms if sphere.ellipse is None else min(sphere.rms, sphere.ellipse.rms)
    return (
        len(sphere.edge_points) >= 0.4 * count
        and rms <= max(0.35, 0.006 * sphere.radius)
        and abs(sphere.radius - expected) <= 0.12 * expected
    )


def on_sphere(sphere: Sphere, points, *, fraction: float = 1.0) -> np.ndarray:
    """Return which ``(row, col)`` points lie inside ``fraction`` of the silhouette."""
    points = np.asarray(points, np.float64).reshape(-1, 2)
    if sphere.ellipse is not None:
        e = sphere.ellipse
        return ellipse_distance(points, e.center, (e.axes[0] * fraction, e.axes[1] * fraction), e.angle) <= 0
    return np.hypot(*(points - np.asarray(sphere.center)).T) <= fraction * sphere.radius
