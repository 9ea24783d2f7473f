"""Fitting one encoding method from a pixel sample: projector, quantisation and basis.

:func:`fit_method` takes a sample of pixels (S, N, 3) at the N fit lights and returns everything
the projection pass and ``info.json`` need: the projector, per-plane ``scale``/``bias`` from the
sample's coefficients (0.25 %/99.75 % quantiles, as relight), the quantised basis and ``range``
for the PCA types, and the cross-validated settings (RBF sigma; the BILINEAR resampling prior and
its correction, :mod:`encode.resample`; PTM/LPTM/HSH ridge weight) with how they were chosen
(:mod:`encode.tuning`).

BILINEAR's prior is the kriging one (:data:`BILINEAR_PRIOR`): its mean, length and nugget and
the Tikhonov and smoothing weights are chosen by leave-one-light-out among 96 candidates
(:func:`encode.tuning.choose_kriging_prior`). ``prior="gaussian"`` selects the former search
(relight's Gaussian kernel or a polynomial fit, :func:`encode.tuning.choose_bilinear_prior`),
which never wins that cross-validation at the 12×12 grid on RealRTI items 3/7/10 or the two
SynthRTI sets (by 0.75 to 6.4 dB of LOO PSNR, benchmarks/results/encode_quality.md), and an
encode given ``sigma`` keeps relight's Gaussian-only prior of that width. ``info.json`` records
the choice under ``rtiflow.prior``: ``family``, the parameters, ``loo_psnr`` and the best
candidates (kriging: rows of ``candidate_columns``, mean, length, noise, regularisation,
smoothing and LOO PSNR).

Examples
--------
>>> import numpy as np
>>> from encode.weights import hsh_weights, octahedral_directions
>>> lights = octahedral_directions(6)
>>> lights = lights[lights[:, 2] > 0.15]
>>> rng = np.random.default_rng(0)
>>> coeffs = rng.uniform(-20, 20, size=(200, 9, 3)); coeffs[:, 0] += 250
>>> sample = np.einsum("nt,stk->snk", hsh_weights(lights), coeffs)
>>> fitted = fit_method(sample, lights, method="hsh", planes=27)
>>> fitted.info["colorspace"], fitted.projector.nplanes
('rgb', 27)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from formats.colour import rgb_to_ycc, ycc_to_rgb
from encode.fit import lptm_projector, pca_projector, polynomial_projector, response_operator
from encode.options import EncodeOptions
from encode.pca import mrgb_basis, mycc_basis
from encode.quantise import (
    coefficient_range,
    dequantise_basis,
    dequantise_planes,
    quantise_basis,
    quantise_planes,
    scale_bias,
)
from encode.resample import PRIOR_FAMILIES, resample, resample_matrix
from encode.tuning import (
    KRIGING_REGULARISATIONS,
    PRIOR_FACTORS,
    REGULARISATIONS,
    choose_bilinear_prior,
    choose_kriging_prior,
    choose_rbf_sigma,
    choose_ridge,
    default_sigma,
)
from encode.weights import hsh_weights, ptm_weights

__all__ = ["Fitted", "fit_method", "QUANTILE", "BILINEAR_PRIOR"]

#: relight's range compression (``-Q``): the planes span the 0.25 % … 99.75 % quantiles.
QUANTILE = 0.995
#: Sample pixels used by the cross-validations.
CV_PIXELS = 8192
#: Best candidates of the BILINEAR resampling search kept in ``info.json``.
CV_KEPT = 8
#: The family of BILINEAR prior searched when ``fit_method`` is given none
#: (:data:`encode.resample.PRIOR_FAMILIES`; read at each call).
BILINEAR_PRIOR = "kriging"


@dataclass
class Fitted:
    """A fitted method: ``projector(pixels)`` gives coefficients; ``info`` holds BundleInfo fields."""

    projector: object
    scale: np.ndarray
    bias: np.ndarray
    info: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)


def _quantisation(coeffs: np.ndarray, *, raw: int = 0) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = coefficient_range(coeffs, quantile=QUANTILE)
    scale, bias = scale_bias(lo, hi)
    scale[:raw], bias[:raw] = 1.0, 0.0  # LRGB base colour is stored raw
    return scale, bias


def _polynomial(sample, lights, method: str, planes: int, ridge: float | None) -> Fitted:
    extra: dict = {}
    if method == "lptm":
        terms = ptm_weights(lights, planes - 3)
        info = {"type": "ptm", "colorspace": "lrgb"}
        raw = 3
    else:
        terms = (ptm_weights if method == "ptm" else hsh_weights)(lights, planes // 3)
        info = {"type": method, "colorspace": "rgb"}
        raw = 0
    if ridge is None:
        pick = np.unique(np.linspace(0, sample.shape[0] - 1, min(sample.shape[0], CV_PIXELS)).astype(np.int64))
        x = sample[pick]
        if method == "lptm":
            base_luma = lptm_projector(lights, planes - 3)(x)[:, :3]
            total = base_luma.sum(axis=1)
            gain = np.divide(1.0, total, out=np.zeros_like(total), where=total > 1e-3)
            sources = x.sum(axis=2, keepdims=True) * (gain[:, None, None] * base_luma[:, None, :])
        else:
            sources = x
        tuning = choose_ridge(terms, sources, x, max_pixels=CV_PIXELS)
        ridge = tuning.value[0]
        extra["ridge"] = {"value": ridge, **tuning.as_dict()}
    else:
        extra["ridge"] = {"value": float(ridge), "chosen_by": "given"}
    if method == "lptm":
        projector = lptm_projector(lights, planes - 3, ridge=ridge)
    else:
        projector = polynomial_projector(terms, ridge=ridge)
    scale, bias = _quantisation(projector(sample), raw=raw)
    return Fitted(projector, scale, bias, info, extra)


def _reconstruct(coeffs, scale, bias, mean, vectors, *, ycc: bool) -> np.ndarray:
    """The viewer's reconstruction at every basis sample (lights for RBF) of quantised coeffs."""
    c = dequantise_planes(quantise_planes(coeffs, scale, bias), scale, bias).astype(np.float64)
    recon = mean[None] + np.einsum("sp,pdk->sdk", c, vectors)
    return ycc_to_rgb(recon) if ycc else recon


def _bilinear_prior(x, lights, resolution: int, sigma, regularisation, prior) -> tuple[np.ndarray, dict]:
    """BILINEAR's resampling matrix and its ``rtiflow.prior`` record."""
    family = BILINEAR_PRIOR if prior is None else prior
    if family not in PRIOR_FAMILIES:
        raise ValueError(f"prior must be one of {', '.join(PRIOR_FAMILIES)}, got {prior!r}")
    if sigma is not None:
        family = "gaussian"
    if family == "kriging":
        regs = KRIGING_REGULARISATIONS if regularisation is None else (float(regularisation),)
        tuning = choose_kriging_prior(x, lights, resolution, regularisations=regs, max_pixels=CV_PIXELS)
        mean, length, noise, k, mu = tuning.value
        shape = {"mean": mean, "length": length, "noise": noise, "regularisation": k, "smoothing": mu}
        matrix = resample_matrix(lights, resolution, **shape)
        columns = [*shape, "loo_psnr"]
        return matrix, {"family": "kriging", **shape, **tuning.as_dict(top=CV_KEPT), "candidate_columns": columns}
    shape = {"blend": 0.0, "polynomial": "hsh9", "smoothing": 0.0}  # relight's resampling
    if sigma is None and regularisation is None:
        tuning = choose_bilinear_prior(x, lights, resolution, max_pixels=CV_PIXELS)
        sigma, regularisation, blend, polynomial, smoothing = tuning.value
        shape = {"blend": float(blend), "polynomial": polynomial, "smoothing": float(smoothing)}
        record = {"sigma": sigma, "regularisation": regularisation, **shape, **tuning.as_dict(top=CV_KEPT)}
    elif sigma is None or regularisation is None:
        factors = PRIOR_FACTORS if sigma is None else (sigma / default_sigma(len(lights)),)
        regs = REGULARISATIONS if regularisation is None else (regularisation,)
        tuning = choose_bilinear_prior(
            x, lights, resolution, factors=factors, regularisations=regs, blends=(0.0,),
            smoothings=(0.0,), max_pixels=CV_PIXELS,
        )
        sigma = float(sigma) if sigma is not None else tuning.value[0]
        regularisation = float(regularisation) if regularisation is not None else tuning.value[1]
        record = {"sigma": sigma, "regularisation": regularisation, **tuning.as_dict()}
    else:
        record = {"sigma": sigma, "regularisation": regularisation, "chosen_by": "given"}
    matrix = resample_matrix(lights, resolution, sigma=sigma, regularisation=regularisation, **shape)
    return matrix, {"family": "gaussian", **record}


def fit_method(
    sample,
    lights,
    *,
    method: str,
    planes: int,
    ycc_planes: tuple[int, int] | None = None,
    ycc_base: str = "bilinear",
    sigma: float | None = None,
    regularisation: float | None = None,
    resolution: int = EncodeOptions.resolution,
    prior: str | None = None,
) -> Fitted:
    """Fit ``method`` to a pixel sample.

    Parameters
    ----------
    sample : array_like of shape (S, N, 3)
        Sample pixels (RGB 0..255) at the N fit lights.
    lights : array_like of shape (N, 3)
        Unit fit lights.
    method : {"ptm", "lptm", "hsh", "rbf", "bilinear", "ycc"}
    planes : int
        Coefficient planes (already validated by the caller).
    ycc_planes : (ny, nc), optional
        Luma and chroma components for ``"ycc"``.
    ycc_base : {"bilinear", "rbf"}, optional
        Interpolation of the ycc basis.
    sigma : float, optional
        RBF kernel width, or the width of BILINEAR's Gaussian prior (which it then selects);
        cross-validated when omitted.
    regularisation : float, optional
        BILINEAR Tikhonov weight k (the rest of the prior still cross-validated), or the
        PTM/LPTM/HSH ridge weight (0: plain least squares, as relight); cross-validated when
        omitted.
    resolution : int, optional
        BILINEAR grid side.
    prior : {"kriging", "gaussian"}, optional
        BILINEAR: the family of resampling prior searched (default :data:`BILINEAR_PRIOR`); a
        given ``sigma`` always means the Gaussian one.

    Returns
    -------
    Fitted
    """
    x = np.asarray(sample, dtype=np.float32)
    lights = np.asarray(lights, dtype=np.float64)
    if method in ("ptm", "lptm", "hsh"):
        return _polynomial(x, lights, method, planes, regularisation)
    ycc = method == "ycc"
    kind = ycc_base if ycc else method
    n = lights.shape[0]
    info: dict = {"type": kind, "colorspace": "mycc" if ycc else "mrgb"}
    extra: dict = {}
    matrix = None
    if kind == "bilinear":
        matrix, extra["prior"] = _bilinear_prior(x, lights, resolution, sigma, regularisation, prior)
        info["resolution"] = int(resolution)
        responses = resample(x, matrix)
    else:
        responses = x
    if ycc:
        responses = rgb_to_ycc(responses)
        ny, nc = ycc_planes
        mean, vectors = mycc_basis(responses, ny, nc)
        info["yccplanes"] = (ny, nc, nc)
    else:
        mean, vectors = mrgb_basis(responses, planes)
    del responses
    basis, rng = quantise_basis(mean, vectors)
    mean_q, vectors_q = dequantise_basis(basis, rng)
    projector = pca_projector(response_operator(n, resample=matrix, ycc=ycc), mean_q, vectors_q)
    coeffs = projector(x)
    scale, bias = _quantisation(coeffs)
    info.update(basis=basis, range=rng)
    if kind == "rbf":
        if sigma is None:
            pick = np.unique(np.linspace(0, x.shape[0] - 1, min(x.shape[0], CV_PIXELS)).astype(np.int64))
            recon = _reconstruct(coeffs[pick], scale, bias, mean_q, vectors_q, ycc=ycc)
            tuning = choose_rbf_sigma(recon, x[pick], lights, max_pixels=CV_PIXELS)
            sigma = tuning.value[0]
            extra["sigma"] = {"value": sigma, **tuning.as_dict()}
        else:
            extra["sigma"] = {"value": float(sigma), "chosen_by": "given"}
        info["sigma"] = float(sigma)
    return Fitted(projector, scale, bias, info, extra)
