"""The one synthetic scene renderer: a relief, reflective spheres and a white patch under a light.

Every part of rtiflow that needs images with a known answer renders them here: the simulated
camera of the dome, the calibration tests (chrome and black glossy spheres under known lights)
and the encoder tests (a relief with colour variation). It is pure numpy.

The package's modules:

* :mod:`dome.scene.model` — :class:`SphereSpec`, :class:`Scene`, :func:`default_scene`.
* :mod:`dome.scene.geometry` — cameras, :func:`project`, :func:`pixel_to_plane`, sphere outlines,
  :func:`hemisphere_directions`.
* :mod:`dome.scene.plane`, :mod:`dome.scene.lights`, :mod:`dome.scene.spheres` — the plane and
  relief, the lights, the sphere materials (private helpers of the renderer).
* :mod:`dome.scene.rendering` — :func:`render`.
* :mod:`dome.scene.truth` — :class:`HighlightTruth`, :func:`highlight_truth`.
* :mod:`dome.scene.sensor` — :func:`lens_blur`, :func:`expose` (saturation, tone curve),
  :func:`add_noise`, :func:`quantize`, :func:`jpeg_roundtrip`.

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
(peak ``black_highlight * intensity``). Glossy (``SphereSpec(..., "glossy", roughness=,
albedo=)``): a diffuse part plus a Cook-Torrance lobe (GGX, Schlick Fresnel, Smith shadowing)
whose image is *not* centred on the mirror point: :func:`highlight_truth` gives the mirror point,
so the bias of a highlight estimate can be measured. Sphere pixels are supersampled with anti-aliased edges.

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

from dome.scene.geometry import (
    Ellipse,
    Orthographic,
    Perspective,
    _silhouette_points,  # noqa: F401 (private, used by tests/calib/test_calib_direction.py)
    hemisphere_directions,
    pixel_to_plane,
    project,
    sphere_center_mm,
    sphere_outline,
)
from dome.scene.model import MATERIALS, Scene, SphereSpec, default_scene  # noqa: F401 (MATERIALS)
from dome.scene.rendering import render
from dome.scene.sensor import TONE_CURVES, add_noise, expose, jpeg_roundtrip, lens_blur, quantize  # noqa: F401 (TONE_CURVES)
from dome.scene.truth import HighlightTruth, highlight_truth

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
    "lens_blur",
    "expose",
    "add_noise",
    "quantize",
    "jpeg_roundtrip",
]
