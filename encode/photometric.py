"""Photometric stereo: per-pixel surface normals and albedo from intensities under known lights.

The model is Lambertian: a pixel of albedo ``ρ`` and unit normal ``n`` lit from the unit direction
``l_i`` (the ``.lp`` frame: x to the image right, y to the image top, z toward the camera) has the
linear intensity ``I_i = ρ·max(0, n·l_i)``. Where every sample is lit and nothing else than diffuse
light reaches the camera, ``b = ρn`` solves the linear system ``L b = I`` (Woodham 1980). The
normal comes from the luminance (the mean of the linear R, G, B); the albedo of each channel is
then fitted along the shading ``s_i = n·l_i`` of the samples the fit kept.

Real stacks break the model in two ways that least squares cannot tell from signal: attached and
cast shadows (samples darker than the model, down to zero) and highlights (brighter, often
clipped). The methods:

``"lsq"``
    Plain least squares on every sample, ``b = (LᵀL)⁻¹LᵀI``: one matrix product per band.
``"trimmed"``
    Least squares on the samples left after dropping, per pixel, the darkest ``trim[0]`` and the
    brightest ``trim[1]`` fraction of them.
``"irls"``
    Iteratively reweighted least squares from the trimmed fit: each round drops the samples the
    current normal puts in attached shadow (``n·l ≤ 0``) and weights the others with Tukey's
    biweight of their residual, scaled by the pixel's median absolute residual.
``"robust"``
    The default: the robust method that measured best (``benchmarks/bench_normals.py``,
    :data:`ROBUST`).

Every per-pixel system is a symmetric 3×3 one, ``(Σ w_i l_i l_iᵀ) b = Σ w_i I_i l_i``: the
weighted sums for a band are two matrix products and the systems are solved in closed form
(adjugate over determinant), so the work is numpy's, vectorised over the band's pixels. A pixel
whose kept lights do not span three dimensions (fewer than three, or all in one plane) is marked
invalid and gets the normal ``(0, 0, 1)`` and albedo 0.

References
----------
R. J. Woodham, "Photometric method for determining surface orientation from multiple images",
Optical Engineering 19(1), 1980. https://doi.org/10.1117/12.7972479

Examples
--------
>>> import numpy as np
>>> lights = np.array([[0, 0, 1], [0.5, 0, 0.866], [0, 0.5, 0.866], [-0.5, 0, 0.866]])
>>> n = np.array([0.3, -0.2, 0.933]) / np.linalg.norm([0.3, -0.2, 0.933])
>>> samples = np.repeat((0.8 * lights @ n)[:, None, None], 3, axis=1)  # (N, 3 channels, 1 pixel)
>>> fit = fit_pixels(samples.astype(np.float32), lights, method="lsq")
>>> fit.normals[0].astype(float).round(3).tolist(), fit.albedo[0].astype(float).round(3).tolist()
([0.3, -0.2, 0.933], [0.8, 0.8, 0.8])
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from encode.errors import InputError, OptionError
from formats.colour import srgb_decode

__all__ = [
    "METHODS",
    "ROBUST",
    "TRIM",
    "IRLS_ROUNDS",
    "PixelFit",
    "check_lights",
    "check_method",
    "linear_table",
    "fit_pixels",
    "fit_normals",
    "angular_error",
]

#: The methods :func:`fit_pixels` takes.
METHODS = ("lsq", "trimmed", "irls", "robust")

#: What ``method="robust"`` runs: the robust method that measured best on the analytic surfaces
#: with shadows and highlights and on SynthRTI (benchmarks/results/normals.md).
ROBUST = "irls"

#: Fractions of the darkest and brightest samples that ``"trimmed"`` drops (and ``"irls"`` starts from).
TRIM = (0.25, 0.1)

#: Reweighting rounds of ``"irls"``.
IRLS_ROUNDS = 4

_TUKEY = 4.685  # Tukey's biweight constant, in units of the robust scale (95 % efficiency)
_MIN_CONDITION = 1e-4  # det(A) / (trace(A)/3)^3 under this: the kept lights do not span 3-D
_FLAT = np.array([0.0, 0.0, 1.0], np.float32)


@dataclass(frozen=True, eq=False)
class PixelFit:
    """Normals and albedo of P pixels.

    Attributes
    ----------
    normals : ndarray of shape (P, 3), float32
        Unit normals in the ``.lp`` frame; ``(0, 0, 1)`` where ``valid`` is False.
    albedo : ndarray of shape (P, 3), float32
        Linear RGB albedo (1 for a white Lambertian surface under lights of intensity 1); 0 where
        ``valid`` is False.
    valid : ndarray of shape (P,), bool
        Whether the pixel's kept samples determined a normal.
    """

    normals: np.ndarray
    albedo: np.ndarray
    valid: np.ndarray


def check_method(method: str) -> str:
    """Return the method ``method`` runs (``"robust"`` resolved to :data:`ROBUST`).

    Raises
    ------
    OptionError
        ``method`` is not one of :data:`METHODS`.

    Examples
    --------
    >>> check_method("lsq"), check_method("robust") == ROBUST
    ('lsq', True)
    """
    if method not in METHODS:
        raise OptionError("method", f"method: normals by one of {', '.join(METHODS)}, got {method!r}")
    return ROBUST if method == "robust" else method


def check_lights(lights, count: int | None = None, *, method: str = "lsq") -> np.ndarray:
    """Return ``lights`` as unit float64 vectors of shape (N, 3), checked for ``method``.

    Parameters
    ----------
    lights : array_like of shape (N, 3)
        Light directions in the ``.lp`` frame (need not be unit length).
    count : int, optional
        The number of images they must match.
    method : str
        A robust method needs at least 6 lights (3 are left after trimming), least squares 3.

    Raises
    ------
    InputError
        Wrong shape or count, a zero or non-finite vector, too few lights, or lights that do not
        span three dimensions (all in one plane).

    Examples
    --------
    >>> check_lights([[0, 0, 2], [1, 0, 1], [0, 1, 1]]).round(3).tolist()[0]
    [0.0, 0.0, 1.0]
    >>> check_lights([[0, 0, 1], [0, 0, 1], [0, 0, 1]])
    Traceback (most recent call last):
    ...
    encode.errors.InputError: the light directions lie in a plane: photometric stereo needs them to span 3-D
    """
    ell = np.asarray(lights, dtype=np.float64)
    if ell.ndim != 2 or ell.shape[1] != 3:
        raise InputError(f"lights must have shape (N, 3), got {ell.shape}")
    if count is not None and ell.shape[0] != count:
        raise InputError(f"{ell.shape[0]} lights for {count} images: one light per image")
    norms = np.linalg.norm(ell, axis=1)
    bad = ~np.isfinite(norms) | (norms < 1e-9)
    if bad.any():
        raise InputError(f"light {int(np.argmax(bad)) + 1} is a zero or invalid vector")
    ell = ell / norms[:, None]
    need = 3 if check_method(method) == "lsq" else 6
    if ell.shape[0] < need:
        raise InputError(f"normals by {method} need at least {need} lights, got {ell.shape[0]}")
    singular = np.linalg.svd(ell, compute_uv=False)
    if singular[-1] < 1e-3 * singular[0]:
        raise InputError("the light directions lie in a plane: photometric stereo needs them to span 3-D")
    return ell


def linear_table(stored: str = "srgb") -> np.ndarray:
    """Return the float32 table from a stored byte (0..255) to linear intensity (0..1).

    ``stored="srgb"`` undoes the sRGB curve (:func:`formats.colour.srgb_decode`); ``"linear"``
    only scales.

    Examples
    --------
    >>> table = linear_table()
    >>> table.shape, float(table[255]), round(float(table[128]), 4)
    ((256,), 1.0, 0.2159)
    """
    if stored not in ("srgb", "linear"):
        raise ValueError(f"stored must be 'srgb' or 'linear', got {stored!r}")
    x = np.arange(256, dtype=np.float64) / 255.0
    return (srgb_decode(x) if stored == "srgb" else x).astype(np.float32)


def _outer(ell: np.ndarray) -> np.ndarray:
    """The six distinct products of each light, (N, 6): xx, xy, xz, yy, yz, zz."""
    x, y, z = ell[:, 0], ell[:, 1], ell[:, 2]
    return np.stack([x * x, x * y, x * z, y * y, y * z, z * z], axis=1).astype(np.float32)


def _solve(y: np.ndarray, w: np.ndarray | None, ell: np.ndarray, outer: np.ndarray):
    """Weighted least squares per pixel: ``b`` (P, 3) float64 and whether it is determined (P,)."""
    if w is None:
        a = np.broadcast_to(outer.sum(axis=0, dtype=np.float64), (y.shape[0], 6))
        r = (y @ ell.astype(np.float32)).astype(np.float64)
    else:
        a = (w @ outer).astype(np.float64)
        r = ((w * y) @ ell.astype(np.float32)).astype(np.float64)
    a0, a1, a2, a3, a4, a5 = (a[:, k] for k in range(6))
    c00 = a3 * a5 - a4 * a4
    c01 = a2 * a4 - a1 * a5
    c02 = a1 * a4 - a2 * a3
    c11 = a0 * a5 - a2 * a2
    c12 = a1 * a2 - a0 * a4
    c22 = a0 * a3 - a1 * a1
    det = a0 * c00 + a1 * c01 + a2 * c02
    trace = (a0 + a3 + a5) / 3.0
    ok = det > _MIN_CONDITION * trace**3
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    r0, r1, r2 = r[:, 0], r[:, 1], r[:, 2]
    b = np.stack([c00 * r0 + c01 * r1 + c02 * r2,
                  c01 * r0 + c11 * r1 + c12 * r2,
                  c02 * r0 + c12 * r1 + c22 * r2], axis=1) * inv[:, None]
    return b, ok


def _trim_weights(y: np.ndarray, trim: tuple[float, float]) -> np.ndarray:
    """1 for the samples kept after dropping each pixel's darkest and brightest fractions, else 0."""
    n = y.shape[1]
    low, high = (int(round(f * n)) for f in trim)
    low, high = min(low, n - 3), min(high, max(0, n - 3 - low))
    kth = ([low - 1] if low else []) + ([n - high] if high else [])
    w = np.ones(y.shape, np.float32)
    if not kth:
        return w
    part = np.partition(y, kth, axis=1)
    if low:  # a tie at the threshold (zeros in a deep shadow) is dropped with it
        w *= y > part[:, low - 1 : low]
    if high:
        w *= y < part[:, n - high : n - high + 1]
    return w


def _median_abs(r: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Per-pixel median of ``|r|`` over the kept samples (P,), 0 where none is kept."""
    a = np.where(keep, np.abs(r), np.inf)
    a.sort(axis=1)
    count = keep.sum(axis=1)
    index = np.maximum(count - 1, 0) // 2
    med = np.take_along_axis(a, index[:, None], axis=1)[:, 0]
    return np.where(count > 0, med, 0.0)


def _irls(y, ell, outer, trim, rounds):
    """Tukey-reweighted least squares started from the trimmed fit; returns b, ok, weights."""
    w = _trim_weights(y, trim)
    b, ok = _solve(y, w, ell, outer)
    ell32 = ell.astype(np.float32)
    for _ in range(rounds):
        bf = b.astype(np.float32)
        shade = bf @ ell32.T  # (P, N): the model's intensity before the clamp
        rho = np.linalg.norm(bf, axis=1)
        lit = shade > 1e-3 * rho[:, None]  # attached shadow under the current normal: no information
        r = y - shade
        scale = 1.4826 * _median_abs(r, lit)
        scale = np.maximum(scale, 2e-3 * rho + 1e-6)  # noise-free samples: a floor, not zero
        u = r / (_TUKEY * scale[:, None])
        w = np.where(lit & (np.abs(u) < 1.0), (1.0 - u * u) ** 2, 0.0).astype(np.float32)
        b_new, ok_new = _solve(y, w, ell, outer)
        keep = ok_new[:, None]
        b = np.where(keep, b_new, b)
        ok = ok | ok_new
    return b, ok, w


def fit_pixels(samples: np.ndarray, lights, *, method: str = "robust", trim: tuple[float, float] = TRIM,
               rounds: int = IRLS_ROUNDS) -> PixelFit:
    """Fit normals and albedo to the linear samples of P pixels.

    Parameters
    ----------
    samples : ndarray of shape (N, 3, P), float32
        Linear intensities (0..1 for a white surface under a light of intensity 1): N lights, R,
        G, B, P pixels (the layout of :meth:`encode.stack.PixelStack.read_band` after
        :func:`linear_table`).
    lights : array_like of shape (N, 3)
        Light directions, ``.lp`` frame.
    method : {"robust", "lsq", "trimmed", "irls"}, optional
        See the module's description.
    trim : tuple of float, optional
        Fractions of the darkest and brightest samples dropped by ``"trimmed"`` (and the start
        of ``"irls"``).
    rounds : int, optional
        Reweighting rounds of ``"irls"``.

    Returns
    -------
    PixelFit

    Raises
    ------
    OptionError
        An unknown ``method``.
    InputError
        Lights that do not fit the samples or cannot determine a normal (:func:`check_lights`).

    Examples
    --------
    >>> import numpy as np
    >>> lights = np.array([[0, 0, 1], [0.6, 0, 0.8], [0, 0.6, 0.8], [-0.6, 0, 0.8], [0, -0.6, 0.8],
    ...                    [0.42, 0.42, 0.8], [-0.42, -0.42, 0.8], [0.42, -0.42, 0.8]])
    >>> lights /= np.linalg.norm(lights, axis=1, keepdims=True)
    >>> y = 0.5 * np.clip(lights @ [0.6, 0.0, 0.8], 0, None)
    >>> y[3] = 0.0  # a cast shadow
    >>> samples = np.repeat(y[:, None, None], 3, axis=1).astype(np.float32)
    >>> lsq = fit_pixels(samples, lights, method="lsq").normals[0]
    >>> robust = fit_pixels(samples, lights).normals[0]
    >>> bool(angular_error(robust, [0.6, 0, 0.8]) < 0.01 < angular_error(lsq, [0.6, 0, 0.8]))
    True
    """
    run = check_method(method)
    if samples.ndim != 3 or samples.shape[1] != 3:
        raise ValueError(f"samples must have shape (N, 3, P), got {samples.shape}")
    ell = check_lights(lights, samples.shape[0], method=method)
    count = samples.shape[2]
    samples = samples.astype(np.float32, copy=False)
    y = np.ascontiguousarray(samples.mean(axis=1, dtype=np.float32).T)  # (P, N) luminance
    outer = _outer(ell)
    if run == "lsq":
        w = None
        b, ok = _solve(y, None, ell, outer)
    elif run == "trimmed":
        w = _trim_weights(y, trim)
        b, ok = _solve(y, w, ell, outer)
    else:
        b, ok, w = _irls(y, ell, outer, trim, rounds)
    length = np.linalg.norm(b, axis=1)
    ok &= length > 1e-9
    normals = np.where(ok[:, None], b / np.where(ok, length, 1.0)[:, None], _FLAT).astype(np.float32)
    shade = normals @ ell.astype(np.float32).T  # (P, N)
    if w is None:
        w = np.ones_like(shade)
    ws = w * shade
    denominator = np.einsum("pn,pn->p", ws, shade)
    numerator = np.einsum("pn,ncp->pc", ws, samples)
    albedo = numerator / np.where(denominator > 1e-12, denominator, np.inf)[:, None]
    albedo = np.where(ok[:, None], albedo, 0.0).astype(np.float32)
    return PixelFit(normals.reshape(count, 3), albedo.reshape(count, 3), ok)


def fit_normals(images, lights, *, method: str = "robust", mask=None, **options):
    """Fit normals and albedo to a whole linear stack in memory (small images, tests, benchmarks).

    Parameters
    ----------
    images : array_like of shape (N, H, W, 3) or (N, H, W)
        Linear intensities.
    lights : array_like of shape (N, 3)
    method : str, optional
        As :func:`fit_pixels`.
    mask : array_like of shape (H, W), bool, optional
        Pixels to fit; the others get ``(0, 0, 1)`` and albedo 0.
    **options
        ``trim``, ``rounds``: as :func:`fit_pixels`.

    Returns
    -------
    normals : ndarray of shape (H, W, 3), float32
    albedo : ndarray of shape (H, W, 3), float32
    valid : ndarray of shape (H, W), bool

    Examples
    --------
    >>> import numpy as np
    >>> lights = np.array([[0, 0, 1], [0.6, 0, 0.8], [0, 0.6, 0.8], [-0.6, 0, 0.8]])
    >>> images = np.broadcast_to((0.7 * lights[:, 2])[:, None, None], (4, 2, 3))
    >>> normals, albedo, valid = fit_normals(images, lights, method="lsq")
    >>> normals.shape, np.round(normals[1, 2], 3).tolist(), round(float(albedo[0, 0, 1]), 3)
    ((2, 3, 3), [0.0, 0.0, 1.0], 0.7)
    """
    stack = np.asarray(images, dtype=np.float32)
    if stack.ndim == 3:
        stack = np.repeat(stack[..., None], 3, axis=3)
    if stack.ndim != 4 or stack.shape[3] != 3:
        raise ValueError(f"images must have shape (N, H, W, 3) or (N, H, W), got {stack.shape}")
    n, h, w = stack.shape[:3]
    inside = np.ones((h, w), bool) if mask is None else np.asarray(mask, bool)
    if inside.shape != (h, w):
        raise ValueError(f"mask must have shape {(h, w)}, got {inside.shape}")
    flat = stack.reshape(n, h * w, 3)[:, inside.reshape(-1)].transpose(0, 2, 1)
    fit = fit_pixels(np.ascontiguousarray(flat), lights, method=method, **options)
    normals = np.zeros((h * w, 3), np.float32)
    normals[:] = _FLAT
    albedo = np.zeros((h * w, 3), np.float32)
    valid = np.zeros(h * w, bool)
    where = np.flatnonzero(inside.reshape(-1))
    normals[where], albedo[where], valid[where] = fit.normals, fit.albedo, fit.valid
    return normals.reshape(h, w, 3), albedo.reshape(h, w, 3), valid.reshape(h, w)


def angular_error(normals, truth) -> np.ndarray:
    """Angle in degrees between two (arrays of) normals along the last axis; neither need be unit.

    Examples
    --------
    >>> float(angular_error([1, 0, 1], [0, 0, 1]).round(6))
    45.0
    """
    a = np.asarray(normals, np.float64)
    b = np.asarray(truth, np.float64)
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))
