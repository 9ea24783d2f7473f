"""Circle and ellipse fits."""

import numpy as np
import pytest

from calib.errors import CalibrationError
from calib.geometry import ellipse_distance, ellipse_points, fit_circle, fit_ellipse


def test_circle_fit_is_subpixel_with_noise_and_ignores_outliers():
    rng = np.random.default_rng(1)
    t = rng.uniform(0, 2 * np.pi, 300)
    points = np.stack([40.3 + 25.0 * np.sin(t), 61.7 + 25.0 * np.cos(t)], axis=1) + rng.normal(0, 0.2, (300, 2))
    points[:20] += rng.uniform(3, 8, (20, 2))  # e.g. the sphere's stand
    fit = fit_circle(points)
    assert fit.center == pytest.approx((40.3, 61.7), abs=0.05)
    assert fit.radius == pytest.approx(25.0, abs=0.05)
    assert fit.rms < 0.3
    assert not fit.inliers[:20].any() and fit.inliers[20:].mean() > 0.95


@pytest.mark.parametrize("angle", [0.0, 0.4, -1.2, 1.5])
def test_ellipse_fit_recovers_axes_and_angle(angle):
    rng = np.random.default_rng(2)
    t = rng.uniform(0, 2 * np.pi, 400)
    points = ellipse_points((100.0, 80.0), (45.0, 38.0), angle, t) + rng.normal(0, 0.1, (400, 2))
    fit = fit_ellipse(points)
    assert fit.center == pytest.approx((100.0, 80.0), abs=0.03)
    assert fit.axes == pytest.approx((45.0, 38.0), abs=0.05)
    assert np.cos(2 * (fit.angle - angle)) == pytest.approx(1.0, abs=1e-3)
    assert np.abs(ellipse_distance(points, fit.center, fit.axes, fit.angle)).mean() < 0.15


def test_fits_need_enough_points():
    with pytest.raises(CalibrationError, match="at least 3"):
        fit_circle([[0, 0], [1, 1]])
    with pytest.raises(CalibrationError, match="at least 6"):
        fit_ellipse([[0, 0], [1, 1], [2, 0], [1, -1], [0.5, 0.5]])
    with pytest.raises(ValueError, match="shape"):
        fit_circle(np.zeros((5, 3)))
