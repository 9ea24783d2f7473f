"""From a highlight on a sphere to a light direction: orthographic and perspective cameras.

Lengths here are in *object-plane pixels*: the dome frame (origin at the image centre on the
object plane, x to the image right, y to the image top, z toward the camera) scaled so that one
unit is one pixel on the object plane. Pixel ``(row, col)`` has its centre at integer
coordinates, and the image centre ``((H - 1) / 2, (W - 1) / 2)`` is the principal point.

* Orthographic: the view vector is ``(0, 0, 1)`` everywhere; a sphere of image radius ``R``
  centred at pixel ``c`` has its centre at ``(x_c, y_c, R)``.
* Perspective: the pinhole is at ``(0, 0, f)`` with ``f`` the focal length in pixels, so the
  object plane maps to the image as in the orthographic case. The sphere's silhouette is the
  image of a circular cone; fitting the back-projected silhouette rays gives the cone's axis and
  half-angle, and the sphere is the one that rests on the object plane inside that cone.

For a highlight, the camera ray through the pixel meets the sphere at the reflection point
``P`` with normal ``n``; the light lies along ``L = 2 (n . v) n - v`` with ``v`` the unit vector
from ``P`` toward the camera.

Examples
--------
>>> import numpy as np
>>> shape = (101, 101)
>>> sphere = Sphere((50.0, 50.0), 20.0)
>>> geometry = sphere_geometry(sphere, Camera(), shape)
>>> light, point = highlight_direction(geometry, (50.0, 50.0 + 20 * np.sin(np.pi / 8)), Camera(), shape)
>>> np.round(light, 6).tolist()
[0.707107, 0.0, 0.707107]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.silhouette import Sphere


@dataclass(frozen=True)
class Camera:
    """The camera model: orthographic (``focal_px=None``) or a pinhole of focal ``focal_px``.

    Examples
    --------
    >>> Camera.from_lens(50.0, 36.0, 6000).focal_px
    8333.333333333334
    >>> Camera().orthographic
    True
    """

    focal_px: float | None = None

    def __post_init__(self):
        if self.focal_px is not None and not (np.isfinite(self.focal_px) and self.focal_px > 0):
            raise ValueError(f"focal_px must be a positive number or None, not {self.focal_px}")

    @classmethod
    def from_lens(cls, focal_mm: float, sensor_width_mm: float, image_width: int) -> "Camera":
        """Return the pinhole camera of a lens of ``focal_mm`` on a sensor ``sensor_width_mm`` wide."""
        if not (focal_mm > 0 and sensor_width_mm > 0 and image_width > 0):
            raise ValueError("focal_mm, sensor_width_mm and image_width must be positive")
        return cls(focal_mm / sensor_width_mm * image_width)

    @property
    def orthographic(self) -> bool:
        """Get whether the camera is orthographic."""
        return self.focal_px is None

    def origin(self) -> np.ndarray | None:
        """Get the pinhole position (None when orthographic)."""
        return None if self.focal_px is None else np.array([0.0, 0.0, float(self.focal_px)])

    def to_json(self) -> dict:
        """Return the model as a JSON-ready dict."""
        return {"model": "orthographic" if self.orthographic else "perspective", "focal_px": self.focal_px}


@dataclass(frozen=True)
class SphereGeometry:
    """A sphere in 3D, object-plane pixel units: ``center`` (3,), ``radius``."""

    center: np.ndarray
    radius: float


def to_plane(points_rc, shape) -> np.ndarray:
    """Return the object-plane ``(x, y)`` of ``(row, col)`` points in an image of ``shape``."""
    points = np.asarray(points_rc, np.float64)
    cr, cc = (shape[0] - 1) / 2.0, (shape[1] - 1) / 2.0
    return np.stack([points[..., 1] - cc, cr - points[..., 0]], axis=-1)


def to_pixels(points_xyz, camera: Camera, shape) -> np.ndarray:
    """Return the ``(row, col)`` image of 3D points (object-plane pixel units)."""
    points = np.asarray(points_xyz, np.float64)
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    if not camera.orthographic:
        scale = camera.focal_px / (camera.focal_px - z)
        x, y = x * scale, y * scale
    cr, cc = (shape[0] - 1) / 2.0, (shape[1] - 1) / 2.0
    return np.stack([cr - y, cc + x], axis=-1)


def fit_cone(points_rc, camera: Camera, shape):
    """Fit the circular cone of silhouette rays through ``(row, col)`` points.

    Returns
    -------
    axis : ndarray of shape (3,)
        Unit vector from the pinhole along the cone's axis (toward the object).
    half_angle : float
        Radians.
    rms : float
        RMS angular residual of the rays, radians.
    """
    plane = to_plane(points_rc, shape)
    rays = np.concatenate([plane, np.zeros((len(plane), 1))], axis=1) - camera.origin()
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    solution = np.linalg.lstsq(rays, np.ones(len(rays)), rcond=None)[0]
    norm = np.linalg.norm(solution)
    axis = solution / norm
    cos_half = min(1.0 / norm, 1.0)
    residual = np.arccos(np.clip(rays @ axis, -1, 1)) - np.arccos(cos_half)
    return axis, float(np.arccos(cos_half)), float(np.sqrt(np.mean(residual**2)))


def sphere_geometry(sphere: Sphere, camera: Camera, shape) -> SphereGeometry:
    """Place a sphere in 3D from its silhouette: resting on the object plane (z of centre = r).

    With a perspective camera the silhouette points (or, without them, the fitted outline) are
    fitted by the sphere's cone of tangent rays.
    """
    if camera.orthographic:
        x, y = to_plane(sphere.center, shape)
        return SphereGeometry(np.array([x, y, sphere.radius]), float(sphere.radius))
    points = sphere.edge_points
    if len(points) < 8:
        points = sphere.ellipse.points(90) if sphere.ellipse is not None else _circle(sphere)
    axis, half, _ = fit_cone(points, camera, shape)
    sin_half = np.sin(half)
    distance = camera.focal_px / (sin_half - axis[2])
    center = camera.origin() + distance * axis
    return SphereGeometry(center, float(distance * sin_half))


def _circle(sphere: Sphere, count: int = 90) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, count, endpoint=False)
    return np.stack([sphere.center[0] + sphere.radius * np.sin(t), sphere.center[1] + sphere.radius * np.cos(t)], axis=1)


def highlight_direction(geometry: SphereGeometry, position_rc, camera: Camera, shape):
    """Return the unit light direction and the reflection point for a highlight.

    Parameters
    ----------
    geometry : SphereGeometry
    position_rc : (row, col)
        The highlight in image pixels.
    camera : Camera
    shape : (H, W)
        The image size.

    Returns
    -------
    direction : ndarray of shape (3,) or None
        None when the pixel's ray misses the sphere.
    point : ndarray of shape (3,) or None
        The reflection point, object-plane pixel units.
    """
    x, y = to_plane(position_rc, shape)
    center, radius = geometry.center, geometry.radius
    if camera.orthographic:
        start = np.array([x, y, center[2] + 2 * radius])
        ray = np.array([0.0, 0.0, -1.0])
    else:
        start = camera.origin()
        ray = np.array([x, y, 0.0]) - start
        ray /= np.linalg.norm(ray)
    oc = start - center
    b = float(ray @ oc)
    disc = b * b - (float(oc @ oc) - radius * radius)
    if disc < 0:
        return None, None
    point = start + (-b - np.sqrt(disc)) * ray
    normal = (point - center) / radius
    view = -ray
    light = 2.0 * float(normal @ view) * normal - view
    return light / np.linalg.norm(light), point


def upward_mask(geometry: SphereGeometry, shape_crop, origin, camera: Camera, shape, *, min_elevation_deg: float = 0.0):
    """Which pixels of a crop mirror directions above the object plane (a light can be there).

    Parameters
    ----------
    geometry : SphereGeometry
    shape_crop : (h, w)
        The crop's size; ``origin`` is its ``(row, col)`` in the image of size ``shape``.
    min_elevation_deg : float
        The mirrored direction must rise at least this much above the plane.

    Returns
    -------
    ndarray of bool, shape (h, w)
        False off the sphere and where the mirror sees the table.
    """
    rows, cols = np.mgrid[0 : shape_crop[0], 0 : shape_crop[1]]
    plane = to_plane(np.stack([rows + origin[0], cols + origin[1]], axis=-1).astype(np.float64), shape)
    center, radius = geometry.center, geometry.radius
    if camera.orthographic:
        start = np.concatenate([plane, np.full(plane.shape[:-1] + (1,), center[2] + 2 * radius)], axis=-1)
        ray = np.broadcast_to([0.0, 0.0, -1.0], start.shape)
    else:
        start = np.broadcast_to(camera.origin(), plane.shape[:-1] + (3,))
        ray = np.concatenate([plane, np.zeros(plane.shape[:-1] + (1,))], axis=-1) - camera.origin()
        ray = ray / np.linalg.norm(ray, axis=-1, keepdims=True)
    oc = start - center
    b = np.sum(ray * oc, axis=-1)
    disc = b * b - (np.sum(oc * oc, axis=-1) - radius * radius)
    hit = disc >= 0
    point = start + (-b - np.sqrt(np.clip(disc, 0, None)))[..., None] * ray
    normal = (point - center) / radius
    light = 2.0 * np.sum(normal * -ray, axis=-1)[..., None] * normal + ray
    return hit & (light[..., 2] > np.sin(np.radians(min_elevation_deg)))


def visible_surface(geometry: SphereGeometry, rows, cols, camera: Camera, shape):
    """The sphere's surface seen at pixels: unit normals and unit view vectors (toward the camera).

    Parameters
    ----------
    geometry : SphereGeometry
    rows, cols : array_like
        Image pixel coordinates (any shape, broadcast together).
    camera : Camera
    shape : (H, W)
        The image size.

    Returns
    -------
    normals, views : ndarray of shape (..., 3)
        NaN where the pixel's ray misses the sphere.

    Examples
    --------
    >>> g = sphere_geometry(Sphere((50.0, 50.0), 20.0), Camera(), (101, 101))
    >>> normals, views = visible_surface(g, [50.0, 30.0], [50.0, 50.0], Camera(), (101, 101))
    >>> normals.round(6).tolist(), views[0].tolist()
    ([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]], [0.0, 0.0, 1.0])
    """
    rows, cols = np.broadcast_arrays(np.asarray(rows, np.float64), np.asarray(cols, np.float64))
    plane = to_plane(np.stack([rows, cols], axis=-1), shape)
    center, radius = geometry.center, geometry.radius
    flat = np.concatenate([plane, np.zeros(plane.shape[:-1] + (1,))], axis=-1)
    if camera.orthographic:
        start = flat + [0.0, 0.0, center[2] + 2 * radius]
        ray = np.broadcast_to([0.0, 0.0, -1.0], start.shape)
    else:
        start = np.broadcast_to(camera.origin(), flat.shape)
        ray = flat - camera.origin()
        ray = ray / np.linalg.norm(ray, axis=-1, keepdims=True)
    oc = start - center
    b = np.sum(ray * oc, axis=-1)
    disc = b * b - (np.sum(oc * oc, axis=-1) - radius * radius)
    root = np.where(disc >= 0, np.sqrt(np.clip(disc, 0, None)), np.nan)
    point = start + (-b - root)[..., None] * ray
    return (point - center) / radius, -np.asarray(ray) + 0 * point
