"""The spheres' materials: chrome, black glossy and glossy dielectric radiance, ray-traced.

The glossy dielectric is a diffuse part (``albedo * max(n.l, 0)``, the plane's convention) plus
a Cook-Torrance lobe: GGX distribution ``D`` of roughness ``alpha``, Schlick's Fresnel ``F``
(F0 = 0.04) and the Smith-GGX shadowing ``G``, radiance ``pi * D F G / (4 n.v)`` per unit
irradiance (so its image is brighter toward the rim for the same half-vector angle). The light
disc widens the lobe: ``alpha`` is combined with half the disc's angular radius.

Examples
--------
>>> import numpy as np
>>> from dome.scene.geometry import Orthographic
>>> from dome.scene.model import default_scene
>>> scene = default_scene(160, 120, spheres=1)
>>> out = np.zeros((120, 160, 3), np.float32)
>>> zenith = np.array([0.0, 0.0, 1.0])
>>> _render_sphere(scene, scene.spheres[0], Orthographic(), zenith, "directional", 1.0, out)
>>> [int(i) for i in np.unravel_index(out[..., 0].argmax(), (120, 160))]  # zenith light: centre
[48, 24]
"""

from __future__ import annotations

import numpy as np

from dome.scene.geometry import _silhouette_points, pixel_to_plane, sphere_center_mm
from dome.scene.lights import _light_at

__all__: list[str] = []

_CHROME_REFLECTANCE = 0.8
_BLACK_ALBEDO = 0.03
_DOME_RADIANCE = 0.02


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
    if sphere.material == "glossy":
        return _glossy(sphere, normals, view, ndotv, ldir, falloff, size, intensity, env)
    if sphere.material == "chrome":
        spot = scene.chrome_highlight * _disc(theta, size)
        return _CHROME_REFLECTANCE * env + intensity * spot
    gloss = np.sqrt(size * size + np.radians(1.0) ** 2)
    fresnel = np.minimum(0.04 + 0.96 * (1.0 - ndotv) ** 5, 0.25)  # a slightly rough coating
    diffuse = _BLACK_ALBEDO * np.clip(np.sum(normals * ldir, axis=-1), 0.0, None) * falloff
    spot = scene.black_highlight * _disc(theta, gloss)
    return intensity * (diffuse + spot) + fresnel * env


def _glossy(sphere, normals, view, ndotv, ldir, falloff, size, intensity, env):
    """Radiance of the glossy dielectric: diffuse plus a GGX/Schlick/Smith lobe, and env."""
    ndotl = np.clip(np.sum(normals * ldir, axis=-1), 0.0, 1.0)
    half = ldir + view
    half = half / np.maximum(np.linalg.norm(half, axis=-1, keepdims=True), 1e-12)
    ndoth = np.clip(np.sum(normals * half, axis=-1), 0.0, 1.0)
    vdoth = np.clip(np.sum(view * half, axis=-1), 0.0, 1.0)
    alpha2 = sphere.roughness**2 + (0.5 * np.tan(size)) ** 2
    distribution = alpha2 / (np.pi * (ndoth * ndoth * (alpha2 - 1.0) + 1.0) ** 2)
    fresnel = 0.04 + 0.96 * (1.0 - vdoth) ** 5

    def smith(c):
        return 2.0 * c / (c + np.sqrt(alpha2 + (1.0 - alpha2) * c * c) + 1e-12)

    lobe = np.pi * distribution * fresnel * smith(ndotl) * smith(ndotv) / (4.0 * np.maximum(ndotv, 1e-3))
    lobe = np.where(ndotl > 0, lobe, 0.0)
    env_fresnel = 0.04 + 0.96 * (1.0 - ndotv) ** 5
    return intensity * falloff * (sphere.albedo * ndotl + sphere.gloss * lobe) + sphere.gloss * env_fresnel * env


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
