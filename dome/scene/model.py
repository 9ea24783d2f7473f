"""The scene model: spheres resting on the object plane and the scene around them.

Examples
--------
>>> scene = Scene(64, 48, (SphereSpec((20.0, 16.0), 8.0, "black"),))
>>> scene.image_center, scene.spheres[0].material
((23.5, 31.5), 'black')
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["MATERIALS", "SphereSpec", "Scene", "default_scene"]

MATERIALS = ("chrome", "black", "glossy")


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
    material : {"chrome", "black", "glossy"}
        Mirror chrome, black glossy, or a glossy dielectric (a diffuse part plus a Cook-Torrance
        specular lobe, see :mod:`dome.scene.spheres`) with the three fields below.
    roughness : float
        ``glossy`` only: the GGX roughness ``alpha`` (0.01 polished .. 0.3 satin).
    albedo : float
        ``glossy`` only: the diffuse albedo (0 for a black ball, 0.9 for white plastic).
    gloss : float
        ``glossy`` only: scale of the specular lobe (1: a dielectric of index 1.5, F0 = 0.04).

    Examples
    --------
    >>> SphereSpec((40.0, 40.0), 20.0, "glossy", roughness=0.05, albedo=0.4).roughness
    0.05
    """

    center: tuple[float, float]
    radius: float
    material: str = "chrome"
    roughness: float = 0.05
    albedo: float = 0.5
    gloss: float = 1.0

    def __post_init__(self):
        if self.material not in MATERIALS:
            raise ValueError(f"material must be one of {MATERIALS}, not {self.material!r}")
        if not self.radius > 0:
            raise ValueError(f"radius must be positive, not {self.radius}")
        if not 0.002 <= self.roughness <= 1.0:
            raise ValueError(f"roughness must be in 0.002..1, not {self.roughness}")
        if not 0.0 <= self.albedo <= 1.0 or not self.gloss >= 0.0:
            raise ValueError(f"albedo must be in 0..1 and gloss >= 0, not {self.albedo}, {self.gloss}")

    def __repr__(self) -> str:
        extra = "" if self.material != "glossy" else (
            f", roughness={self.roughness!r}, albedo={self.albedo!r}, gloss={self.gloss!r}")
        return f"SphereSpec(center={self.center!r}, radius={self.radius!r}, material={self.material!r}{extra})"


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
