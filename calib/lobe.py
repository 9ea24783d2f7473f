"""Where a glossy highlight says the light is: a specular lobe fitted around the mirror point.

On a mirror (chrome) the highlight is the image of the light, centred where the sphere mirrors
the light's centre, so the spot's centroid is the mirror point. On a glossy (rough) sphere it
is not. The spot is a specular lobe, ``D(n . h)`` over the normals ``n`` around the mirror
normal ``h``, with three things that pull its image off the mirror point:

* the microfacet radiance carries ``1 / (n . v)``: for the same angle from ``h`` a pixel nearer
  the rim is brighter, so the lobe's image (and, worse, a clipped blob: a level set of it)
  grows toward the rim;
* the diffuse part adds ``albedo * (n . l)``, which rises toward the light, also outward;
* a sphere's image compresses normals toward the rim, so image distances are not angles.

Outward means a normal farther from the view, so the light comes out **too low**, by more the
rougher the sphere and the lower the light (see ``benchmarks/results/calib_synthetic.md``).

:func:`fit_lobe` removes the bias by fitting the lobe where it lives, on the sphere: each pixel
near the spot has a known normal and view vector (:func:`calib.direction.visible_surface`), and
its value is modelled as ``a + g . n`` (the diffuse part, which is linear in ``n`` where lit)
plus ``k D(n . h) / (n . v)`` with ``h`` the half vector of the light and the pixel's view, ``D``
the GGX distribution of roughness ``alpha``. The unknowns are the mirror point (two image
coordinates, which give the light through the mirror model), ``alpha``, ``k``, ``a`` and ``g``.
Clipped pixels only say the model is at least the clipping level (censored residuals), so a
saturated blob's unclipped flanks carry the fit. The fit is robust (soft-L1) to what the
model leaves out (mirrored surroundings).

Examples
--------
>>> from calib.direction import Camera, sphere_geometry, highlight_direction
>>> sphere = Sphere((40.0, 40.0), 30.0)
>>> g = sphere_geometry(sphere, Camera(), (81, 81))
>>> light = np.array([0.5, 0.2, 0.0]); light[2] = np.sqrt(1 - light @ light)
>>> rows, cols = np.mgrid[0:81, 0:81]
>>> image = lobe_model(g, rows, cols, Camera(), (81, 81), light, 0.08, 0.3, 0.05, (0.0, 0.0, 0.4))
>>> fit = fit_lobe(image, g, Camera(), (81, 81), (0, 0), (36.0, 49.0), noise=0.002)
>>> direction = highlight_direction(g, fit.position, Camera(), (81, 81))[0]
>>> bool(np.degrees(np.arccos(direction @ light)) < 0.05), round(fit.roughness, 3)
(True, 0.08)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from calib.direction import Camera, SphereGeometry, highlight_direction, visible_surface
from calib.silhouette import Sphere  # noqa: F401 (doctest)

__all__ = ["LobeFit", "SCAN_ALPHAS", "fit_lobe", "lobe_model"]

_MIN_COS = 0.15  # pixels more grazing than this (n . v) are left out: the rim is blurred


@dataclass(frozen=True)
class LobeFit:
    """A fitted specular lobe.

    Attributes
    ----------
    position : tuple of float
        ``(row, col)`` image pixel of the mirror point (where the light's centre is mirrored).
    roughness : float
        The GGX ``alpha`` of the lobe (the light's size included).
    sigma_px : float
        Standard error of ``position`` from the fit's residuals and Jacobian, pixels.
    pixels : int
        Pixels fitted (clipped ones included).
    rms : float
        RMS residual of the unclipped pixels.
    strength : float
        ``k``: the lobe's peak value at ``n . v = 1``.
    """

    position: tuple[float, float]
    roughness: float
    sigma_px: float
    pixels: int
    rms: float
    strength: float = 0.0


def lobe_model(geometry: SphereGeometry, rows, cols, camera: Camera, shape, light, alpha, k, a, g):
    """Return the modelled value at pixels: ``a + g . n + k D(n . h) / (n . v)`` (0 off the sphere).

    ``D`` is the GGX distribution normalised to 1 at its peak; ``h`` the half vector of the unit
    ``light`` and each pixel's view vector. See the module's example.
    """
    normals, views = visible_surface(geometry, rows, cols, camera, shape)
    value = _model(normals, views, np.asarray(light, float), alpha, k, a, np.asarray(g, float))
    return np.where(np.isfinite(value), value, 0.0)


def _model(normals, views, light, alpha, k, a, g):
    half = light + views
    half = half / np.linalg.norm(half, axis=-1, keepdims=True)
    c = np.clip(np.sum(normals * half, axis=-1), 0.0, 1.0)
    alpha2 = alpha * alpha
    lobe = (alpha2 / (c * c * (alpha2 - 1.0) + 1.0)) ** 2
    ndotv = np.sum(normals * views, axis=-1)
    diffuse = a + normals @ g
    return diffuse + k * lobe / np.maximum(ndotv, _MIN_COS)


#: The roughnesses :func:`fit_lobe` tries at the centroid before fitting (see ``give_up``).
SCAN_ALPHAS = (0.02, 0.04, 0.07, 0.12, 0.2, 0.35)


def fit_lobe(image, geometry: SphereGeometry, camera: Camera, shape, origin, start, *, noise: float = 0.005,
             saturation: float | None = None, reach: float | None = None, alpha: float | None = None,
             give_up: float | None = None) -> LobeFit | None:
    """Fit a specular lobe around a highlight; return where its mirror point is.

    Parameters
    ----------
    image : ndarray of shape (h, w)
        The frame or a crop of it, grey, linear (values proportional to radiance).
    geometry : SphereGeometry
        The sphere in 3D (image coordinates of the whole frame).
    camera : Camera
    shape : (H, W)
        The whole frame's size.
    origin : (row, col)
        Where ``image`` lies in the frame.
    start : (row, col)
        A first guess of the mirror point, frame coordinates (the spot's centroid).
    noise : float
        The image noise; it sets the scale of the robust loss.
    saturation : float, optional
        Values at or above this are clipped (censored); None: nothing is.
    reach : float, optional
        Radius in pixels of the area fitted around ``start`` (default: a third of the sphere's
        radius, at least 6 px).
    alpha : float, optional
        First guess of the roughness (default: the best of :data:`SCAN_ALPHAS` at ``start``).
    give_up : float, optional
        Before fitting, the lobe is tried at ``start`` with each of :data:`SCAN_ALPHAS`; when
        the best leaves an RMS residual (of the unclipped pixels) over ``give_up`` noise levels,
        the spot is no lobe (a mirror's flat-topped disc of the light: the image of the light,
        not a distribution of normals) and None is returned at once, without the fit.

    Returns
    -------
    LobeFit or None
        None when the area holds too few pixels, the fit fails, or its mirror point leaves the
        area fitted (then there is no lobe to speak of, and the centroid stands).
    """
    image = np.asarray(image, np.float64)
    radius = geometry.radius
    reach = max(6.0, radius / 3.0) if reach is None else float(reach)
    r0, c0 = origin
    rows, cols = np.mgrid[0 : image.shape[0], 0 : image.shape[1]]
    rows, cols = rows + r0, cols + c0
    near = (rows - start[0]) ** 2 + (cols - start[1]) ** 2 <= reach * reach
    normals, views = visible_surface(geometry, rows[near], cols[near], camera, shape)
    keep = np.isfinite(normals[:, 0]) & (np.sum(normals * views, axis=-1) > _MIN_COS)
    if keep.sum() < 30:
        return None
    normals, views, values = normals[keep], views[keep], image[near][keep]
    clipped = np.zeros(len(values), bool) if saturation is None else values >= saturation
    if (~clipped).sum() < 20:
        return None
    start = np.asarray(start, float)
    free = ~clipped
    ndotv = np.maximum(np.sum(normals * views, axis=-1), _MIN_COS)
    design = np.concatenate([np.zeros((len(values), 1)), np.ones((len(values), 1)), normals], axis=1)

    def linear_part(p):
        """The lobe shape at (shift, alpha); k, a, g by linear least squares on the unclipped pixels."""
        light = highlight_direction(geometry, start + p[:2], camera, shape)[0]
        if light is None:
            return None, None
        half = light + views
        half /= np.linalg.norm(half, axis=-1, keepdims=True)
        c = np.clip(np.sum(normals * half, axis=-1), 0.0, 1.0)
        alpha2 = np.exp(2 * p[2])
        design[:, 0] = (alpha2 / (c * c * (alpha2 - 1.0) + 1.0)) ** 2 / ndotv
        coef = np.linalg.lstsq(design[free], values[free], rcond=None)[0]
        return design @ coef, coef

    def residuals(p):
        model, _ = linear_part(p)
        if model is None:
            return np.full(len(values), 10.0)
        out = model - values
        if saturation is not None:
            out[clipped] = np.minimum(model[clipped] - saturation, 0.0)
        return out

    scale = max(3.0 * noise, 1e-3)
    if alpha is None or give_up is not None:
        tried = []
        for a in SCAN_ALPHAS:
            model, _ = linear_part(np.array([0.0, 0.0, np.log(a)]))
            if model is not None:
                tried.append((float(np.sqrt(np.mean((model - values)[free] ** 2))), a))
        if not tried:
            return None
        best_rms, best_alpha = min(tried)
        if give_up is not None and best_rms > give_up * max(noise, 1e-6):
            return None
        alpha = best_alpha if alpha is None else alpha
    try:
        fit = least_squares(residuals, np.array([0.0, 0.0, np.log(alpha)]), loss="soft_l1", f_scale=scale,
                            x_scale=[1.0, 1.0, 0.3], bounds=([-reach, -reach, np.log(0.003)], [reach, reach, np.log(0.7)]),
                            max_nfev=60)
    except (ValueError, np.linalg.LinAlgError):
        return None
    shift = fit.x[:2]
    _, coef = linear_part(fit.x)
    if coef is None or coef[0] <= 0 or np.hypot(*shift) > 0.8 * reach:
        return None
    rms = float(np.sqrt(np.mean(fit.fun[free] ** 2)))
    dof = max(1, len(values) - len(fit.x) - 5)
    s2 = float(np.sum(fit.fun**2)) / dof
    try:
        cov = np.linalg.pinv(fit.jac.T @ fit.jac) * s2
        sigma = float(np.sqrt(max(cov[0, 0] + cov[1, 1], 0.0)))
    except np.linalg.LinAlgError:  # pragma: no cover
        sigma = float("inf")
    position = (float(start[0] + shift[0]), float(start[1] + shift[1]))
    return LobeFit(position, float(np.exp(fit.x[2])), sigma, int(len(values)), rms, float(coef[0]))
