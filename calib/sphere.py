"""Finding calibration spheres in a stack: where a small highlight moves over a disc.

Every frame's small bright spots (far brighter than both the frame's smooth background and the
per-pixel median of the stack) are collected; spots from many frames that crowd together mark
a sphere (each frame's strongest spot leads: weaker ones may be bright surroundings mirrored
near the rim); its centre is where the edge normals of the (logarithmic) median image point (a
gradient Hough vote; the next peaks and OpenCV's Hough circles are tried when a centre leads to
no silhouette), its radius the outermost edge that runs around most of that centre, and the
silhouette is then fitted to sub-pixel accuracy (:mod:`calib.silhouette`) and replaced by a
larger concentric one where there is one (a chrome sphere mirrors rings inside its outline).

All coordinates are ``(row, col)`` pixels; images are float arrays, about 0..1.

Examples
--------
>>> import numpy as np
>>> rows, cols = np.mgrid[0:120, 0:160]
>>> def frame(r, c):
...     disc = (rows - 60) ** 2 + (cols - 80) ** 2 < 30**2
...     return np.where(disc, 0.02, 0.4) + 0.9 * np.exp(-((rows - r) ** 2 + (cols - c) ** 2) / 3.0)
>>> spots = [(52, 74), (66, 90), (58, 70), (63, 84), (55, 88), (68, 75)]
>>> [sphere] = find_spheres(np.array([frame(r, c) for r, c in spots]))
>>> np.round(sphere.center).tolist(), round(sphere.radius)
([60.0, 80.0], 30)
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial import cKDTree

from calib import _cv
from calib.errors import SphereNotFoundError
from calib.silhouette import (  # noqa: F401 (re-exported: the sphere API lives here too)
    Sphere,
    edge_profiles,
    fit_silhouette,
    good_fit,
    log_image,
    on_sphere,
    radial_edges,
    refine_on_frames,
    refine_sphere,
)


def _spots(frame, median, size):
    """Centroids and peaks of the small bright spots of one frame: far brighter than both the
    frame's smooth background and the stack's median there (a highlight, not shading)."""
    background = np.maximum(_cv.grey_opening(frame, size), median)
    score = frame - background
    peak = float(score.max())
    if peak < 0.02:
        return np.zeros((0, 2)), np.zeros(0)
    # far brighter: three times its background, or (on a bright glossy or white sphere, whose
    # diffuse shading is the background: half the full scale under the highlight) a quarter of
    # the full scale above it
    bright = (frame > 3.0 * background + 0.01) | (score > 0.25)
    labels, areas, centroids = _cv.connected_components((score > 0.5 * peak) & bright)
    if len(areas) == 0:
        return np.zeros((0, 2)), np.zeros(0)
    # each spot's peak, from its own pixels only (ndimage.maximum sorts the whole frame's labels)
    inside = labels > 0
    peaks = np.full(len(areas), -np.inf)
    np.maximum.at(peaks, labels[inside] - 1, score[inside])
    order = np.argsort(peaks)[::-1][:8]
    return centroids[order], np.asarray(peaks)[order]


def _strongest_per_frame(points, strengths, owners):
    """The strongest of each frame's points (``points`` rows, with their ``strengths`` and owner
    frame indices ``owners``)."""
    order = np.lexsort((-strengths, owners))
    first = np.r_[True, owners[order][1:] != owners[order][:-1]]
    return points[order][first]


def _holds(highlights, center, radius) -> bool:
    """Whether most (80 %) of the highlights lie well inside the circle."""
    return bool(np.mean(np.hypot(*(highlights - np.asarray(center)).T) <= 0.97 * radius) >= 0.8)


def _window(image, start, r_max):
    """The crop of ``image`` within ``r_max`` (+2) of ``start``, and its top-left corner."""
    window = int(np.ceil(r_max + 2))
    r0, c0 = max(0, int(start[0]) - window), max(0, int(start[1]) - window)
    return image[r0 : int(start[0]) + window + 1, c0 : int(start[1]) + window + 1], r0, c0


def _vote_centers(image, start, r_min, r_max, *, count: int = 4):
    """Centres that edge normals point at (gradient Hough), searched around ``start``: the
    strongest first, up to ``count`` distinct peaks (a bright flare inside a chrome sphere can
    outvote its faint silhouette)."""
    crop, r0, c0 = _window(image, start, r_max)
    crop = _cv.gaussian_blur(crop, 1.0)
    gr, gc = np.gradient(crop)
    mag = np.hypot(gr, gc)
    if mag.max() <= 0:
        return [np.asarray(start, float)]
    rows, cols = np.nonzero(mag > np.percentile(mag, 80))
    if len(rows) > 6000:
        pick = np.random.default_rng(0).choice(len(rows), 6000, replace=False)
        rows, cols = rows[pick], cols[pick]
    unit_r, unit_c = gr[rows, cols] / mag[rows, cols], gc[rows, cols] / mag[rows, cols]
    radii = np.arange(max(1.0, r_min), r_max + 1, 1.0)
    weight = np.broadcast_to(np.sqrt(mag[rows, cols])[:, None], (len(rows), len(radii)))
    accumulator = np.zeros(crop.size, np.float64)
    for sign in (1.0, -1.0):
        vr = np.rint(rows[:, None] + sign * unit_r[:, None] * radii[None, :]).astype(np.int64)
        vc = np.rint(cols[:, None] + sign * unit_c[:, None] * radii[None, :]).astype(np.int64)
        ok = (vr >= 0) & (vr < crop.shape[0]) & (vc >= 0) & (vc < crop.shape[1])
        accumulator += np.bincount(vr[ok] * crop.shape[1] + vc[ok], weights=weight[ok], minlength=crop.size)
    accumulator = accumulator.reshape(crop.shape)
    accumulator = _cv.gaussian_blur(accumulator.astype(np.float32), 1.5)
    # only centres near the highlights count (within the search radius of the start)
    rr, cc = np.mgrid[0 : crop.shape[0], 0 : crop.shape[1]]
    near = np.hypot(rr + r0 - start[0], cc + c0 - start[1]) <= max(r_min, 3.0)
    accumulator = np.where(near, accumulator, 0.0)
    separation = max(3, int(0.3 * r_min))
    peaks = (accumulator == ndimage.maximum_filter(accumulator, 2 * separation + 1)) & (accumulator > 0)
    rows, cols = np.nonzero(peaks)
    scores = accumulator[rows, cols]
    order = np.argsort(scores)[::-1]
    keep = [k for k in order if scores[k] >= 0.3 * scores[order[0]]][:count] if len(order) else []
    if not keep:
        return [np.asarray(start, float)]
    return [np.array([rows[k] + r0, cols[k] + c0], float) for k in keep]


def _ring_radius(image, center, r_min, r_max):
    """The outermost radius whose edge runs around most of ``center``, or None."""
    r_max = max(r_max, r_min + 4)
    count = 180
    theta = np.linspace(0, 2 * np.pi, count, endpoint=False)
    radii = np.arange(max(1.0, r_min), r_max, 0.5)
    rows = center[0] + radii[None, :] * np.sin(theta)[:, None]
    cols = center[1] + radii[None, :] * np.cos(theta)[:, None]
    inside = (rows >= 0) & (rows <= image.shape[0] - 1) & (cols >= 0) & (cols <= image.shape[1] - 1)
    profiles = ndimage.map_coordinates(image, [rows, cols], order=1, mode="nearest")
    profiles = ndimage.gaussian_filter1d(profiles, 2.0, axis=1)
    deriv = np.abs(np.gradient(profiles, axis=1))
    deriv = ndimage.maximum_filter1d(deriv, 5, axis=1)
    deriv = np.where(inside, deriv, 0.0)
    support = np.percentile(deriv, 50, axis=0)
    floor = np.median(support) + 1e-9
    peaks = [
        i for i in range(2, len(radii) - 2)
        if support[i] >= support[i - 2 : i + 3].max() and support[i] > 4 * floor and support[i] > 0.08 * support.max()
    ]
    return float(radii[peaks[-1]]) if peaks else None


def _search_around(maximum, median, center, radius):
    """Refits from guesses around a coarse circle (its centre can be a few pixels off when other
    circular edges, such as the horizon mirrored by a chrome sphere, lie near the silhouette);
    the trustworthy fit with the most silhouette points wins."""
    best = None
    step = 0.04 * radius
    for dr in (-step, 0.0, step):
        for dc in (-step, 0.0, step):
            for scale in (0.97, 1.0, 1.03):
                guess = (center[0] + dr, center[1] + dc)
                fit = fit_silhouette(maximum, median, guess, radius * scale, search=0.06)
                if fit is not None and (best is None or len(fit.edge_points) > len(best.edge_points)):
                    best = fit
    return best


def _candidate_centers(contrast, start, highlights, r_min, r_max):
    """Sphere centres to try, best first: the gradient votes, then OpenCV's Hough circles (near
    ``start``) whose disc holds the highlights."""
    yield from _vote_centers(contrast, start, r_min, r_max)
    crop, r0, c0 = _window(contrast, start, r_max)
    for row, col, radius in _cv.hough_circles(crop, r_min, r_max):
        center = np.array([row + r0, col + c0])
        if _holds(highlights, center, radius):
            yield center


def _sphere_around(maximum, median, contrast, center, highlights, limit):
    """The silhouette around a voted centre that holds the highlights, or None."""
    # highlights lie well inside the sphere; a few may sit near its rim (mirrored bright
    # surroundings), so the radius search starts from most, not all, of them
    distance = np.hypot(*(highlights - center).T)
    reach = float(np.percentile(distance, 60))
    radius = _ring_radius(contrast, center, 1.05 * reach + 1, max(limit, 1.5 * float(distance.max()) + 4))
    if radius is None:
        return None
    sphere = fit_silhouette(maximum, median, center, radius) or _search_around(maximum, median, center, radius)
    if sphere is None or not _holds(highlights, sphere.center, sphere.radius):
        return None
    # the silhouette is the outermost circle: a chrome sphere mirrors rings of its surroundings
    # inside it (the horizon, the lit table), which a centre voted a few pixels off can take for it
    for _ in range(2):
        outer = _ring_radius(contrast, sphere.center, 1.08 * sphere.radius, max(limit, 1.3 * sphere.radius))
        if outer is None:
            break
        bigger = fit_silhouette(maximum, median, sphere.center, outer)
        if bigger is None or bigger.radius < 1.05 * sphere.radius:
            break
        sphere = bigger
    return sphere


def find_spheres(frames, *, max_spheres: int = 4, min_frames: int | None = None) -> tuple[Sphere, ...]:
    """Find the calibration spheres in a stack: where small highlights move over a disc.

    Parameters
    ----------
    frames : ndarray of shape (N, H, W)
        Grey frames, about 0..1 (a reduced-size copy of a large stack is enough; the result is
        refined at full size with :func:`refine_sphere`).
    max_spheres : int
        At most this many spheres are returned, largest support first.
    min_frames : int, optional
        Spots from at least this many frames must gather on a sphere (default: a third of N,
        at least 3).

    Returns
    -------
    tuple of Sphere
        Sorted left to right (by column).

    Raises
    ------
    SphereNotFoundError
        When the frames are dark, or no group of moving highlights sits on a visible disc.
    """
    frames = np.asarray(frames, np.float32)
    if frames.ndim != 3 or len(frames) < 1:
        raise ValueError(f"frames must have shape (N, H, W), not {frames.shape}")
    n, h, w = frames.shape
    if min_frames is None:
        min_frames = max(3, int(np.ceil(n / 3))) if n >= 3 else n
    brightest = float(frames.max())
    if brightest < 0.05:
        raise SphereNotFoundError(f"no sphere found: the {n} frames are dark (brightest value {brightest:.3f} of 1)")
    median = np.median(frames, axis=0)
    maximum = frames.max(axis=0)
    contrast = log_image(median)
    size = max(7, int(0.08 * min(h, w)))
    spots, owners, strengths = [], [], []
    for index, frame in enumerate(frames):
        centroids, peaks = _spots(frame, median, size)
        spots.append(centroids)
        strengths.append(peaks)
        owners.extend([index] * len(centroids))
    spots = np.concatenate(spots) if spots else np.zeros((0, 2))
    strengths = np.concatenate(strengths) if strengths else np.zeros(0)
    owners = np.asarray(owners)
    if len(spots) < min_frames:
        raise SphereNotFoundError(f"no sphere found: only {len(spots)} highlight spots in {n} frames")
    if len(spots) > 1:
        dist, _ = cKDTree(spots).query(spots, k=min(3, len(spots)))
        eps = max(4.0, 3.0 * float(np.median(dist[:, -1])))
        labels = fcluster(linkage(spots, "single"), eps, criterion="distance")
    else:
        labels = np.ones(1, int)
    found = []
    for label in np.unique(labels):
        members = labels == label
        if len(np.unique(owners[members])) < min_frames:
            continue
        # a frame's strongest spot on the sphere is its highlight; weaker ones may be bright
        # surroundings mirrored near the rim (a wide lens sees much of the table there)
        pts = _strongest_per_frame(spots[members], strengths[members], owners[members])
        start = np.median(pts, axis=0)
        spread = max(3.0, float(np.percentile(np.hypot(*(pts - start).T), 95)))
        limit = min(6 * spread + 10, 0.5 * max(h, w))
        for center in _candidate_centers(contrast, start, pts, 1.05 * spread + 1, limit):
            sphere = _sphere_around(maximum, median, contrast, center, pts, limit)
            if sphere is not None:
                found.append((len(np.unique(owners[members])), sphere))
                break
    if not found:
        raise SphereNotFoundError(
            f"no sphere found in {n} frames: no group of moving highlights lies on a visible disc "
            "(give the sphere by hand)"
        )
    found.sort(key=lambda item: -item[0])
    return tuple(sorted((s for _, s in found[:max_spheres]), key=lambda s: s.center[1]))
