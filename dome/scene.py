"""The one synthetic scene renderer: a relief, reflective spheres and a white patch under a light.

Every part of rtiflow that needs images with a known answer renders them here: the simulated
camera of the dome, the calibration tests (chrome and black glossy spheres under known lights)
and the encoder tests (a relief with colour variation). It is pure numpy.

Geometry
--------
Lengths are in mm in the dome frame: the origin is the image centre on the object plane, x to
the image right, y to the image top, z toward the camera. Pixel ``(row, col)`` has its centre at
integer coordinates; the image centre is ``((height - 1) / 2, (width - 1) / 2)``. A pixel maps
to the object plane point ``x = (col - cc) * pixel_size_mm``, ``y = (cr - row) * pixel_size_mm``.

* :class:`Orthographic` looks straight down ``-z`` (view vector ``(0, 0, 1)`` everywhere).
* :class:`Perspective` is a pinhole above the image centre at height
  ``focal_px * pixel_size_mm`` with ``focal_px = focal_mm / sensor_width_mm * width``, so the
  object plane maps to pixels exactly as with the orthographic camera; only what stands above the
  plane (spheres) is seen in perspective: a sphere's silhouette is then an ellipse.
* A sphere (:class:`SphereSpec`) rests on the plane: its centre is at
  ``(x, y, radius_mm)`` where ``(x, y)`` is the plane point under ``center`` and
  ``radius_mm = radius * pixel_size_mm``.

Lights
------
``kind="directional"``: ``light`` is a direction (normalised here), brightness ``intensity``.
``kind="point"``: ``light`` is a position in mm; irradiance falls off as
``(dome_radius_mm / distance) ** 2``, so a light at the dome radius matches a directional light.
Each light is a small disc of angular radius ``light_size_deg`` (seen from the dome radius), so a
chrome highlight is a few pixels wide and sits where the mirror reflection of the light's centre
is seen by the camera ray (see :func:`highlight_truth`).

Materials
---------
Plane and relief: Lambertian with albedo (relief colours vary; white patch albedo 0.9), optional
mild Blinn-Phong specular on the relief; no cast shadows on the plane. Chrome: a mirror
(reflectance 0.8) of a dark dome, of the table below the horizon (lit, except where the sphere
shadows it: under its own overhang, so the rim is dark) and of the light disc (peak
``chrome_highlight * intensity``, so it clips at 1 when larger). Black glossy: dark diffuse
(albedo 0.03) plus a Fresnel reflection (capped at 0.25, a slightly rough coating) of the same
environment and a slightly blurred light disc
(peak ``black_highlight * intensity``). Sphere pixels are supersampled with anti-aliased edges.

Output is float32 ``(H, W, 3)`` linear radiance, about 0..1 (highlights may exceed 1).

Examples
--------
>>> import numpy as np
>>> scene = default_scene(320, 240)
>>> [s.material for s in scene.spheres]
['chrome', 'black']
>>> image = render(scene, (0.3, 0.4, 0.866))
>>> image.shape, image.dtype
((240, 320, 3), dtype('float32'))
>>> truth = highlight_truth(scene, (0.3, 0.4, 0.866))
>>> row, col = np.round(truth[0].position).astype(int)
>>> bool(image[row - 1 : row + 2, col - 1 : col + 2].max() > 0.5)  # the chrome highlight
True
>>> near = render(scene, (60.0, 80.0, 200.0), kind="point", camera=Perspective(35.0, 36.0))
>>> noisy = add_noise(near, 0.01, seed=1)
>>> jpeg_roundtrip(noisy, quality=90).shape
(240, 320, 3)
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

__all__ = [
    "SphereSpec",
    "Scene",
    "Orthographic",
    "Perspective",
    "Ellipse",
    "HighlightTruth",
    "default_scene",
    "render",
    "highlight_truth",
    "sphere_outline",
    "sphere_center_mm",
    "pixel_to_plane",
    "project",
    "hemisphere_directions",
    "add_noise",
    "quantize",
    "jpeg_roundtrip",
]

MATERIALS = ("chrome", "black")
_CHROME_REFLECTANCE = 0.8
_BLACK_ALBEDO = 0.03
_DOME_RADIANCE = 0.02
_BAND_ROWS = 256
_CACHE_PIXELS = 4_000_000


@dataclass(frozen=True)
class SphereSpec:
    """A reflective sphere resting on the object plane.

    Attributes
    ----------
    center : tuple of float
        ``(row, col)`` in image pixels of the plane point under the sphere's centre (with the
        orthographic camera, the centre of its circular silhouette).
    radius : float
        Radius in object-plane pixels (the silhouette radius with the orthographic camera).
    material : {"chrome", "black"}
        Mirror chrome or black glossy.
    """

    center: tuple[float, float]
    radius: float
    material: str = "chrome"

    def __post_init__(self):
        if self.material not in MATERIALS:
            raise ValueError(f"material must be one of {MATERIALS}, not {self.material!r}")
        if not self.radius > 0:
            raise ValueError(f"radius must be positive, not {self.radius}")


@dataclass(frozen=True)
class Scene:
    """Everything on the object plane. Boxes are ``(row0, col0, row1, col1)`` in pixels.

    Attributes
    ----------
    width, height : int
        Image size in pixels.
    spheres : tuple of SphereSpec
    pixel_size_mm : float
        Size of one pixel on the object plane.
    dome_radius_mm : float
        Distance at which a point light matches a directional light's brightness.
    relief : tuple of int or None
        Box holding the relief (height field with colour variation), or None for a flat plane.
    relief_height_mm : float
        Amplitude of the relief's bumps.
    white_patch : tuple of int or None
        Box of the flat white reference patch (albedo 0.9).
    background_albedo : float
        Albedo of the plane outside the relief and patch.
    light_size_deg : float
        Angular radius of a light seen from the dome radius.
    chrome_highlight, black_highlight : float
        Peak radiance of the light's reflection on chrome and black spheres (× intensity).
    specular : float
        Strength of the relief's mild specular lobe (0: purely Lambertian).
    supersample : int
        Samples per pixel side on the spheres.
    seed : int
        Seed of the relief and its colours.
    """

    width: int
    height: int
    spheres: tuple[SphereSpec, ...] = ()
    pixel_size_mm: float = 0.15
    dome_radius_mm: float = 250.0
    relief: tuple[int, int, int, int] | None = None
    relief_height_mm: float = 1.5
    white_patch: tuple[int, int, int, int] | None = None
    background_albedo: float = 0.25
    light_size_deg: float = 3.0
    chrome_highlight: float = 1.0
    black_highlight: float = 0.8
    specular: float = 0.0
    supersample: int = 3
    seed: int = 0

    def __post_init__(self):
        if int(self.width) < 8 or int(self.height) < 8:
            raise ValueError(f"width and height must be at least 8, not {self.width}x{self.height}")
        if not self.pixel_size_mm > 0:
            raise ValueError(f"pixel_size_mm must be positive, not {self.pixel_size_mm}")
        object.__setattr__(self, "spheres", tuple(self.spheres))

    @property
    def image_center(self) -> tuple[float, float]:
        """Get the image centre ``(row, col)`` in pixel coordinates."""
        return ((self.height - 1) / 2.0, (self.width - 1) / 2.0)


@dataclass(frozen=True)
class Orthographic:
    """A camera at infinity looking down ``-z``."""

    def origin_mm(self, scene: Scene) -> None:
        """Get the camera centre (None: at infinity)."""
        return None


@dataclass(frozen=True)
class Perspective:
    """A pinhole above the image centre.

    Parameters
    ----------
    focal_mm, sensor_width_mm : float
        Focal length and sensor width; ``focal_px = focal_mm / sensor_width_mm * width``.
    """

    focal_mm: float = 50.0
    sensor_width_mm: float = 36.0

    def __post_init__(self):
        if not (self.focal_mm > 0 and self.sensor_width_mm > 0):
            raise ValueError("focal_mm and sensor_width_mm must be positive")

    def focal_px(self, scene: Scene) -> float:
        """Get the focal length in pixels."""
        return self.focal_mm / self.sensor_width_mm * scene.width

    def origin_mm(self, scene: Scene) -> np.ndarray:
        """Get the camera centre in mm: ``(0, 0, focal_px * pixel_size_mm)``."""
        return np.array([0.0, 0.0, self.focal_px(scene) * scene.pixel_size_mm])


@dataclass(frozen=True)
class Ellipse:
    """An image ellipse: centre ``(row, col)``, semi-axes ``a >= b`` in pixels, and the angle
    (radians) of the major axis from the +col axis toward +row."""

    center: tuple[float, float]
    axes: tuple[float, float]
    angle: float


@dataclass(frozen=True)
class HighlightTruth:
    """Where a sphere mirrors a light's centre.

    Attributes
    ----------
    position : ndarray of shape (2,)
        ``(row, col)`` of the highlight in pixels.
    point_mm : ndarray of shape (3,)
        The reflection point on the sphere.
    direction : ndarray of shape (3,)
        Unit vector from the reflection point toward the light.
    """

    position: np.ndarray
    point_mm: np.ndarray
    direction: np.ndarray


def default_scene(width: int, height: int, *, spheres: int = 2, seed: int = 0, **options) -> Scene:
    """Return the standard scene: spheres left and right, a relief in the middle, a white patch.

    Parameters
    ----------
    width, height : int
        Image size in pixels.
    spheres : int
        0, 1 (a chrome sphere on the left) or 2 (plus a black glossy sphere on the right).
    seed : int
        Seed of the relief.
    **options
        Any other :class:`Scene` field (``pixel_size_mm``, ``light_size_deg``...).

    Examples
    --------
    >>> scene = default_scene(320, 240, spheres=1)
    >>> scene.spheres[0]
    SphereSpec(center=(96.0, 48.0), radius=24.0, material='chrome')
    """
    if spheres not in (0, 1, 2):
        raise ValueError(f"spheres must be 0, 1 or 2, not {spheres}")
    w, h = int(width), int(height)
    radius = round(0.1 * min(w, h), 1)
    specs = [
        SphereSpec((round(0.4 * h, 1), round(0.15 * w, 1)), radius, "chrome"),
        SphereSpec((round(0.6 * h, 1), round(0.85 * w, 1)), radius, "black"),
    ][:spheres]
    relief = (int(0.12 * h), int(0.3 * w), int(0.88 * h), int(0.7 * w))
    patch = (int(0.8 * h), int(0.04 * w), int(0.94 * h), int(0.2 * w))
    return Scene(w, h, tuple(specs), relief=relief, white_patch=patch, seed=seed, **options)


# --------------------------------------------------------------------------- geometry helpers


def pixel_to_plane(scene: Scene, rows, cols) -> tuple[np.ndarray, np.ndarray]:
    """Return the object-plane ``(x, y)`` in mm of pixel coordinates ``(rows, cols)``."""
    cr, cc = scene.image_center
    p = scene.pixel_size_mm
    return (np.asarray(cols, float) - cc) * p, (cr - np.asarray(rows, float)) * p


def project(scene: Scene, points_mm, camera=Orthographic()) -> np.ndarray:
    """Return the ``(row, col)`` pixel coordinates of 3D points, shape (..., 2).

    Examples
    --------
    >>> scene = Scene(101, 51)
    >>> project(scene, [0.0, 0.0, 0.0]).tolist()
    [25.0, 50.0]
    """
    points = np.asarray(points_mm, float)
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    origin = camera.origin_mm(scene)
    if origin is not None:
        scale = origin[2] / (origin[2] - z)
        x, y = x * scale, y * scale
    cr, cc = scene.image_center
    p = scene.pixel_size_mm
    return np.stack([cr - y / p, cc + x / p], axis=-1)


def sphere_center_mm(scene: Scene, sphere: SphereSpec) -> np.ndarray:
    """Return the 3D centre in mm of a sphere resting on the plane."""
    x, y = pixel_to_plane(scene, sphere.center[0], sphere.center[1])
    return np.array([float(x), float(y), sphere.radius * scene.pixel_size_mm])


def _silhouette_points(scene: Scene, sphere: SphereSpec, camera, count: int = 64) -> np.ndarray:
    """Pixel ``(row, col)`` points on the sphere's outline, shape (count, 2)."""
    center = sphere_center_mm(scene, sphere)
    radius = sphere.radius * scene.pixel_size_mm
    t = np.linspace(0.0, 2 * np.pi, count, endpoint=False)
    origin = camera.origin_mm(scene)
    if origin is None:
        axis, rim_radius, rim_center = np.array([0.0, 0.0, 1.0]), radius, center
    else:
        to_camera = origin - center
        dist = np.linalg.norm(to_camera)
        axis = to_camera / dist
        rim_center = center + axis * radius**2 / dist
        rim_radius = radius * np.sqrt(1.0 - (radius / dist) ** 2)
    u = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    rim = rim_center + rim_radius * (np.cos(t)[:, None] * u + np.sin(t)[:, None] * v)
    return project(scene, rim, camera)


def sphere_outline(scene: Scene, sphere: SphereSpec, camera=Orthographic()) -> Ellipse:
    """Return the exact image outline of a sphere (a circle when orthographic).

    Examples
    --------
    >>> scene = default_scene(320, 240, spheres=1)
    >>> sphere_outline(scene, scene.spheres[0]).axes
    (24.0, 24.0)
    >>> outline = sphere_outline(scene, scene.spheres[0], Perspective(20.0, 36.0))
    >>> bool(outline.axes[0] > outline.axes[1] > 24.0)
    True
    """
    points = _silhouette_points(scene, sphere, camera, 72)
    if camera.origin_mm(scene) is None:
        return Ellipse(tuple(float(c) for c in sphere.center), (float(sphere.radius),) * 2, 0.0)
    r, c = points[:, 0], points[:, 1]
    design = np.stack([c * c, c * r, r * r, c, r, np.ones_like(c)], axis=1)
    conic = np.linalg.svd(design)[2][-1]
    return _conic_to_ellipse(conic)


def _conic_to_ellipse(conic) -> Ellipse:
    a, b, c, d, e, f = conic
    matrix = np.array([[a, b / 2], [b / 2, c]])
    center_xy = np.linalg.solve(matrix, [-d / 2, -e / 2])
    value = f + 0.5 * (d * center_xy[0] + e * center_xy[1])
    evals, evecs = np.linalg.eigh(matrix / -value)
    axes = 1.0 / np.sqrt(evals)  # ascending evals -> descending axes
    major = evecs[:, 0]
    angle = float(np.arctan2(major[1], major[0]))
    angle = (angle + np.pi / 2) % np.pi - np.pi / 2
    return Ellipse((float(center_xy[1]), float(center_xy[0])), (float(axes[0]), float(axes[1])), angle)


def hemisphere_directions(count: int, *, min_elevation_deg: float = 20.0) -> np.ndarray:
    """Return ``count`` unit directions spread evenly over the hemisphere above an elevation.

    A golden-angle spiral, uniform in solid angle, from the zenith down to ``min_elevation_deg``.

    Examples
    --------
    >>> lights = hemisphere_directions(30, min_elevation_deg=25.0)
    >>> lights.shape, bool(np.allclose(np.linalg.norm(lights, axis=1), 1.0))
    ((30, 3), True)
    >>> bool(np.degrees(np.arcsin(lights[:, 2].min())) >= 25.0 - 1e-9)
    True
    """
    if count < 1:
        raise ValueError(f"count must be at least 1, not {count}")
    zmin = np.sin(np.radians(min_elevation_deg))
    i = np.arange(count) + 0.5
    z = 1.0 - i / count * (1.0 - zmin)
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    s = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)


# --------------------------------------------------------------------------- the plane


@functools.lru_cache(maxsize=4)
def _relief_model(scene: Scene):
    """Random but seeded bumps, ripple and colour parameters of the relief."""
    rng = np.random.default_rng(scene.seed)
    r0, c0, r1, c1 = scene.relief
    size = max(1.0, min(r1 - r0, c1 - c0))
    n = 12
    bumps = np.stack(
        [
            rng.uniform(r0 + 0.15 * size, r1 - 0.15 * size, n),
            rng.uniform(c0 + 0.15 * size, c1 - 0.15 * size, n),
            rng.uniform(0.06, 0.16, n) * size,
            rng.choice([-0.6, 1.0], n) * rng.uniform(0.4, 1.0, n) * scene.relief_height_mm,
        ],
        axis=1,
    )
    paints = np.stack(
        [
            rng.uniform(r0, r1, 6),
            rng.uniform(c0, c1, 6),
            rng.uniform(0.05, 0.14, 6) * size,
        ],
        axis=1,
    )
    colours = rng.uniform(0.15, 0.9, (6, 3))
    phases = rng.uniform(0, 2 * np.pi, 3)
    return bumps, paints, colours, phases, size


def _plane_band(scene: Scene, rows: np.ndarray, cols: np.ndarray):
    """Normals (mm-frame) and albedo for a band of pixels (2D grids of rows and cols)."""
    shape = rows.shape
    normal = np.zeros(shape + (3,), np.float32)
    normal[..., 2] = 1.0
    albedo = np.full(shape + (3,), scene.background_albedo, np.float32)
    relief_mask = np.zeros(shape, bool)
    if scene.relief is not None:
        r0, c0, r1, c1 = scene.relief
        inside = (rows >= r0) & (rows < r1) & (cols >= c0) & (cols < c1)
        if inside.any():
            relief_mask = inside
            rr, cc = rows[inside].astype(np.float64), cols[inside].astype(np.float64)
            bumps, paints, colours, phases, size = _relief_model(scene)
            gr = np.zeros_like(rr)
            gc = np.zeros_like(rr)
            for br, bc, bs, amp in bumps:
                dr, dc = rr - br, cc - bc
                g = amp * np.exp(-(dr * dr + dc * dc) / (2 * bs * bs))
                gr -= g * dr / (bs * bs)
                gc -= g * dc / (bs * bs)
            # an engraved ripple under a smooth envelope centred in the box
            mr, mc = (r0 + r1) / 2, (c0 + c1) / 2
            dr, dc = (rr - mr) / (0.35 * size), (cc - mc) / (0.35 * size)
            env = np.exp(-(dr * dr + dc * dc))
            k = 2 * np.pi / max(6.0, size / 12)
            amp = 0.1 * scene.relief_height_mm
            wave = np.sin(k * (cc - mc) + 0.5 * np.sin(k * 0.3 * (rr - mr)))
            dwave = np.cos(k * (cc - mc) + 0.5 * np.sin(k * 0.3 * (rr - mr)))
            denv_r = -2 * dr / (0.35 * size) * env
            denv_c = -2 * dc / (0.35 * size) * env
            gr += amp * (denv_r * wave + env * dwave * 0.5 * k * 0.3 * np.cos(k * 0.3 * (rr - mr)))
            gc += amp * (denv_c * wave + env * dwave * k)
            p = scene.pixel_size_mm
            # height is in mm, derivatives per pixel: dh/dx = gc / p, dh/dy = -gr / p
            n = np.stack([-gc / p, gr / p, np.ones_like(gr)], axis=-1)
            n /= np.linalg.norm(n, axis=-1, keepdims=True)
            normal[inside] = n
            u, v = (rr - r0) / size, (cc - c0) / size
            col = np.stack(
                [
                    0.55 + 0.25 * np.sin(2 * np.pi * (1.3 * u + 0.4 * v) + phases[0]),
                    0.50 + 0.25 * np.sin(2 * np.pi * (0.5 * u - 1.1 * v) + phases[1]),
                    0.45 + 0.25 * np.sin(2 * np.pi * (0.9 * u + 0.9 * v) + phases[2]),
                ],
                axis=-1,
            )
            for (pr, pc, ps), colour in zip(paints, colours):
                blob = (rr - pr) ** 2 + (cc - pc) ** 2 < ps * ps
                col[blob] = colour
            albedo[inside] = col
    if scene.white_patch is not None:
        r0, c0, r1, c1 = scene.white_patch
        patch = (rows >= r0) & (rows < r1) & (cols >= c0) & (cols < c1)
        albedo[patch] = 0.9
        normal[patch] = (0.0, 0.0, 1.0)
        relief_mask &= ~patch
    return normal, albedo, relief_mask


@functools.lru_cache(maxsize=2)
def _plane_cached(scene: Scene):
    rows, cols = np.mgrid[0 : scene.height, 0 : scene.width]
    return _plane_band(scene, rows, cols)


def _light_at(points, light, kind, scene):
    """Unit light directions, falloff and angular radius at points (..., 3) in mm."""
    size = np.radians(scene.light_size_deg)
    if kind == "directional":
        ones = np.ones(points.shape[:-1], np.float64)
        return np.broadcast_to(light, points.shape), ones, size * ones
    to_light = light - points
    dist = np.linalg.norm(to_light, axis=-1)
    radius_mm = scene.dome_radius_mm * np.tan(size)
    return to_light / dist[..., None], (scene.dome_radius_mm / dist) ** 2, np.arctan(radius_mm / dist)


def _check_light(light, kind):
    if kind not in ("directional", "point"):
        raise ValueError(f"kind must be 'directional' or 'point', not {kind!r}")
    light = np.asarray(light, np.float64).reshape(-1)
    if light.shape != (3,) or not np.all(np.isfinite(light)) or np.linalg.norm(light) == 0:
        raise ValueError(f"light must be a finite non-zero 3-vector, not {light.tolist()}")
    if kind == "directional":
        light = light / np.linalg.norm(light)
    return light


# --------------------------------------------------------------------------- spheres


def _disc(theta, radius):
    """A light disc of angular radius ``radius`` with a soft edge, 1 at its centre."""
    return 0.5 * (1.0 - np.tanh((theta - radius) / (0.3 * radius)))


def _sphere_radiance(scene, sphere, points, normals, view, light, kind, intensity):
    """Radiance (...,) of sphere points with normals and unit view vectors (toward the camera)."""
    ndotv = np.clip(np.sum(normals * view, axis=-1), 0.0, 1.0)
    refl = 2.0 * ndotv[..., None] * normals - view
    ldir, falloff, size = _light_at(points, light, kind, scene)
    theta = np.arccos(np.clip(np.sum(refl * ldir, axis=-1), -1.0, 1.0))
    # what the mirror sees besides the light: the dark dome above the horizon, below it the
    # table, dark where the sphere itself shadows it (under its overhang) or beyond the dome
    env = intensity * _table_seen(scene, sphere, points, refl, light, kind)
    if sphere.material == "chrome":
        spot = scene.chrome_highlight * _disc(theta, size)
        return _CHROME_REFLECTANCE * env + intensity * spot
    gloss = np.sqrt(size * size + np.radians(1.0) ** 2)
    fresnel = np.minimum(0.04 + 0.96 * (1.0 - ndotv) ** 5, 0.25)  # a slightly rough coating
    diffuse = _BLACK_ALBEDO * np.clip(np.sum(normals * ldir, axis=-1), 0.0, None) * falloff
    spot = scene.black_highlight * _disc(theta, gloss)
    return intensity * (diffuse + spot) + fresnel * env


def _table_seen(scene, sphere, points, refl, light, kind):
    """Radiance (per unit intensity) of what the mirror reflection rays from ``points`` meet."""
    center = sphere_center_mm(scene, sphere)
    radius = sphere.radius * scene.pixel_size_mm
    down = refl[..., 2] < -1e-6
    t = np.where(down, -points[..., 2] / np.where(down, refl[..., 2], -1.0), 0.0)
    table = points + t[..., None] * refl
    within = down & (np.hypot(table[..., 0], table[..., 1]) < scene.dome_radius_mm)
    ldir, falloff, _ = _light_at(table, light, kind, scene)
    oc = table - center
    b = np.sum(oc * ldir, axis=-1)
    shadow = (b < 0) & (np.sum(oc * oc, axis=-1) - b * b < radius * radius)
    lit = scene.background_albedo * np.clip(ldir[..., 2], 0.0, None) * falloff * ~shadow
    horizon = np.clip(0.5 - refl[..., 2] / 0.1, 0.0, 1.0)
    return _DOME_RADIANCE * (1 - horizon) + np.where(within, lit, _DOME_RADIANCE) * horizon


def _sphere_box(scene, sphere, camera):
    pts = _silhouette_points(scene, sphere, camera, 64)
    r0, c0 = np.floor(pts.min(axis=0)) - 2
    r1, c1 = np.ceil(pts.max(axis=0)) + 3
    return (max(0, int(r0)), max(0, int(c0)), min(scene.height, int(r1)), min(scene.width, int(c1)))


def _render_sphere(scene, sphere, camera, light, kind, intensity, out):
    """Composite one sphere into ``out`` (H, W, 3), supersampled, with anti-aliased edges."""
    r0, c0, r1, c1 = _sphere_box(scene, sphere, camera)
    if r0 >= r1 or c0 >= c1:
        return
    s = max(1, int(scene.supersample))
    offsets = (np.arange(s) + 0.5) / s - 0.5
    rows = (np.arange(r0, r1)[:, None] + offsets[None, :]).reshape(-1)
    cols = (np.arange(c0, c1)[:, None] + offsets[None, :]).reshape(-1)
    rr, cc = np.meshgrid(rows, cols, indexing="ij")
    x, y = pixel_to_plane(scene, rr, cc)
    plane = np.stack([x, y, np.zeros_like(x)], axis=-1)
    center = sphere_center_mm(scene, sphere)
    radius = sphere.radius * scene.pixel_size_mm
    origin = camera.origin_mm(scene)
    if origin is None:
        direction = np.broadcast_to([0.0, 0.0, -1.0], plane.shape)
        start = plane + [0.0, 0.0, center[2] + 2 * radius]
        mm_per_subpixel = np.full(x.shape, scene.pixel_size_mm / s)
    else:
        direction = plane - origin
        direction = direction / np.linalg.norm(direction, axis=-1, keepdims=True)
        start = np.broadcast_to(origin, plane.shape)
        depth = np.linalg.norm(center - origin)
        mm_per_subpixel = np.full(x.shape, depth / (camera.focal_px(scene) * s))
    oc = start - center
    b = np.sum(oc * direction, axis=-1)
    closest2 = np.sum(oc * oc, axis=-1) - b * b
    miss = (np.sqrt(np.clip(closest2, 0.0, None)) - radius) / mm_per_subpixel
    cover = np.clip(0.5 - miss, 0.0, 1.0)
    disc = np.clip(radius * radius - closest2, 0.0, None)
    t = -b - np.sqrt(disc)
    hit = start + t[..., None] * direction
    normal = hit - center
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    radiance = _sphere_radiance(scene, sphere, hit, normal, -direction, light, kind, intensity)
    h, w = r1 - r0, c1 - c0
    cover = cover.reshape(h, s, w, s)
    weighted = (radiance * cover.reshape(radiance.shape)).reshape(h, s, w, s)
    coverage = cover.mean(axis=(1, 3))
    value = weighted.mean(axis=(1, 3))
    window = out[r0:r1, c0:c1]
    window *= (1.0 - coverage)[..., None]
    window += value[..., None].astype(np.float32)


def render(scene: Scene, light, *, kind: str = "directional", camera=Orthographic(), intensity: float = 1.0):
    """Render the scene under one light.

    Parameters
    ----------
    scene : Scene
    light : array_like of shape (3,)
        A direction (``kind="directional"``) or a position in mm (``kind="point"``), dome frame.
    kind : {"directional", "point"}
    camera : Orthographic or Perspective
    intensity : float
        Scale of the light's brightness.

    Returns
    -------
    ndarray of shape (H, W, 3), float32
        Linear radiance, about 0..1; the highlights reach ``chrome_highlight * intensity``.

    Examples
    --------
    >>> scene = default_scene(64, 48, spheres=0)
    >>> flat = render(scene, (0, 0, 1))
    >>> row, col = scene.white_patch[0] + 1, scene.white_patch[1] + 1
    >>> round(float(flat[row, col, 0]), 3)
    0.9
    """
    light = _check_light(light, kind)
    if not np.isfinite(intensity) or intensity < 0:
        raise ValueError(f"intensity must be a finite number >= 0, not {intensity}")
    out = np.empty((scene.height, scene.width, 3), np.float32)
    cached = scene.width * scene.height <= _CACHE_PIXELS
    for r0 in range(0, scene.height, scene.height if cached else _BAND_ROWS):
        r1 = min(scene.height, r0 + (scene.height if cached else _BAND_ROWS))
        rows, cols = np.mgrid[r0:r1, 0 : scene.width]
        if cached:
            normal, albedo, relief = _plane_cached(scene)
        else:
            normal, albedo, relief = _plane_band(scene, rows, cols)
        x, y = pixel_to_plane(scene, rows, cols)
        points = np.stack([x, y, np.zeros_like(x)], axis=-1)
        ldir, falloff, _ = _light_at(points, light, kind, scene)
        shade = np.clip(np.sum(normal * ldir, axis=-1), 0.0, None) * falloff
        band = albedo * (intensity * shade)[..., None]
        if scene.specular > 0 and relief.any():
            origin = camera.origin_mm(scene)
            view = np.array([0.0, 0.0, 1.0]) if origin is None else origin - points[relief]
            view = view / np.linalg.norm(view, axis=-1, keepdims=True)
            half = ldir[relief] + view
            half /= np.linalg.norm(half, axis=-1, keepdims=True)
            lobe = np.clip(np.sum(normal[relief] * half, axis=-1), 0.0, None) ** 40
            band[relief] += (scene.specular * intensity * lobe * falloff[relief])[:, None]
        out[r0:r1] = band
    origin = camera.origin_mm(scene)
    order = sorted(
        scene.spheres,
        key=lambda s: -np.linalg.norm(sphere_center_mm(scene, s) - (origin if origin is not None else [0, 0, 1e9])),
    )
    for sphere in order:
        _render_sphere(scene, sphere, camera, light, kind, intensity, out)
    return out


def highlight_truth(scene: Scene, light, *, kind: str = "directional", camera=Orthographic()):
    """Return where each sphere mirrors the centre of the light, one :class:`HighlightTruth` each.

    The reflection point is where the sphere normal bisects the directions toward the camera and
    toward the light (solved by fixed-point iteration for near lights and perspective cameras).

    Examples
    --------
    >>> scene = default_scene(320, 240, spheres=1)
    >>> truth = highlight_truth(scene, (0, 0, 1))[0]
    >>> truth.position.round(6).tolist(), truth.direction.tolist()
    ([96.0, 48.0], [0.0, 0.0, 1.0])
    """
    light = _check_light(light, kind)
    origin = camera.origin_mm(scene)
    result = []
    for sphere in scene.spheres:
        center = sphere_center_mm(scene, sphere)
        radius = sphere.radius * scene.pixel_size_mm
        point = center + [0.0, 0.0, radius]
        for _ in range(100):
            view = np.array([0.0, 0.0, 1.0]) if origin is None else origin - point
            view = view / np.linalg.norm(view)
            to_light = light if kind == "directional" else (light - point) / np.linalg.norm(light - point)
            normal = view + to_light
            normal /= np.linalg.norm(normal)
            new = center + radius * normal
            done = np.linalg.norm(new - point) < 1e-12 * max(1.0, radius)
            point = new
            if done:
                break
        to_light = light if kind == "directional" else (light - point) / np.linalg.norm(light - point)
        result.append(HighlightTruth(project(scene, point, camera), point, np.asarray(to_light, float)))
    return tuple(result)


# --------------------------------------------------------------------------- sensor helpers


def add_noise(image, sigma: float, *, seed: int = 0, shot: float = 0.0) -> np.ndarray:
    """Return ``image`` plus Gaussian read noise ``sigma`` and shot noise of variance ``shot*I``.

    Examples
    --------
    >>> noisy = add_noise(np.full((100, 100), 0.5, np.float32), 0.01, seed=3)
    >>> round(float(noisy.std()), 2)
    0.01
    """
    if sigma < 0 or shot < 0:
        raise ValueError("sigma and shot must be >= 0")
    image = np.asarray(image, np.float32)
    rng = np.random.default_rng(seed)
    std = np.sqrt(sigma * sigma + shot * np.clip(image, 0.0, None))
    return (image + rng.standard_normal(image.shape).astype(np.float32) * std).astype(np.float32)


def quantize(image, *, bits: int = 8) -> np.ndarray:
    """Clip to 0..1 and quantise to uint8 (``bits=8``) or uint16 (``bits=16``).

    Examples
    --------
    >>> quantize(np.array([-1.0, 0.5, 2.0]), bits=8).tolist()
    [0, 128, 255]
    """
    if bits not in (8, 16):
        raise ValueError(f"bits must be 8 or 16, not {bits}")
    top = 255 if bits == 8 else 65535
    scaled = np.clip(np.asarray(image, np.float64), 0.0, 1.0) * top
    return np.rint(scaled).astype(np.uint8 if bits == 8 else np.uint16)


def jpeg_roundtrip(image, *, quality: int = 90) -> np.ndarray:
    """Return ``image`` (0..1, grey or RGB) after 8-bit JPEG compression, as float32 0..1."""
    if not 1 <= quality <= 100:
        raise ValueError(f"quality must be in 1..100, not {quality}")
    data = quantize(image, bits=8)
    if data.ndim == 3:
        data = np.ascontiguousarray(data[..., ::-1])
    ok, buffer = cv2.imencode(".jpg", data, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:  # pragma: no cover
        raise RuntimeError("JPEG encoding failed")
    decoded = cv2.imdecode(buffer, cv2.IMREAD_UNCHANGED)
    if decoded.ndim == 3:
        decoded = decoded[..., ::-1]
    return (decoded.astype(np.float32) / 255.0).astype(np.float32)
