"""Circle and ellipse fits to edge points, in ``(row, col)`` pixel coordinates.

Both fits are algebraic first (Kåsa for the circle, Halir–Flusser direct least squares for the
ellipse), then refined geometrically, and made robust by dropping points far from the curve.

Examples
--------
>>> import numpy as np
>>> t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
>>> points = np.stack([50 + 20 * np.sin(t), 70 + 20 * np.cos(t)], axis=1)
>>> circle = fit_circle(points)
>>> np.round(circle.center, 6).tolist(), round(circle.radius, 6)
([50.0, 70.0], 20.0)
>>> ellipse = fit_ellipse(np.stack([50 + 10 * np.sin(t), 70 + 30 * np.cos(t)], axis=1))
>>> np.round(ellipse.axes, 6).tolist(), round(ellipse.angle, 6)
([30.0, 10.0], 0.0)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.errors import CalibrationError


@dataclass(frozen=True)
class CurveFit:
    """A fitted circle or ellipse.

    Attributes
    ----------
    center : tuple of float
        ``(row, col)`` in pixels.
    axes : tuple of float
        Semi-axes ``(a, b)``, ``a >= b`` (equal for a circle).
    angle : float
        Radians of the major axis from +col toward +row (0 for a circle).
    rms : float
        Root-mean-square geometric distance of the inlier points to the curve, pixels.
    inliers : ndarray of bool
        Which of the given points were kept.
    """

    center: tuple[float, float]
    axes: tuple[float, float]
    angle: float
    rms: float
    inliers: np.ndarray

    @property
    def radius(self) -> float:
        """Get the mean radius ``sqrt(a * b)`` in pixels."""
        return float(np.sqrt(self.axes[0] * self.axes[1]))

    def points(self, count: int = 64) -> np.ndarray:
        """Return ``count`` ``(row, col)`` points on the curve."""
        t = np.linspace(0.0, 2 * np.pi, count, endpoint=False)
        return ellipse_points(self.center, self.axes, self.angle, t)


def ellipse_points(center, axes, angle, t) -> np.ndarray:
    """Return ``(row, col)`` points of an ellipse at parameters ``t`` (radians)."""
    a, b = axes
    ca, sa = np.cos(angle), np.sin(angle)
    x = a * np.cos(t) * ca - b * np.sin(t) * sa
    y = a * np.cos(t) * sa + b * np.sin(t) * ca
    return np.stack([center[0] + y, center[1] + x], axis=-1)


def _check_points(points, minimum: int) -> np.ndarray:
    points = np.asarray(points, np.float64)
    if points.ndim != 2 or points.shape[1] != 2:
        raise ValueError(f"points must have shape (N, 2), not {points.shape}")
    if len(points) < minimum:
        raise CalibrationError(f"need at least {minimum} edge points to fit, got {len(points)}")
    return points


def _kasa(rows, cols):
    design = np.stack([cols, rows, np.ones_like(rows)], axis=1)
    target = cols * cols + rows * rows
    solution = np.linalg.lstsq(design, target, rcond=None)[0]
    cc, cr = solution[0] / 2, solution[1] / 2
    return cr, cc, np.sqrt(max(solution[2] + cc * cc + cr * cr, 0.0))


def _circle_gauss_newton(rows, cols, cr, cc, radius, iterations=10):
    for _ in range(iterations):
        dr, dc = rows - cr, cols - cc
        dist = np.hypot(dr, dc)
        dist = np.where(dist == 0, 1e-12, dist)
        residual = dist - radius
        jac = np.stack([-dr / dist, -dc / dist, -np.ones_like(dist)], axis=1)
        step = np.linalg.lstsq(jac, -residual, rcond=None)[0]
        cr, cc, radius = cr + step[0], cc + step[1], radius + step[2]
        if np.abs(step).max() < 1e-10:
            break
    return cr, cc, radius


def _robust_mask(residual, keep, threshold):
    scale = 1.4826 * np.median(np.abs(residual[keep])) if keep.any() else 0.0
    return np.abs(residual) <= max(threshold * scale, 0.25)


def _ransac_circle(rows, cols, tolerance, trials=300, seed=0):
    """The inliers of the circle through 3 points that most points agree with."""
    rng = np.random.default_rng(seed)
    best = np.ones(len(rows), bool)
    best_count = 0
    for _ in range(trials):
        pick = rng.choice(len(rows), 3, replace=False)
        try:
            cr, cc, radius = _kasa(rows[pick], cols[pick])
        except np.linalg.LinAlgError:
            continue
        if not np.isfinite(radius) or radius <= 0:
            continue
        inliers = np.abs(np.hypot(rows - cr, cols - cc) - radius) <= tolerance
        if inliers.sum() > best_count:
            best, best_count = inliers, int(inliers.sum())
    return best


def fit_circle(points, *, outlier_sigma: float = 3.0, rounds: int = 4, ransac: float | None = None) -> CurveFit:
    """Fit a circle to ``(row, col)`` points, dropping outliers beyond ``outlier_sigma`` MADs.

    With ``ransac`` (a distance in pixels), the fit starts from the largest set of points
    within that distance of a circle through three of them, so that many outliers (edges of
    other things) cannot drag it.

    Raises
    ------
    CalibrationError
        With fewer than 3 points.
    """
    points = _check_points(points, 3)
    rows, cols = points[:, 0], points[:, 1]
    keep = np.ones(len(points), bool)
    if ransac is not None and len(points) > 10:
        keep = _ransac_circle(rows, cols, ransac)
    cr, cc, radius = _kasa(rows[keep], cols[keep])
    for _ in range(rounds):
        cr, cc, radius = _circle_gauss_newton(rows[keep], cols[keep], cr, cc, radius)
        residual = np.hypot(rows - cr, cols - cc) - radius
        new_keep = _robust_mask(residual, keep, outlier_sigma)
        if new_keep.sum() < 3 or np.array_equal(new_keep, keep):
            break
        keep = new_keep
    residual = np.hypot(rows - cr, cols - cc) - radius
    rms = float(np.sqrt(np.mean(residual[keep] ** 2)))
    return CurveFit((float(cr), float(cc)), (float(radius),) * 2, 0.0, rms, keep)


def _halir_flusser(x, y):
    """Conic coefficients (A..F of Ax²+Bxy+Cy²+Dx+Ey+F) of the direct least-squares ellipse."""
    d1 = np.stack([x * x, x * y, y * y], axis=1)
    d2 = np.stack([x, y, np.ones_like(x)], axis=1)
    s1, s2, s3 = d1.T @ d1, d1.T @ d2, d2.T @ d2
    t = -np.linalg.solve(s3, s2.T)
    m = s1 + s2 @ t
    m = np.stack([m[2] / 2, -m[1], m[0] / 2])
    evals, evecs = np.linalg.eig(m)
    evecs = np.real(evecs)
    cond = 4 * evecs[0] * evecs[2] - evecs[1] ** 2
    candidates = np.nonzero(cond > 0)[0]
    if len(candidates) == 0:
        raise CalibrationError("the edge points do not lie on an ellipse")
    a1 = evecs[:, candidates[0]]
    return np.concatenate([a1, t @ a1])


def conic_to_ellipse(conic):
    """Convert conic coefficients in (x=col, y=row) to ``(center_rc, (a, b), angle)``."""
    a, b, c, d, e, f = conic
    matrix = np.array([[a, b / 2], [b / 2, c]])
    center = np.linalg.solve(matrix, [-d / 2, -e / 2])
    value = f + 0.5 * (d * center[0] + e * center[1])
    evals, evecs = np.linalg.eigh(matrix / -value)
    if np.any(evals <= 0):
        raise CalibrationError("the edge points do not lie on an ellipse")
    axes = 1.0 / np.sqrt(evals)
    major = evecs[:, 0]
    angle = float(np.arctan2(major[1], major[0]))
    angle = (angle + np.pi / 2) % np.pi - np.pi / 2
    return (float(center[1]), float(center[0])), (float(axes[0]), float(axes[1])), angle


def ellipse_distance(points, center, axes, angle) -> np.ndarray:
    """Approximate signed distance (pixels, + outside) of ``(row, col)`` points to an ellipse."""
    points = np.asarray(points, np.float64)
    dr, dc = points[:, 0] - center[0], points[:, 1] - center[1]
    ca, sa = np.cos(angle), np.sin(angle)
    u, v = dc * ca + dr * sa, -dc * sa + dr * ca
    a, b = axes
    value = (u / a) ** 2 + (v / b) ** 2 - 1.0
    grad = 2 * np.hypot(u / (a * a), v / (b * b))
    return value / np.where(grad == 0, 1e-12, grad)


def _ellipse_refine(points, center, axes, angle, iterations=8):
    """Gauss-Newton on the first-order geometric distance, parameters (cr, cc, a, b, angle)."""
    params = np.array([center[0], center[1], axes[0], axes[1], angle], float)

    def residual(p):
        return ellipse_distance(points, (p[0], p[1]), (p[2], p[3]), p[4])

    for _ in range(iterations):
        r0 = residual(params)
        jac = np.empty((len(points), 5))
        for k in range(5):
            h = 1e-6 * max(1.0, abs(params[k]))
            probe = params.copy()
            probe[k] += h
            jac[:, k] = (residual(probe) - r0) / h
        step = np.linalg.lstsq(jac, -r0, rcond=None)[0]
        params += step
        if np.abs(step).max() < 1e-9:
            break
    a, b, angle = params[2], params[3], params[4]
    if b > a:
        a, b, angle = b, a, angle + np.pi / 2
    angle = (angle + np.pi / 2) % np.pi - np.pi / 2
    return (float(params[0]), float(params[1])), (float(abs(a)), float(abs(b))), float(angle)


def fit_ellipse(points, *, outlier_sigma: float = 3.0, rounds: int = 4) -> CurveFit:
    """Fit an ellipse to ``(row, col)`` points (Halir–Flusser, then geometric refinement).

    Raises
    ------
    CalibrationError
        With fewer than 6 points, or points that do not make an ellipse.
    """
    points = _check_points(points, 6)
    mean = points.mean(axis=0)
    scale = max(points.std(), 1e-9)
    norm = (points - mean) / scale
    keep = np.ones(len(points), bool)
    params = None
    for _ in range(rounds):
        conic = _halir_flusser(norm[keep, 1], norm[keep, 0])
        center, axes, angle = conic_to_ellipse(conic)
        center = (center[0] * scale + mean[0], center[1] * scale + mean[1])
        axes = (axes[0] * scale, axes[1] * scale)
        params = _ellipse_refine(points[keep], center, axes, angle)
        residual = ellipse_distance(points, *params)
        new_keep = _robust_mask(residual, keep, outlier_sigma)
        if new_keep.sum() < 6 or np.array_equal(new_keep, keep):
            break
        keep = new_keep
    residual = ellipse_distance(points, *params)
    rms = float(np.sqrt(np.mean(residual[keep] ** 2)))
    return CurveFit(params[0], params[1], params[2], rms, keep)
