"""The light direction from the shading of the whole visible sphere (a Lambertian fit).

A sphere that is not a perfect mirror also shades: its diffuse part is ``albedo * max(n . l, 0)``
plus some ambient light, and its normals ``n`` are known everywhere from the silhouette
(:func:`calib.direction.visible_surface`). Over the lit part of the disc the value is linear in
``n``, ``I = c + b . n`` with ``b = albedo * l``, so the light is ``b / |b|``: a cue that does not
use the highlight at all. :func:`fit_shading` fits it robustly:

* the rim (``n . v`` below 0.6: blur, the mirrored surroundings that Fresnel brightens toward the
  rim, a lobe's grazing tails), clipped pixels and the pixels
  given as ``exclude`` (the highlight) are left out;
* the attached shadow and the terminator (``b . n`` under a tenth of ``|b|``) are left out, the
  lit set re-chosen at each round;
* residuals beyond 3 robust sigmas (what the highlight and reflections leave) get no weight
  (Tukey's biweight, iteratively reweighted least squares).

Its uncertainty is *measured*, not assumed: the fit is repeated with each of eight sectors of
the disc left out (a jackknife), and once on the inner disc alone (``n . v`` above 0.8), whose
difference from the whole fit is added in quadrature; so a model that does not hold (a mirror's
reflections, a tone curve, a non-Lambertian coat, light mirrored near the rim) shows up as
disagreement and gets little weight when combined with the highlight
(:func:`calib.cues.combine_cues`).

Examples
--------
>>> from calib.direction import Camera, sphere_geometry, visible_surface
>>> from calib.silhouette import Sphere
>>> g = sphere_geometry(Sphere((50.0, 50.0), 40.0), Camera(), (101, 101))
>>> rows, cols = np.mgrid[0:101, 0:101]
>>> normals, _ = visible_surface(g, rows, cols, Camera(), (101, 101))
>>> light = np.array([0.6, -0.3, 0.742]) / np.linalg.norm([0.6, -0.3, 0.742])
>>> image = np.nan_to_num(0.02 + 0.7 * np.clip(normals @ light, 0, None))
>>> fit = fit_shading(image, g, Camera(), (101, 101), (0, 0), noise=0.002)
>>> bool(np.degrees(np.arccos(min(1.0, fit.direction @ light))) < 0.05), round(fit.albedo, 2)
(True, 0.7)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.direction import Camera, SphereGeometry, visible_surface

__all__ = ["ShadingFit", "fit_shading"]

_MIN_COS_VIEW = 0.6
_INNER_COS_VIEW = 0.8
_MIN_COS_LIGHT = 0.1
_SECTORS = 8


@dataclass(frozen=True)
class ShadingFit:
    """A Lambertian fit of a sphere's shading.

    Attributes
    ----------
    direction : ndarray of shape (3,)
        The unit light direction.
    sigma_deg : float
        Its measured standard error (jackknife over eight sectors of the disc), degrees.
    albedo : float
        ``|b|``: the diffuse brightness under a light along the normal.
    ambient : float
        ``c``.
    pixels : int
        Lit pixels that carry the fit.
    rms : float
        RMS residual of those pixels.
    """

    direction: np.ndarray
    sigma_deg: float
    albedo: float
    ambient: float
    pixels: int
    rms: float


def _irls(normals, values, noise, rounds: int = 6):
    """Robust fit of ``values = c + b . normals`` on the lit pixels; returns (b, c, weights)."""
    design = np.concatenate([normals, np.ones((len(values), 1))], axis=1)
    weights = np.ones(len(values))
    coef = np.linalg.lstsq(design, values, rcond=None)[0]
    for _ in range(rounds):
        b = coef[:3]
        lit = normals @ b > _MIN_COS_LIGHT * np.linalg.norm(b)
        if lit.sum() < 20:
            return None
        residual = values - design @ coef
        scale = max(1.4826 * float(np.median(np.abs(residual[lit]))), noise, 1e-6)
        u = residual / (4.685 * scale)
        weights = np.where(lit & (np.abs(u) < 1), (1 - u * u) ** 2, 0.0)
        if weights.sum() < 20:
            return None
        sw = np.sqrt(weights)
        coef = np.linalg.lstsq(design * sw[:, None], values * sw, rcond=None)[0]
    return coef[:3], float(coef[3]), weights


def fit_shading(image, geometry: SphereGeometry, camera: Camera, shape, origin, *, exclude=None,
                noise: float = 0.005, saturation: float | None = None, surface=None) -> ShadingFit | None:
    """Fit the light direction to the shading over the visible sphere.

    Parameters
    ----------
    image : ndarray of shape (h, w)
        The frame or a crop of it, grey, linear.
    geometry : SphereGeometry
        The sphere in 3D (frame coordinates).
    camera : Camera
    shape : (H, W)
        The whole frame's size.
    origin : (row, col)
        Where ``image`` lies in the frame.
    exclude : ndarray of bool, shape (h, w), optional
        Pixels to leave out (the highlight and its surroundings).
    noise : float
        The image noise (the smallest robust scale).
    saturation : float, optional
        Values at or above this are left out.
    surface : (normals, views), optional
        :func:`calib.direction.visible_surface` at ``image``'s pixels, when the caller has it
        (the same for every frame of a sphere).

    Returns
    -------
    ShadingFit or None
        None when too few pixels are lit, or the shading is too faint to say anything
        (``|b|`` under 20 noise levels).
    """
    image = np.asarray(image, np.float64)
    if surface is None:
        rows, cols = np.mgrid[0 : image.shape[0], 0 : image.shape[1]]
        surface = visible_surface(geometry, rows + origin[0], cols + origin[1], camera, shape)
    normals, views = surface
    use = np.isfinite(normals[..., 0])
    use[use] &= np.sum(normals[use] * views[use], axis=-1) > _MIN_COS_VIEW
    if exclude is not None:
        use &= ~np.asarray(exclude, bool)
    if saturation is not None:
        use &= image < saturation
    if use.sum() < 60:
        return None
    n, values = normals[use], image[use]
    solved = _irls(n, values, noise)
    if solved is None:
        return None
    b, c, weights = solved
    albedo = float(np.linalg.norm(b))
    if albedo < 20 * noise:
        return None
    direction = b / albedo
    # jackknife over sectors of the disc around the sphere's image centre
    sector = ((np.arctan2(n[:, 1], n[:, 0]) + np.pi) / (2 * np.pi) * _SECTORS).astype(int) % _SECTORS
    partial = []
    for k in range(_SECTORS):
        keep = sector != k
        again = _irls(n[keep], values[keep], noise, rounds=3)
        if again is not None and np.linalg.norm(again[0]) > 0:
            partial.append(again[0] / np.linalg.norm(again[0]))
    if len(partial) < _SECTORS - 2:
        return None
    partial = np.array(partial)
    mean = partial.mean(axis=0)
    mean /= np.linalg.norm(mean)
    spread = np.arccos(np.clip(partial @ mean, -1.0, 1.0))
    k = len(partial)
    jackknife = (k - 1) / k * np.sum(spread**2)
    inner = np.sum(n * views[use], axis=-1) > _INNER_COS_VIEW
    rim = np.pi / 2 if inner.sum() < 60 else None
    if rim is None:
        again = _irls(n[inner], values[inner], noise, rounds=4)
        rim = np.pi / 2 if again is None else float(np.arccos(np.clip(again[0] @ direction / np.linalg.norm(again[0]), -1, 1)))
    sigma = float(np.degrees(np.sqrt(jackknife + rim**2)))
    lit = weights > 0
    rms = float(np.sqrt(np.average((values - n @ b - c) ** 2, weights=weights)))
    return ShadingFit(direction, sigma, albedo, c, int(lit.sum()), rms)
