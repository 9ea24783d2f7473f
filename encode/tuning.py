"""Choosing kernel widths and regularisation by leave-one-light-out cross-validation.

An RBF bundle renders a light by blending the per-light basis values with a normalised Gaussian
of width sigma (relight C++/relight.js, reference §3.2.4). Sigma changes nothing at encode time,
only how the viewer interpolates between capture lights, so it is chosen after the fit: each
capture light j is predicted from the reconstructions at the other lights, with the kernel the
viewer would use, and the sigma with the best mean PSNR over the lights wins.

BILINEAR's resampling is chosen the same way, each light being predicted by the grid resampled
from the others (:mod:`encode.resample`). The default prior is kriging
(:func:`choose_kriging_prior`): its mean (none, HSH of 4 or 9 terms, or PTM), kernel length ℓ,
nugget ν, and the Tikhonov and grid-smoothing weights k and μ of the correction, 96 candidates.
Each left-out prior is a closed-form downdate of the full ``K⁻¹`` (:class:`_KrigingLoo`) and one
batch of solves per (k, μ) serves every prior (:func:`_loo_operators`), so the search costs the
same for any image size. On RealRTI items 3/7/10 (18 planes, every 6th light held out) the
kriging prior at 12×12 scores 31.90 dB held-out PSNR on the mean (in-sample 35.20), against 30.19
(33.40) for the former default, the Gaussian/polynomial search below at 8×8, and 30.77 for that
search at 12×12; the held-out SSIM goes from 0.8842 to 0.8804, item 10 losing 0.016 for +0.8 dB
(benchmarks/results/encode_quality.md).

The former search (:func:`choose_bilinear_prior`, ``prior="gaussian"`` in
:func:`encode.fit_bases.fit_method`) scans the Gaussian prior's width σ and k, whether the prior
is relight's Gaussian one or a polynomial fit (blend β = 0 or 1; HSH of 4 or 9 terms, or PTM),
and μ; β = μ = 0 is relight's resampling. Its best candidate never beats kriging's at 12×12, on
the three RealRTI items or the SynthRTI Single and Multi sets (by 0.75 to 6.4 dB of LOO PSNR, the
cross-validation table of benchmarks/results/encode_quality.md), so it is not in the default
search; intermediate blends are not scanned by default.

PTM, LPTM and HSH fits get a ridge weight on their non-constant terms, chosen by the exact
closed-form leave-one-light-out of a linear smoother; 0 (relight's plain least squares) is one of
the candidates and wins on well-spread domes, while scattered hand-held lights gain up to 2 dB.

The two width searches scan multiples of a default width set by the light density: relight's
0.125 for 100 lights, scaled with the typical light spacing, which goes as 1/√N:
``σ = 0.125·√(100/N)``.
On the RealRTI stacks (40 and 60 fit lights) cross-validation picks 0.19–0.22 for RBF, within
0.95–1.35× of this rule, where relight's fixed 0.125 loses 1.1 dB at held-out lights
(benchmarks/results/encode_quality.md).

Examples
--------
>>> round(default_sigma(100), 3), round(default_sigma(40), 3)
(0.125, 0.198)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from encode.fit import ridge_inverse
from encode.resample import (
    KRIGING_MEAN_RIDGE,
    KRIGING_MEANS,
    POLYNOMIALS,
    PRIOR_CUTOFF,
    grid_laplacian,
    hsh_prior_matrix,
    kriging_kernel,
    polynomial_terms,
)
from encode.weights import bilinear_weights, octahedral_directions, rbf_weights

__all__ = [
    "SIGMA_AT_100_LIGHTS",
    "DEFAULT_REGULARISATION",
    "BLENDS",
    "POLYNOMIALS",
    "SMOOTHINGS",
    "KRIGING_MEANS_SCANNED",
    "KRIGING_LENGTHS",
    "KRIGING_NOISES",
    "KRIGING_REGULARISATIONS",
    "KRIGING_SMOOTHINGS",
    "Tuning",
    "default_sigma",
    "loo_rbf_weights",
    "loo_bilinear_weights",
    "loo_kriging_weights",
    "loo_psnr",
    "choose_rbf_sigma",
    "choose_bilinear_prior",
    "choose_kriging_prior",
    "loo_ridge_weights",
    "choose_ridge",
]

#: relight's default width for about 100 lights; :func:`default_sigma` scales it with density.
SIGMA_AT_100_LIGHTS = 0.125
#: relight's default Tikhonov weight.
DEFAULT_REGULARISATION = 0.1

#: Multipliers of :func:`default_sigma` scanned for the RBF sigma (ratio 1.12 between neighbours).
SIGMA_FACTORS = tuple(float(f) for f in np.round(np.geomspace(0.3, 3.0, 21), 4))
#: Multipliers of :func:`default_sigma` scanned for the BILINEAR prior, and the Tikhonov weights.
PRIOR_FACTORS = (0.5, 0.6, 0.72, 0.85, 1.0, 1.2, 1.45, 1.75)
REGULARISATIONS = (0.01, 0.03, 0.1, 0.3, 1.0)
#: Shares of the polynomial prior and grid-Laplacian weights scanned for BILINEAR (the
#: polynomials scanned are :data:`encode.resample.POLYNOMIALS`).
BLENDS = (0.0, 1.0)
SMOOTHINGS = (0.0, 0.1)
#: The kriging prior's search (:func:`choose_kriging_prior`): its mean, kernel length ℓ and nugget
#: ν, and the Tikhonov and grid-smoothing weights k and μ of the correction (96 candidates).
#: The means are the former polynomial priors': no mean or HSH-4 wins on RealRTI items 3/7/10,
#: HSH-9 on the rendered SynthRTI Single set (+2 dB LOO over HSH-4; without it the former
#: Gaussian/polynomial prior would win there), PTM on stacks of PTM-like pixels (HSH cannot
#: represent lx, ly exactly: on the low-rank stack of tests/encode/test_encode_encoder.py, 30 lights,
#: 9 planes, the round-trip RMS error is 0.20 with it and 0.52 without).
KRIGING_MEANS_SCANNED = ("none", "hsh4", "hsh9", "ptm")
KRIGING_LENGTHS = (0.3, 0.45, 0.65, 0.9)
KRIGING_NOISES = (0.1, 0.3, 1.0)
KRIGING_REGULARISATIONS = (0.1, 1.0)
KRIGING_SMOOTHINGS = (0.1,)
#: Ridge weights scanned for PTM/LPTM/HSH (relative to the mean diagonal of AᵀA; 0 is relight's
#: plain least squares).
RIDGES = (0.0, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0)


@dataclass(frozen=True)
class Tuning:
    """A cross-validated choice: the value, how it was chosen, and the error of every candidate."""

    value: tuple[float, ...]
    psnr: float
    chosen_by: str = "leave-one-light-out"
    candidates: list = field(default_factory=list)

    def as_dict(self, *, top: int | None = None) -> dict:
        """Return a JSON-ready summary (for ``info.json``'s ``rtiflow`` block).

        ``top`` keeps only that many best candidates (best first), so large searches stay small.
        """
        rows = list(self.candidates)
        if top is not None and len(rows) > top:
            rows = sorted(rows, key=lambda c: -c[-1])[:top]
        return {
            "chosen_by": self.chosen_by,
            "loo_psnr": round(float(self.psnr), 3),
            "candidates": [[*map(_plain, c[:-1]), round(float(c[-1]), 3)] for c in rows],
        }


def _plain(value):
    return value if isinstance(value, str) else float(value)


def default_sigma(nlights: int) -> float:
    """Return the kernel width for ``nlights`` lights when none is cross-validated: ``0.125·√(100/N)``.

    Used for the RBF sigma and the BILINEAR prior, and as the centre of both searches.
    """
    if nlights < 1:
        raise ValueError(f"nlights must be positive, got {nlights}")
    return SIGMA_AT_100_LIGHTS * float(np.sqrt(100.0 / nlights))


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


def _loo_priors(lights: np.ndarray, resolution: int, sigma: float) -> np.ndarray:
    """Return (N, G, N): for each left-out light j, the prior over the other lights (column j zero)."""
    n = lights.shape[0]
    nodes = octahedral_directions(resolution)
    out = np.zeros((n, nodes.shape[0], n))
    for j in range(n):
        others = _without(n, j)
        out[j][:, others] = rbf_weights(nodes, lights[others], sigma, cutoff=PRIOR_CUTOFF)
    return out


def _loo_hsh_priors(lights: np.ndarray, resolution: int, polynomial: str) -> np.ndarray:
    """Return (N, G, N): for each left-out light j, the polynomial prior over the other lights (column j zero)."""
    n = lights.shape[0]
    out = np.zeros((n, resolution * resolution, n))
    for j in range(n):
        others = _without(n, j)
        out[j][:, others] = hsh_prior_matrix(lights[others], resolution, polynomial=polynomial)
    return out


def _loo_operators(forward: np.ndarray, regularisation: float, smoothing: float):
    """Return ``(u, r)``: the leave-one-out prediction of light j is ``u[j]·P₋ⱼ + r[j]``.

    With ``Aⱼ`` the forward matrix without row j and ``Sⱼ = AⱼᵀAⱼ + kI + μL``, light j is predicted
    by ``aⱼ·(P₋ⱼ + Sⱼ⁻¹Aⱼᵀ(I − AⱼP₋ⱼ))``, i.e. ``r[j] = Aⱼ·Sⱼ⁻¹aⱼᵀ`` and ``u[j] = aⱼ − r[j]·Aⱼ``,
    whatever the prior P: one batch of solves serves every prior.
    """
    n, g = forward.shape
    keep = 1.0 - np.eye(n)
    a = forward[None, :, :] * keep[:, :, None]  # (N, N, G): row j of A zeroed
    lhs = a.transpose(0, 2, 1) @ a + regularisation * np.eye(g)
    if smoothing > 0:
        lhs = lhs + smoothing * grid_laplacian(int(round(np.sqrt(g))))
    z = np.linalg.solve(lhs, forward[:, :, None])[..., 0]  # (N, G)
    r = np.einsum("jng,jg->jn", a, z)  # column j zero
    u = forward - np.einsum("jn,jng->jg", r, a)
    return u, r


def _loo_from_priors(forward: np.ndarray, priors: np.ndarray, regularisation: float, smoothing: float = 0.0) -> np.ndarray:
    """Solve every leave-one-out resampling at once; row j of the result predicts light j."""
    u, r = _loo_operators(forward, regularisation, smoothing)
    return np.einsum("jg,jgn->jn", u, priors) + r


def loo_bilinear_weights(
    lights,
    resolution: int,
    *,
    sigma: float,
    regularisation: float,
    blend: float = 0.0,
    polynomial: str = "hsh9",
    smoothing: float = 0.0,
) -> np.ndarray:
    """Return (N, N) weights predicting each light from the grid resampled from the other lights.

    Row j is ``a(l_j)ᵀ·M₋ⱼ``: the bilinear weights of light j applied to the resampling matrix
    built without light j (its priors refitted to the remaining lights); options as
    :func:`encode.resample.resample_matrix`.
    """
    ell = np.asarray(lights, dtype=np.float64)
    priors = np.zeros((ell.shape[0], resolution * resolution, ell.shape[0]))
    if blend < 1:
        priors += (1 - blend) * _loo_priors(ell, resolution, sigma)
    if blend > 0:
        priors += blend * _loo_hsh_priors(ell, resolution, polynomial)
    return _loo_from_priors(bilinear_weights(ell, resolution), priors, regularisation, smoothing)


class _KrigingLoo:
    """The kriging prior refitted without each light, in closed form, for one (ℓ, ν, mean).

    With ``C = K⁻¹`` for all N lights, the inverse of ``K`` without light j, embedded with a zero
    row and column j, is the Schur downdate ``Qⱼ = C − C[:, j]·C[j, :]/C[j, j]``; so the prior
    over the other lights is ``B₋ⱼ = K_XL·Qⱼ`` (no mean), or with the mean terms ``H``,
    ``B₋ⱼ = H_X·Sⱼ + K_XL·Qⱼ·(I − H·Sⱼ)``, ``Sⱼ = (HᵀQⱼH + εI)⁻¹HᵀQⱼ``, where ``HᵀQⱼH`` and
    ``HᵀQⱼ`` are rank-one downdates of ``HᵀCH`` and ``HᵀC``. Only ``u[j]·B₋ⱼ`` is needed
    (:func:`_loo_operators`), so nothing of size N × G × N is formed: one N × N inverse and
    O(N²·(G + T²)) work per candidate, whatever the image size.
    """

    def __init__(self, lights: np.ndarray, nodes: np.ndarray, length: float, noise: float, mean: str):
        n = lights.shape[0]
        c = np.linalg.inv(kriging_kernel(lights, lights, length) + noise * np.eye(n))
        self.c = 0.5 * (c + c.T)
        self.d = np.diag(self.c).copy()
        self.cross = kriging_kernel(nodes, lights, length)  # K_XL (G, N)
        self.mean = mean
        if mean != "none":
            self.h = polynomial_terms(lights, mean)  # (N, T)
            self.h_nodes = polynomial_terms(nodes, mean)  # (G, T)
            self.r = self.c @ self.h  # C·H (N, T); row j is Hᵀ·C[:, j]
            t = self.h.shape[1]
            gram = self.h.T @ self.r  # HᵀCH
            self.gram = gram[None] - np.einsum("jt,js->jts", self.r, self.r) / self.d[:, None, None]
            self.gram += KRIGING_MEAN_RIDGE * np.eye(t)

    def rows(self, u: np.ndarray) -> np.ndarray:
        """Return (N, N): row j is ``u[j]·B₋ⱼ`` (column j zero)."""
        v = u @ self.cross  # (N, N): u[j]·K_XL
        vc = v @ self.c
        w = vc - (np.diag(vc) / self.d)[:, None] * self.c  # u[j]·K_XL·Qⱼ
        if self.mean != "none":
            p = u @ self.h_nodes  # (N, T): u[j]·H_X
            z = np.linalg.solve(self.gram, (p - w @ self.h)[:, :, None])[..., 0]  # Gⱼ⁻¹(p − w·H)
            # + zⱼᵀ·HᵀQⱼ = R·zⱼ − (zⱼ·R[j])/C[j, j]·C[j, :]
            w = w + z @ self.r.T - (np.einsum("jt,jt->j", z, self.r) / self.d)[:, None] * self.c
        np.fill_diagonal(w, 0.0)  # zero in exact arithmetic: light j takes no part in B₋ⱼ
        return w


def loo_kriging_weights(
    lights,
    resolution: int,
    *,
    length: float,
    noise: float,
    mean: str = "none",
    regularisation: float,
    smoothing: float = 0.0,
) -> np.ndarray:
    """Return (N, N) weights predicting each light from the grid resampled from the others (kriging prior).

    Row j is ``a(l_j)ᵀ·M₋ⱼ``, ``M₋ⱼ`` the resampling matrix with the kriging prior
    (:func:`encode.resample.kriging_prior`) built without light j; computed in closed form for
    every j at once (:class:`_KrigingLoo`, :func:`_loo_operators`), equal to refitting.
    """
    ell = np.asarray(lights, dtype=np.float64)
    forward = bilinear_weights(ell, resolution)
    u, r = _loo_operators(forward, float(regularisation), float(smoothing))
    loo = _KrigingLoo(ell, octahedral_directions(resolution), float(length), float(noise), str(mean))
    return loo.rows(u) + r


def _flat(values) -> np.ndarray:
    x = np.asarray(values, dtype=np.float32)
    if x.ndim != 3 or x.shape[2] != 3:
        raise ValueError(f"samples must have shape (S, N, 3), got {x.shape}")
    return np.ascontiguousarray(x.transpose(1, 0, 2).reshape(x.shape[1], -1))


def loo_psnr(weights, sources, targets) -> float:
    """Return the mean over lights of the PSNR (dB) of ``clip(weights @ sources)`` against ``targets``.

    The mean of per-light PSNRs is what the quality reports average; unlike the pooled squared
    error it is not dominated by the few grazing lights with the largest errors.

    Parameters
    ----------
    weights : array_like of shape (N, N)
    sources, targets : array_like of shape (S, N, 3), or (N, 3·S) as flattened here
        What is blended (reconstructions or samples) and what it should match, 0..255.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.zeros((1, 2, 3)); x[0, 1] = 255.0 / 10
    >>> round(loo_psnr([[0, 1], [1, 0]], x, x), 6)
    20.0
    """
    src = sources if isinstance(sources, np.ndarray) and sources.ndim == 2 else _flat(sources)
    tgt = targets if isinstance(targets, np.ndarray) and targets.ndim == 2 else _flat(targets)
    pred = np.asarray(weights, dtype=np.float32) @ src
    np.clip(pred, 0.0, 255.0, out=pred)
    pred -= tgt
    np.square(pred, out=pred)
    mse = np.maximum(np.add.reduce(pred, axis=1, dtype=np.float64) / pred.shape[1], 1e-6)
    return float(np.mean(10.0 * np.log10(255.0**2 / mse)))


def _subsample(samples, max_pixels: int):
    x = np.asarray(samples)
    if x.shape[0] > max_pixels:
        x = x[np.linspace(0, x.shape[0] - 1, max_pixels).astype(np.int64)]
    return x


def choose_rbf_sigma(
    reconstruction, samples, lights, *, factors=SIGMA_FACTORS, max_pixels: int = 8192
) -> Tuning:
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
        Candidate sigmas, as multiples of :func:`default_sigma`.
    max_pixels : int, optional
        Pixels of the sample used (evenly spaced).

    Returns
    -------
    Tuning
        ``value == (sigma,)``.
    """
    centre = default_sigma(len(lights))
    src = _flat(_subsample(reconstruction, max_pixels))
    tgt = _flat(_subsample(samples, max_pixels))
    rows = []
    for factor in factors:
        sigma = float(factor) * centre
        rows.append((round(sigma, 5), loo_psnr(loo_rbf_weights(lights, sigma), src, tgt)))
    best = max(rows, key=lambda r: r[1])
    return Tuning((best[0],), best[1], candidates=rows)


def choose_bilinear_prior(
    samples,
    lights,
    resolution: int,
    *,
    factors=PRIOR_FACTORS,
    regularisations=REGULARISATIONS,
    blends=BLENDS,
    polynomials=POLYNOMIALS,
    smoothings=SMOOTHINGS,
    max_pixels: int = 8192,
) -> Tuning:
    """Cross-validate BILINEAR's resampling (prior and penalties) on the resampling alone.

    Every combination of the Gaussian width (``factors`` × :func:`default_sigma`), Tikhonov weight,
    polynomial-prior blend and polynomial, and smoothing weight is scored by the mean
    leave-one-light-out PSNR; with blend 0 the polynomial plays no part and with blend 1 the width
    none, so those are scanned once. ``blends=(0.0,), smoothings=(0.0,)`` is relight's resampling (σ and k only).

    Returns
    -------
    Tuning
        ``value == (sigma, regularisation, blend, polynomial, smoothing)``; ``candidates`` rows are
        the value followed by its PSNR.
    """
    centre = default_sigma(len(lights))
    x = _flat(_subsample(samples, max_pixels))
    ell = np.asarray(lights, dtype=np.float64)
    forward = bilinear_weights(ell, resolution)
    sigmas = [round(float(f) * centre, 5) for f in factors]
    blends = [float(b) for b in blends]
    if any(not 0.0 <= b <= 1.0 for b in blends):
        raise ValueError(f"blends must lie between 0 and 1, got {blends!r}")
    terms = [str(t) for t in polynomials] if any(b > 0 for b in blends) else ["hsh9"]
    gauss = {s: _loo_priors(ell, resolution, s) for s in sigmas} if any(b < 1 for b in blends) else {}
    hsh = {t: _loo_hsh_priors(ell, resolution, t) for t in terms} if any(b > 0 for b in blends) else {}
    rows = []
    for k in regularisations:
        for mu in smoothings:
            u, r = _loo_operators(forward, float(k), float(mu))
            up_gauss = {s: np.einsum("jg,jgn->jn", u, p) for s, p in gauss.items()}
            up_hsh = {t: np.einsum("jg,jgn->jn", u, p) for t, p in hsh.items()}
            for blend in blends:
                for s in sigmas if blend < 1 else [round(centre, 5)]:
                    for t in terms if blend > 0 else ["hsh9"]:
                        w = r.copy()
                        if blend < 1:
                            w += (1 - blend) * up_gauss[s]
                        if blend > 0:
                            w += blend * up_hsh[t]
                        rows.append((s, float(k), blend, t, float(mu), loo_psnr(w, x, x)))
    best = max(rows, key=lambda c: c[-1])
    return Tuning(tuple(best[:-1]), best[-1], candidates=rows)


def choose_kriging_prior(
    samples,
    lights,
    resolution: int,
    *,
    means=KRIGING_MEANS_SCANNED,
    lengths=KRIGING_LENGTHS,
    noises=KRIGING_NOISES,
    regularisations=KRIGING_REGULARISATIONS,
    smoothings=KRIGING_SMOOTHINGS,
    max_pixels: int = 8192,
) -> Tuning:
    """Cross-validate BILINEAR's kriging prior (mean, ℓ, ν) and its correction (k, μ).

    Every combination is scored by the mean leave-one-light-out PSNR on ``max_pixels`` evenly
    spaced sample pixels (:func:`loo_psnr`), the left-out prior in closed form
    (:func:`loo_kriging_weights`): the search costs the same for any image size.

    Parameters
    ----------
    samples : array_like of shape (S, N, 3)
        Sample pixels at the N fit lights, 0..255.
    lights : array_like of shape (N, 3)
    resolution : int
    means, lengths, noises, regularisations, smoothings : sequences, optional
        The values scanned (defaults :data:`KRIGING_MEANS_SCANNED`, ...).
    max_pixels : int, optional

    Returns
    -------
    Tuning
        ``value == (mean, length, noise, regularisation, smoothing)``; ``candidates`` rows are
        the value followed by its PSNR.

    Examples
    --------
    >>> import numpy as np
    >>> from encode.weights import hsh_weights, octahedral_directions
    >>> ell = octahedral_directions(7); ell = ell[ell[:, 2] > 0.3]
    >>> x = np.repeat((100 + 40 * hsh_weights(ell, 4) @ [1.0, 0.5, 0.8, -0.3])[None, :, None], 3, axis=2)
    >>> t = choose_kriging_prior(x, ell, 8, means=("none", "hsh4"), lengths=(0.45,), noises=(0.1,),
    ...                          regularisations=(0.1,))
    >>> [c[0] for c in t.candidates], t.value[0]         # an HSH-4 response: the HSH-4 mean wins
    (['none', 'hsh4'], 'hsh4')
    """
    means, lengths, noises = [str(m) for m in means], [float(v) for v in lengths], [float(v) for v in noises]
    regularisations, smoothings = [float(v) for v in regularisations], [float(v) for v in smoothings]
    for name, values, ok, rule in (
        ("means", means, lambda m: m in KRIGING_MEANS, f"in {', '.join(KRIGING_MEANS)}"),
        ("lengths", lengths, lambda v: np.isfinite(v) and v > 0, "positive"),
        ("noises", noises, lambda v: np.isfinite(v) and v >= 0, ">= 0"),
        ("regularisations", regularisations, lambda v: np.isfinite(v) and v > 0, "positive"),
        ("smoothings", smoothings, lambda v: np.isfinite(v) and v >= 0, ">= 0"),
    ):
        if not values or not all(ok(v) for v in values):
            raise ValueError(f"{name} must be a non-empty sequence of values {rule}, got {values!r}")
    x = _flat(_subsample(samples, max_pixels))
    ell = np.asarray(lights, dtype=np.float64)
    forward = bilinear_weights(ell, resolution)
    nodes = octahedral_directions(resolution)
    priors = {
        (m, le, nu): _KrigingLoo(ell, nodes, le, nu, m)
        for m in means
        for le in lengths
        for nu in noises
    }
    rows = []
    for k in regularisations:
        for mu in smoothings:
            u, r = _loo_operators(forward, k, mu)
            for (m, le, nu), loo in priors.items():
                rows.append((m, le, nu, k, mu, loo_psnr(loo.rows(u) + r, x, x)))
    best = max(rows, key=lambda c: c[-1])
    return Tuning(tuple(best[:-1]), best[-1], candidates=rows)


def loo_ridge_weights(weights, ridge: float) -> np.ndarray:
    """Return (N, N) weights predicting each light from the others by the (ridge) term fit.

    For a linear smoother ``H = A·(AᵀA + Λ)⁻¹Aᵀ`` the fit without light i predicts it as
    ``(Σ_j H_ij y_j − H_ii y_i)/(1 − H_ii)``: the exact leave-one-out, in closed form.

    Examples
    --------
    >>> import numpy as np
    >>> a = np.ones((4, 1))                      # a constant: predict each light by the others' mean
    >>> loo_ridge_weights(a, 0.0).round(3).tolist()[0]
    [0.0, 0.333, 0.333, 0.333]
    """
    a = np.asarray(weights, dtype=np.float64)
    h = a @ ridge_inverse(a, ridge)
    d = np.clip(np.diag(h), None, 1 - 1e-9)
    out = (h - np.diag(np.diag(h))) / (1.0 - d)[:, None]
    return out


def choose_ridge(weights, sources, targets, *, ridges=RIDGES, max_pixels: int = 8192) -> Tuning:
    """Cross-validate the ridge weight of a PTM/HSH-style term fit (exact leave-one-light-out).

    Parameters
    ----------
    weights : array_like of shape (N, T)
        The light terms at the fit lights.
    sources, targets : array_like of shape (S, N, 3)
        What the terms fit (RGB samples; for LPTM the luminance times the base colour) and what the
        prediction should match.

    Returns
    -------
    Tuning
        ``value == (ridge,)``.
    """
    src = _flat(_subsample(sources, max_pixels))
    tgt = _flat(_subsample(targets, max_pixels))
    rows = [(float(r), loo_psnr(loo_ridge_weights(weights, float(r)), src, tgt)) for r in ridges]
    best = max(rows, key=lambda r: r[1])
    return Tuning((best[0],), best[1], candidates=rows)
