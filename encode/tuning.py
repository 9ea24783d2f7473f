"""Choosing the kernel widths by leave-one-light-out cross-validation on the pixel sample.

An RBF bundle renders a light by blending the per-light basis values with a normalised Gaussian
of width sigma (relight C++/relight.js, reference §3.2.4). Sigma changes nothing at encode time,
only how the viewer interpolates between capture lights, so it is chosen after the fit: each
capture light j is predicted from the reconstructions at the other lights, with the kernel the
viewer would use, and the sigma with the least squared error over the sample wins. BILINEAR's
resampling prior width and Tikhonov weight are chosen the same way, each light being predicted by
the grid resampled from the others.

Both searches scan multiples of the light spacing (the median distance from a light to its nearest
neighbour), which is what sets the right width: the rule relight uses (0.125 for ~100 lights,
RelightLab's 0.125·100/N) is a stand-in for it.

Examples
--------
>>> import numpy as np
>>> from encode.weights import octahedral_directions
>>> lights = octahedral_directions(5)
>>> lights = lights[lights[:, 2] > 0.2]
>>> round(light_spacing(lights), 3)
0.518
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from encode.resample import resample_matrix
from encode.weights import bilinear_weights, rbf_weights

__all__ = [
    "RBF_SIGMA_PER_SPACING",
    "PRIOR_SIGMA_PER_SPACING",
    "DEFAULT_REGULARISATION",
    "Tuning",
    "light_spacing",
    "default_rbf_sigma",
    "default_prior_sigma",
    "loo_rbf_weights",
    "loo_bilinear_weights",
    "loo_rmse",
    "choose_rbf_sigma",
    "choose_bilinear_prior",
]

#: Default RBF sigma over the light spacing (from the cross-validated choices on real stacks,
#: benchmarks/results/encode_quality.md).
RBF_SIGMA_PER_SPACING = 0.6
#: Default BILINEAR prior sigma over the light spacing.
PRIOR_SIGMA_PER_SPACING = 0.6
#: relight's default Tikhonov weight.
DEFAULT_REGULARISATION = 0.1

#: Multipliers of the spacing scanned for sigma (ratio about 1.12 between neighbours).
SIGMA_FACTORS = tuple(np.round(np.geomspace(0.25, 2.5, 21), 4))
PRIOR_FACTORS = (0.35, 0.5, 0.7, 1.0, 1.4, 2.0)
REGULARISATIONS = (0.003, 0.01, 0.03, 0.1, 0.3, 1.0)


@dataclass(frozen=True)
class Tuning:
    """A cross-validated choice: the value, how it was chosen, and the error of every candidate."""

    value: tuple[float, ...]
    rmse: float
    chosen_by: str = "leave-one-light-out"
    candidates: list = field(default_factory=list)

    def as_dict(self) -> dict:
        """Return a JSON-ready summary (for ``info.json``'s ``rtiflow`` block)."""
        return {
            "chosen_by": self.chosen_by,
            "loo_rmse": round(float(self.rmse), 4),
            "candidates": [[*map(float, c[:-1]), round(float(c[-1]), 4)] for c in self.candidates],
        }


def light_spacing(lights) -> float:
    """Return the median chord distance from each light to its nearest neighbour.

    Raises
    ------
    ValueError
        With fewer than two distinct lights.
    """
    ell = np.asarray(lights, dtype=np.float64)
    if ell.ndim != 2 or ell.shape[0] < 2:
        raise ValueError("light_spacing needs at least two lights")
    d2 = ((ell[:, None, :] - ell[None, :, :]) ** 2).sum(axis=2)
    np.fill_diagonal(d2, np.inf)
    spacing = float(np.median(np.sqrt(d2.min(axis=1))))
    if not spacing > 0:
        raise ValueError("the lights must be distinct")
    return spacing


def default_rbf_sigma(lights) -> float:
    """Return the RBF sigma used when none is cross-validated: a fixed multiple of the spacing."""
    return RBF_SIGMA_PER_SPACING * light_spacing(lights)


def default_prior_sigma(lights) -> float:
    """Return the BILINEAR prior sigma used when none is cross-validated."""
    return PRIOR_SIGMA_PER_SPACING * light_spacing(lights)


def _without(n: int, j: int) -> np.ndarray:
    return np.concatenate([np.arange(j), np.arange(j + 1, n)])


def loo_rbf_weights(lights, sigma: float) -> np.ndarray:
    """Return (N, N) weights predicting each light from the others with the viewer's RBF kernel.

    Row j holds the normalised, cut-off kernel weights of light j over the other lights; the
    diagonal is zero.
    """
    ell = np.asarray(lights, dtype=np.float64)
    n = ell.shape[0]
    out = np.zeros((n, n))
    for j in range(n):
        others = _without(n, j)
        out[j, others] = rbf_weights(ell[j], ell[others], sigma)[0]
    return out


def loo_bilinear_weights(lights, resolution: int, *, sigma: float, regularisation: float) -> np.ndarray:
    """Return (N, N) weights predicting each light from the grid resampled from the other lights."""
    ell = np.asarray(lights, dtype=np.float64)
    n = ell.shape[0]
    out = np.zeros((n, n))
    for j in range(n):
        others = _without(n, j)
        m = resample_matrix(ell[others], resolution, sigma=sigma, regularisation=regularisation)
        out[j, others] = bilinear_weights(ell[j], resolution)[0] @ m
    return out


def _flat(values) -> np.ndarray:
    x = np.asarray(values, dtype=np.float32)
    if x.ndim != 3 or x.shape[2] != 3:
        raise ValueError(f"samples must have shape (S, N, 3), got {x.shape}")
    return np.ascontiguousarray(x.transpose(1, 0, 2).reshape(x.shape[1], -1))


def loo_rmse(weights, sources, targets) -> float:
    """Return the RMS error (0..255 units) of ``clip(weights @ sources)`` against ``targets``.

    Parameters
    ----------
    weights : array_like of shape (N, N)
    sources, targets : array_like of shape (S, N, 3)
        What is blended (reconstructions or samples) and what it should match.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.arange(6.0).reshape(1, 2, 3)
    >>> loo_rmse([[0, 1], [1, 0]], x, x)
    3.0
    """
    src = sources if isinstance(sources, np.ndarray) and sources.ndim == 2 else _flat(sources)
    tgt = targets if isinstance(targets, np.ndarray) and targets.ndim == 2 else _flat(targets)
    pred = np.asarray(weights, dtype=np.float32) @ src
    np.clip(pred, 0.0, 255.0, out=pred)
    pred -= tgt
    return float(np.sqrt(np.mean(np.square(pred, dtype=np.float64))))


def _subsample(samples, max_pixels: int):
    x = np.asarray(samples)
    if x.shape[0] > max_pixels:
        x = x[np.linspace(0, x.shape[0] - 1, max_pixels).astype(np.int64)]
    return x


def choose_rbf_sigma(reconstruction, samples, lights, *, factors=SIGMA_FACTORS, max_pixels: int = 16384) -> Tuning:
    """Cross-validate the RBF kernel width.

    Parameters
    ----------
    reconstruction : array_like of shape (S, N, 3)
        The bundle's reconstruction of each sample pixel at each capture light (what the viewer
        blends).
    samples : array_like of shape (S, N, 3)
        The observed values.
    lights : array_like of shape (N, 3)
    factors : sequence of float, optional
        Candidate sigmas, as multiples of :func:`light_spacing`.
    max_pixels : int, optional
        Pixels of the sample used (evenly spaced).

    Returns
    -------
    Tuning
        ``value == (sigma,)``.
    """
    spacing = light_spacing(lights)
    src = _flat(_subsample(reconstruction, max_pixels))
    tgt = _flat(_subsample(samples, max_pixels))
    rows = []
    for factor in factors:
        sigma = float(factor) * spacing
        rows.append((round(sigma, 5), loo_rmse(loo_rbf_weights(lights, sigma), src, tgt)))
    best = min(rows, key=lambda r: r[1])
    return Tuning((best[0],), best[1], candidates=rows)


def choose_bilinear_prior(
    samples,
    lights,
    resolution: int,
    *,
    factors=PRIOR_FACTORS,
    regularisations=REGULARISATIONS,
    max_pixels: int = 16384,
) -> Tuning:
    """Cross-validate BILINEAR's prior sigma and Tikhonov weight on the resampling alone.

    Returns
    -------
    Tuning
        ``value == (sigma, regularisation)``.
    """
    spacing = light_spacing(lights)
    x = _flat(_subsample(samples, max_pixels))
    rows = []
    for factor in factors:
        sigma = round(float(factor) * spacing, 5)
        for k in regularisations:
            w = loo_bilinear_weights(lights, resolution, sigma=sigma, regularisation=float(k))
            rows.append((sigma, float(k), loo_rmse(w, x, x)))
    best = min(rows, key=lambda r: r[2])
    return Tuning((best[0], best[1]), best[2], candidates=rows)
