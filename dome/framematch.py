"""Which frame shows which LED: the highlights on the spheres, with the controller's timing.

In a controller-driven run (:mod:`dome.autorun`) the dome lights LED after LED and fires the
camera on its own timer; the host only sees files. Their order and times say roughly which
shot each is, but a late copy, a missed shot or a doubled one shifts every later guess. So each
frame is matched by the light it shows, and the timing only breaks near ties:

1. The highlight of LED ``k`` on a mirror sphere sits at ``c + r·s_k`` in the image, where
   ``s_k`` is the unit half-vector of the LED's direction and the camera's (its ``(row, col)``
   from :func:`light_offsets`) and ``c, r`` are the sphere's centre and radius in pixels.
2. :func:`fit_model` finds ``c, r`` for each sphere from the frames alone — no assignment
   needed to start: the cloud of highlights is matched to the cloud of predictions by its mean
   and spread, then refined by assigning (Hungarian) and refitting, a few rounds.
3. :func:`match_frames` assigns frames to LEDs one to one, minimising the image error (pixels)
   plus a small timing term, with "no LED" allowed for a frame that fits none within the
   tolerance (an extra, a dark or a wrong frame). A second frame of the same LED (a doubled
   shot) cannot take another LED's place: it would miss that LED's highlight by more than the
   tolerance, which is below half the distance between any two LEDs' highlights.

Examples
--------
>>> import numpy as np
>>> dirs = np.array([[0, 0, 1], [0.6, 0, 0.8], [0, 0.6, 0.8], [-0.6, 0, 0.8], [0, -0.6, 0.8]])
>>> offsets = light_offsets(dirs)
>>> truth = np.array([[30.0, 20.0]]), np.array([12.0])
>>> spots = truth[0][None, :, :] + truth[1][None, :, None] * offsets[[3, 1, 0, 4, 2]][:, None, :]
>>> result = match_frames(spots, offsets, times=np.arange(5.0), slots=np.arange(5.0))
>>> result.leds          # the frames came in another order than the LEDs: the image decides
[3, 1, 0, 4, 2]
>>> [round(float(v), 1) for v in (*result.model.centers[0], result.model.radii[0])]
[30.0, 20.0, 12.0]
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.optimize import linear_sum_assignment

__all__ = ["MatchResult", "SphereModel", "fit_model", "light_offsets", "match_frames",
           "near_offsets", "refine_near"]

#: Weight of one schedule period of timing error against one pixel of image error.
TIMING_WEIGHT_PX = 0.5
#: Image tolerance: this fraction of the smallest distance between two LEDs' highlights.
TOLERANCE_FRACTION = 0.4
#: Matched frames from which the radius is fitted as a 2x2 map rather than one number.
AFFINE_PAIRS = 8


def light_offsets(directions) -> np.ndarray:
    """Return each light's highlight offset on a unit mirror sphere, ``(row, col)``, shape (N, 2).

    Orthographic camera looking down the z axis (dome frame: x to the image right, y to the
    image top): the normal that mirrors the light into the camera is the half-vector
    ``normalize(l + (0, 0, 1))``; its image offset is ``(-n_y, n_x)`` radii.

    Examples
    --------
    >>> light_offsets([[0, 0, 1], [1, 0, 0]]).round(3).tolist()
    [[-0.0, 0.0], [-0.0, 0.707]]
    """
    d = np.asarray(directions, np.float64)
    if d.ndim != 2 or d.shape[1] != 3 or not np.all(np.isfinite(d)):
        raise ValueError(f"directions must be finite, of shape (N, 3), got {d.shape}")
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    half = d + np.array([0.0, 0.0, 1.0])
    half /= np.linalg.norm(half, axis=1, keepdims=True)
    return np.stack([-half[:, 1], half[:, 0]], axis=1)


def near_offsets(positions_mm, centers, radii, image_size, pixel_mm: float) -> np.ndarray:
    """Return each light's highlight offset per sphere for near lights, shape (N, D, 2).

    A light at ``positions_mm`` (dome frame) is seen from each sphere's own centre: the sphere
    at image ``(row, col)`` lies at ``((col - W/2)·p, (H/2 - row)·p, r·p)`` mm (resting on the
    object plane), ``p`` the pixel size in mm.

    Examples
    --------
    >>> far = light_offsets([[0, 0, 1000.0]])
    >>> near = near_offsets([[0, 0, 1000.0]], [[50.0, 80.0]], [10.0], (160, 100), 0.5)
    >>> bool(np.allclose(near[:, 0], far, atol=1e-3)), near.shape
    (True, (1, 1, 2))
    """
    p = np.asarray(positions_mm, np.float64)
    centers = np.asarray(centers, np.float64)
    width, height = image_size
    where = np.stack([(centers[:, 1] - width / 2) * pixel_mm, (height / 2 - centers[:, 0]) * pixel_mm,
                      np.asarray(radii, np.float64) * pixel_mm], axis=1)  # (D, 3)
    out = [light_offsets(p - where[d]) for d in range(len(where))]
    return np.stack(out, axis=1)


def _per_sphere(offsets: np.ndarray, d: int) -> np.ndarray:
    """The (N, 2) offsets of sphere ``d`` (far lights: the same for every sphere)."""
    return offsets[:, d] if offsets.ndim == 3 else offsets


@dataclasses.dataclass(frozen=True)
class SphereModel:
    """Each sphere's centre ``(row, col)`` and radius in pixels, as the highlights show them."""

    centers: np.ndarray  # (D, 2)
    radii: np.ndarray  # (D,)
    shapes: np.ndarray | None = None  # (D, 2, 2): the radius as a small affine map, if fitted

    def predict(self, offsets: np.ndarray) -> np.ndarray:
        """Return the predicted highlights of each light on each sphere, shape (N, D, 2)."""
        o = offsets if offsets.ndim == 3 else np.repeat(offsets[:, None, :], len(self.centers), 1)
        if self.shapes is None:
            return self.centers[None, :, :] + self.radii[None, :, None] * o
        return self.centers[None, :, :] + np.einsum("dij,ndj->ndi", self.shapes, o)

    def errors(self, spots: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        """Return the image error (px, mean over spheres) of each frame against each light (F, N)."""
        predicted = self.predict(offsets)
        return np.linalg.norm(spots[:, None, :, :] - predicted[None], axis=3).mean(axis=2)

    def spacing(self, offsets: np.ndarray) -> float:
        """Return the smallest distance (px) between two lights' predicted highlights."""
        if len(offsets) < 2:
            return float("inf")
        p = self.predict(offsets).reshape(len(offsets), -1, 2)
        d = np.linalg.norm(p[:, None] - p[None], axis=3).mean(axis=2)
        return float(d[~np.eye(len(offsets), dtype=bool)].min())


def _refit(spots: np.ndarray, offsets: np.ndarray, pairs: list[tuple[int, int]]) -> SphereModel:
    """Least squares of ``spot = c + r·s`` per sphere over the (frame, light) pairs.

    With enough pairs (8 or more) the radius becomes a 2x2 map ``spot = c + A·s``: it absorbs
    what the orthographic, distant-light model leaves out (the LEDs are near, the spheres off
    the image centre, the lens not quite orthographic).
    """
    frames = np.array([f for f, _ in pairs])
    lights = np.array([k for _, k in pairs])
    centers, radii, shapes = [], [], []
    for d in range(spots.shape[1]):
        s = _per_sphere(offsets, d)[lights]  # (P, 2)
        h = spots[frames, d]  # (P, 2)
        n = len(pairs)
        a = np.zeros((2 * n, 3))
        a[0::2, 0], a[1::2, 1] = 1.0, 1.0
        a[0::2, 2], a[1::2, 2] = s[:, 0], s[:, 1]
        solution, *_ = np.linalg.lstsq(a, h.reshape(-1), rcond=None)
        centers.append(solution[:2])
        radii.append(max(float(solution[2]), 1e-6))
        if n >= AFFINE_PAIRS:
            design = np.hstack([np.ones((n, 1)), s])
            coef, *_ = np.linalg.lstsq(design, h, rcond=None)  # (3, 2)
            centers[-1] = coef[0]
            shapes.append(coef[1:].T)
    if len(shapes) == spots.shape[1]:
        return SphereModel(np.asarray(centers), np.asarray(radii), np.asarray(shapes))
    return SphereModel(np.asarray(centers), np.asarray(radii))


def _assign(cost: np.ndarray, reject: float) -> list[int | None]:
    """One-to-one assignment of rows to columns, or to nothing at cost ``reject``."""
    f, n = cost.shape
    padded = np.full((f, n + f), float(reject))
    padded[:, :n] = cost
    rows, cols = linear_sum_assignment(padded)
    out: list[int | None] = [None] * f
    for r, c in zip(rows, cols):
        out[r] = int(c) if c < n else None
    return out


def _moments(spots: np.ndarray, offsets: np.ndarray) -> SphereModel:
    """The model whose predictions have the mean and spread of the highlights (no assignment)."""
    centers, radii = [], []
    for d in range(spots.shape[1]):
        o = _per_sphere(offsets, d)
        spread_s = np.sqrt(((o - o.mean(axis=0)) ** 2).sum(axis=1).mean())
        h = spots[:, d]
        spread_h = np.sqrt(((h - h.mean(axis=0)) ** 2).sum(axis=1).mean())
        r = spread_h / spread_s if spread_s > 0 else 1.0
        centers.append(h.mean(axis=0) - r * o.mean(axis=0))
        radii.append(max(r, 1e-6))
    return SphereModel(np.asarray(centers), np.asarray(radii))


def _refine(model: SphereModel, spots: np.ndarray, offsets: np.ndarray, rounds: int) -> SphereModel:
    """Assign (Hungarian) and refit, a few rounds."""
    for _ in range(rounds):
        errors = model.errors(spots, offsets)
        reject = max(2.0, TOLERANCE_FRACTION * model.spacing(offsets) * 2)
        pairs = [(f, k) for f, k in enumerate(_assign(errors, reject)) if k is not None]
        if len(pairs) < 2:
            break
        refit = _refit(spots, offsets, pairs)
        done = refit.shapes is not None and model.shapes is not None and np.allclose(
            refit.shapes, model.shapes, atol=1e-4) and np.allclose(refit.centers, model.centers,
                                                                    atol=1e-4)
        model = refit
        if done:
            break
    return model


def _score(model: SphereModel, spots: np.ndarray, offsets: np.ndarray,
           min_tolerance_px: float) -> tuple[int, float]:
    """How well a model explains the frames: frames matched within tolerance, then -error."""
    errors = model.errors(spots, offsets)
    tolerance = max(min_tolerance_px, TOLERANCE_FRACTION * model.spacing(offsets))
    given = _assign(np.where(errors <= tolerance, errors, 1e6), 1e5)
    matched = [errors[f, k] for f, k in enumerate(given) if k is not None]
    return len(matched), -float(np.mean(matched)) if matched else 0.0


def fit_model(spots, offsets, *, starts=(), rounds: int = 8,
              min_tolerance_px: float = 1.5) -> SphereModel:
    """Fit every sphere's centre and radius to the highlights of a set of frames.

    Several starts are refined (assign, refit) and the one that explains most frames within
    the tolerance wins: the mean and spread of the highlights (right when most LEDs have a
    frame, whatever their order), plus any ``starts`` the caller knows — a first model (from
    the dark discs of the spheres) or ``(frame, light)`` pairs (from the timing), right when
    many frames are missing.

    Parameters
    ----------
    spots : array of shape (F, D, 2)
        The highlight ``(row, col)`` of each frame on each of D spheres (lit frames only).
    offsets : array of shape (N, 2) or (N, D, 2)
        :func:`light_offsets` of the lights the frames may show (or :func:`near_offsets`).
    starts : iterable of SphereModel or list of (int, int)
        More starting points.

    Examples
    --------
    >>> offsets = light_offsets([[0, 0, 1], [0.8, 0, 0.6], [0, 0.8, 0.6]])
    >>> spots = (np.array([50.0, 40.0]) + 10 * offsets)[:, None, :]
    >>> model = fit_model(spots[::-1], offsets)
    >>> model.centers.round(2).tolist(), model.radii.round(2).tolist()
    ([[50.0, 40.0]], [10.0])
    """
    spots = np.asarray(spots, np.float64)
    offsets = np.asarray(offsets, np.float64)
    if spots.ndim != 3 or spots.shape[2] != 2 or len(spots) == 0:
        raise ValueError(f"spots must have shape (F, D, 2) with F >= 1, got {spots.shape}")
    candidates = [_moments(spots, offsets)]
    for start in starts:
        if isinstance(start, SphereModel):
            candidates.append(start)
        elif len(start) >= 2:
            candidates.append(_refit(spots, offsets, list(start)))
    best, best_score = None, None
    for start in candidates:
        model = _refine(start, spots, offsets, rounds)
        score = _score(model, spots, offsets, min_tolerance_px)
        if best_score is None or score > best_score:
            best, best_score = model, score
    return best


def refine_near(spots, positions_mm, image_size, model: SphereModel, *, steps: int = 24,
                min_tolerance_px: float = 1.5) -> tuple[SphereModel, np.ndarray]:
    """Refit a far-light model with near lights; return ``(model, offsets)`` of the best fit.

    The pixel size is not known: image widths from 2 % to 200 % of the dome's radius are tried
    (geometric steps), each refined from the far model, and the far model itself is kept when
    none explains more frames or fits them closer.

    Examples
    --------
    >>> positions = [[0, 0, 250.0], [150, 0, 200], [0, 150, 200], [-150, 0, 200], [0, -150, 200],
    ...              [100, 100, 200], [-100, 100, 200], [100, -100, 200], [-100, -100, 200]]
    >>> truth = near_offsets(positions, [[30.0, 40.0]], [12.0], (160, 120), 0.6)
    >>> spots = np.array([30.0, 40.0]) + 12.0 * truth
    >>> far = fit_model(spots, light_offsets(positions))
    >>> model, offsets = refine_near(spots, positions, (160, 120), far)
    >>> worst = lambda m, o: float(m.errors(spots, o).diagonal().max())
    >>> worst(far, light_offsets(positions)) > 0.1, worst(model, offsets) < 0.05
    (True, True)
    """
    spots = np.asarray(spots, np.float64)
    positions = np.asarray(positions_mm, np.float64)
    far = light_offsets(positions)
    best = (_score(model, spots, far, min_tolerance_px), model, far)
    radius = float(np.median(np.linalg.norm(positions, axis=1)))
    for width_mm in radius * np.geomspace(0.02, 2.0, steps):
        pixel = width_mm / image_size[0]
        offsets = near_offsets(positions, best[1].centers, best[1].radii
                               if best[1].shapes is None else
                               np.abs(np.linalg.det(best[1].shapes)) ** 0.5, image_size, pixel)
        candidate = _refine(model, spots, offsets, 4)
        score = _score(candidate, spots, offsets, min_tolerance_px)
        if score > best[0]:
            best = (score, candidate, offsets)
    return best[1], best[2]


@dataclasses.dataclass(frozen=True)
class MatchResult:
    """Frames matched to lights.

    Attributes
    ----------
    leds : list of int or None
        Per frame, the index (into the lights) it was given, or None (it fits no light).
    image_best : list of int
        Per frame, the light its highlights fit best, whatever the timing says.
    errors_px : ndarray of shape (F,)
        Per frame, the image error against the light it was given (or its best one).
    tolerance_px : float
        The largest image error a frame may have to count as showing a light.
    latency_s : float
        The camera's delay from a shot to its file, as the matched frames show it.
    model : SphereModel
    """

    leds: list[int | None]
    image_best: list[int]
    errors_px: np.ndarray
    tolerance_px: float
    latency_s: float
    model: SphereModel


def match_frames(spots, offsets, *, times, slots, period_s: float = 1.0,
                 model: SphereModel | None = None, min_tolerance_px: float = 1.5) -> MatchResult:
    """Assign frames to lights by their highlights, with the timing as a tie-breaker.

    Parameters
    ----------
    spots : array of shape (F, D, 2)
        Each frame's highlight on each sphere.
    offsets : array of shape (N, 2)
        :func:`light_offsets` of the lights of the run, in the controller's order.
    times : array of shape (F,)
        When each file came (any clock, the same as ``slots``).
    slots : array of shape (N,)
        When the controller fired each light's shot (its schedule).
    period_s : float
        Time between two shots: the unit of the timing term.
    model : SphereModel, optional
        Fitted already (default: :func:`fit_model` of these frames).
    min_tolerance_px : float
        The image tolerance is never below this (sensor noise moves a highlight ~1 px).
    """
    spots = np.asarray(spots, np.float64)
    offsets = np.asarray(offsets, np.float64)
    times, slots = np.asarray(times, np.float64), np.asarray(slots, np.float64)
    if len(times) != len(spots) or len(slots) != len(offsets):
        raise ValueError("times must give one time per frame and slots one per light")
    if model is None:
        model = fit_model(spots, offsets)
    errors = model.errors(spots, offsets)
    tolerance = max(min_tolerance_px, TOLERANCE_FRACTION * model.spacing(offsets))
    best = [int(k) for k in errors.argmin(axis=1)]
    confident = [f for f, k in enumerate(best) if errors[f, k] <= tolerance]
    latency = float(np.median([times[f] - slots[best[f]] for f in confident])) if confident else 0.0
    timing = np.minimum(np.abs(times[:, None] - latency - slots[None, :]) / max(period_s, 1e-6), 4.0)
    cost = errors + TIMING_WEIGHT_PX * timing
    cost[errors > tolerance] = 1e6  # never given a light its highlights do not show
    given = _assign(cost, 1e5)
    picked = np.array([errors[f, k if k is not None else best[f]] for f, k in enumerate(given)])
    return MatchResult(given, best, picked, tolerance, latency, model)
