"""The two cues a sphere gives of a light, their uncertainties, and their combination.

Each sphere says where a light is in two independent ways:

* the **highlight**: the mirror point of the light, from the spot's centroid on a mirror, or
  from a specular lobe fitted on the sphere (:func:`calib.lobe.fit_lobe`) on a glossy one,
  where the centroid lies off the mirror point;
* the **shading**: a robust Lambertian fit over the whole visible disc
  (:func:`calib.shading.fit_shading`); a mirror has none, a glossy or matte sphere plenty.

Both come with a standard error in degrees, and :func:`combine_cues` weights them by the inverse
of their variances, or keeps the better alone when the other's error is over twice as large.
The highlight's error adds the position noise from the fit, the sphere's own fit (centre and
radius from the silhouette) and a twentieth of the correction the lobe made to the centroid
(how far the model is trusted: ``calib.lights.MODEL_SHARE``); the shading's is the jackknife over
the disc plus its bias measured over the sphere's frames, the disagreement between the two cues
that the highlight's own error does not explain (``calib.lights``): a Lambertian model that does
not quite hold errs alike over the whole disc, which the jackknife cannot see (0.3 to 0.7 deg on
the glossy table of ``benchmarks/results/calib_synthetic_glossy.md``).

Both fits work on values proportional to radiance: frames that went through a tone curve are
decoded first (:func:`linearise`, ``tone="srgb"``).

Examples
--------
>>> d, s = combine_cues(np.array([0.0, 0.0, 1.0]), 0.1, np.array([0.0, np.sin(0.002), np.cos(0.002)]), 0.1)
>>> round(float(np.degrees(np.arcsin(d[1]))), 4), round(s, 4)
(0.0573, 0.0707)
>>> combine_cues(np.array([0.0, 0.0, 1.0]), 0.2, None, None)[1]
0.2
>>> combine_cues(np.array([0.0, 0.0, 1.0]), 0.1, np.array([0.0, 0.1, 0.995]), 0.5)[0].tolist()
[0.0, 0.0, 1.0]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["TONES", "RATIO", "Cues", "linearise", "noise_level", "combine_cues", "position_sigma_deg"]

#: The tone curves a frame may carry: ``linear`` (developed RAW, rtiflow's own frames) or
#: ``srgb`` (camera JPEGs and most 8-bit images).
TONES = ("linear", "srgb")


@dataclass(frozen=True)
class Cues:
    """Every sphere's cues for every frame (``S`` spheres, ``N`` frames); NaN where none.

    Attributes
    ----------
    centroid : ndarray of shape (S, N, 3)
        The direction from the spot's centroid, uncorrected.
    highlight : ndarray of shape (S, N, 3)
        The highlight cue: the lobe's mirror point where a lobe was fitted, else the centroid.
    highlight_sigma_deg : ndarray of shape (S, N)
    roughness : ndarray of shape (S, N)
        The fitted lobe's GGX ``alpha`` (NaN: the centroid stands).
    shading : ndarray of shape (S, N, 3)
        The shading cue.
    shading_sigma_deg : ndarray of shape (S, N)
    sigma_deg : ndarray of shape (S, N)
        The standard error of the combined direction.
    """

    centroid: np.ndarray
    highlight: np.ndarray
    highlight_sigma_deg: np.ndarray
    roughness: np.ndarray
    shading: np.ndarray
    shading_sigma_deg: np.ndarray
    sigma_deg: np.ndarray

    @classmethod
    def empty(cls, spheres: int, frames: int) -> "Cues":
        """Return cues full of NaN, to be filled."""
        vec, num = np.full((spheres, frames, 3), np.nan), np.full((spheres, frames), np.nan)
        return cls(vec.copy(), vec.copy(), num.copy(), num.copy(), vec.copy(), num.copy(), num.copy())


def linearise(image, tone: str = "linear") -> np.ndarray:
    """Return values proportional to radiance: ``image`` itself, or with the sRGB curve undone.

    Examples
    --------
    >>> [round(float(v), 4) for v in linearise(np.array([0.0, 0.5, 1.0]), "srgb")]
    [0.0, 0.214, 1.0]
    """
    if tone not in TONES:
        raise ValueError(f"tone must be one of {TONES}, not {tone!r}")
    image = np.asarray(image, np.float32)
    if tone == "linear":
        return image
    return np.where(image <= 0.04045, image / 12.92, ((image + 0.055) / 1.055) ** 2.4).astype(np.float32)


def noise_level(image, mask) -> float:
    """Return the pixel noise inside ``mask``: the robust spread of horizontal pixel differences.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> round(noise_level(0.5 + 0.01 * rng.standard_normal((60, 60)), np.ones((60, 60), bool)), 3)
    0.01
    """
    image = np.asarray(image, np.float64)
    both = mask[:, 1:] & mask[:, :-1]
    diff = (image[:, 1:] - image[:, :-1])[both]
    if len(diff) < 10:
        return 0.0
    return float(1.4826 * np.median(np.abs(diff - np.median(diff))) / np.sqrt(2.0))


def position_sigma_deg(sigma_px: float, radius: float, radius_fraction: float) -> float:
    """Return the direction's error (degrees) for a mirror point known to ``sigma_px``.

    On a mirror the light turns twice as fast as the normal, and the normal turns by
    ``dx / (R n_z)`` along the radius (``n_z`` falls toward the rim).

    Examples
    --------
    >>> round(position_sigma_deg(0.1, 100.0, 0.0), 4)
    0.1146
    """
    nz = np.sqrt(max(1.0 - min(radius_fraction, 0.98) ** 2, 0.04))
    return float(np.degrees(2.0 * sigma_px / (radius * nz)))


#: A cue whose standard error is more than this many times the other's is left out: it would
#: take at most 11 % off the variance, and bring in with its weight any error its own measure
#: misses (a shading model that does not quite hold: a lobe's tails, mirrored surroundings).
RATIO = 2.0


def combine_cues(highlight, highlight_sigma, shading, shading_sigma):
    """Combine the two cues' directions, weighted by their inverse variances.

    When one cue's standard error is more than :data:`RATIO` times the other's, the better cue
    stands alone.

    Parameters
    ----------
    highlight, shading : ndarray of shape (3,) or None
        Unit directions (None: that cue is missing).
    highlight_sigma, shading_sigma : float or None
        Their standard errors, degrees.

    Returns
    -------
    direction : ndarray of shape (3,) or None
    sigma_deg : float or None
    """
    parts = [(d, s) for d, s in ((highlight, highlight_sigma), (shading, shading_sigma))
             if d is not None and s is not None and np.all(np.isfinite(d)) and np.isfinite(s) and s > 0]
    if not parts:
        return None, None
    if len(parts) == 2 and max(parts[0][1], parts[1][1]) > RATIO * min(parts[0][1], parts[1][1]):
        parts = [min(parts, key=lambda part: part[1])]
    if len(parts) == 1:
        return parts[0][0], float(parts[0][1])
    weights = np.array([1.0 / s**2 for _, s in parts])
    total = sum(w * d for w, (d, _) in zip(weights, parts))
    return total / np.linalg.norm(total), float(1.0 / np.sqrt(weights.sum()))
