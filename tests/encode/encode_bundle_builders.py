"""Build small bundles of every type from known coefficients, with their analytic renders.

Shared by the bundle and render tests (loaded by path: tests are not a package). Each builder
returns a :class:`Case`: the bundle (planes quantised from smooth coefficient fields), the
float coefficients before quantisation, and ``expected(light, coeffs)``, the analytic image
written out directly from the formulas of reference §3, independent of ``encode.render``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from encode.bundle import Bundle, BundleInfo, jpeg_count
from formats.colour import ycc_to_rgb
from encode.quantise import coefficient_range, dequantise_basis, quantise_basis, quantise_planes, scale_bias
from encode.weights import bilinear_weights, hsh_weights, octahedral_directions, rbf_weights

HEIGHT, WIDTH = 40, 56

#: (type, colorspace, nplanes or yccplanes) of every case.
CASES = [
    ("ptm", "rgb", 18),
    ("ptm", "rgb", 9),
    ("ptm", "lrgb", 9),
    ("ptm", "lrgb", 6),
    ("hsh", "rgb", 27),
    ("hsh", "rgb", 12),
    ("rbf", "mrgb", 9),
    ("bilinear", "mrgb", 12),
    ("rbf", "mycc", (4, 1, 1)),
    ("bilinear", "mycc", (5, 2, 2)),
]


def case_id(case) -> str:
    kind, space, planes = case
    return f"{kind}-{space}-{'-'.join(map(str, planes)) if isinstance(planes, tuple) else planes}"


@dataclass
class Case:
    bundle: Bundle
    coeffs: np.ndarray  # (H, W, P) float, 0..255 units, before quantisation
    expected: Callable[[np.ndarray, np.ndarray], np.ndarray]  # (light, coeffs) -> (H, W, 3)


def smooth_fields(count: int, *, amplitude, offset, seed: int) -> np.ndarray:
    """Return ``count`` smooth fields of shape (H, W), low-frequency sines."""
    rng = np.random.default_rng(seed)
    rows, cols = np.mgrid[0:HEIGHT, 0:WIDTH]
    out = np.empty((HEIGHT, WIDTH, count))
    amp = np.broadcast_to(np.asarray(amplitude, float), (count,))
    off = np.broadcast_to(np.asarray(offset, float), (count,))
    for p in range(count):
        fy, fx = rng.uniform(0.2, 1.2, 2)
        phase = rng.uniform(0, 2 * np.pi)
        out[..., p] = off[p] + amp[p] * np.sin(2 * np.pi * (fx * cols / WIDTH + fy * rows / HEIGHT) + phase)
    return out


def dome(count: int = 40, seed: float = 5, *, reach: float = 0.85) -> np.ndarray:
    """Return ``count`` unit lights spread over the upper hemisphere (a Fibonacci spiral whose
    ``z`` falls from 1 to ``1 - reach``, turned by ``seed`` radians)."""
    i = np.arange(count) + 0.5
    z = 1 - reach * i / count
    phi = i * np.pi * (3 - np.sqrt(5)) + seed
    r = np.sqrt(1 - z * z)
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def _quantise(coeffs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lo, hi = coefficient_range(coeffs.reshape(-1, coeffs.shape[-1]), quantile=1.0)
    scale, bias = scale_bias(lo, hi)
    q = quantise_planes(coeffs, scale, bias)
    planes = np.zeros((HEIGHT, WIDTH, 3 * jpeg_count(coeffs.shape[-1])), np.uint8)
    planes[..., : coeffs.shape[-1]] = q
    return planes, scale, bias


def _ptm_terms(light, nterms):
    lx, ly = light[0], light[1]
    return np.array([1.0, lx, ly, lx * lx, lx * ly, ly * ly])[:nterms]


def build(kind: str, space: str, planes, *, seed: int = 0) -> Case:
    if space in ("rgb", "lrgb"):
        return _build_terms(kind, space, planes, seed)
    return _build_pca(kind, space, planes, seed)


def _build_terms(kind, space, nplanes, seed) -> Case:
    weigh = (lambda light, n: _ptm_terms(light, n)) if kind == "ptm" else (lambda light, n: hsh_weights(light, n)[0])
    if space == "rgb":
        nterms = nplanes // 3
        amp = np.repeat([60.0] + [30.0] * (nterms - 1), 3)
        off = np.repeat([120.0] + [0.0] * (nterms - 1), 3)
        coeffs = smooth_fields(nplanes, amplitude=amp, offset=off, seed=seed)
    else:
        nterms = nplanes - 3
        base = smooth_fields(3, amplitude=60.0, offset=140.0, seed=seed)
        lum = smooth_fields(nterms, amplitude=[40.0] + [25.0] * (nterms - 1),
                            offset=[200.0] + [0.0] * (nterms - 1), seed=seed + 1)
        coeffs = np.concatenate([np.rint(base), lum], axis=2)
    planes, scale, bias = _quantise(coeffs)
    if space == "lrgb":
        planes[..., :3] = coeffs[..., :3].astype(np.uint8)  # the base colour is stored raw
        scale[:3], bias[:3] = 1.0, 0.0
    info = BundleInfo(type=kind, colorspace=space, width=WIDTH, height=HEIGHT, nplanes=nplanes,
                      scale=scale, bias=bias, lights=dome())

    def expected(light, c):
        w = weigh(light, nterms)
        if space == "rgb":
            return np.stack([sum(w[j] * c[..., 3 * j + k] for j in range(nterms)) for k in range(3)], axis=-1)
        luminance = sum(w[j] * c[..., 3 + j] for j in range(nterms))
        return luminance[..., None] * c[..., :3] / 255.0

    return Case(Bundle(info, planes), coeffs, expected)


def _build_pca(kind, space, planes_arg, seed) -> Case:
    rng = np.random.default_rng(seed + 10)
    sigma = 0.2
    if kind == "rbf":
        lights = dome()
        ndim, resolution = lights.shape[0], None
    else:
        resolution = 6
        lights = dome()
        ndim = resolution * resolution
    if space == "mycc":
        ny, nc, _ = planes_arg
        nplanes = ny + 2 * nc
        mean = np.column_stack([rng.uniform(60, 200, ndim), rng.uniform(0, 30, ndim), rng.uniform(0, 20, ndim)])
        vectors = np.zeros((nplanes, ndim, 3))
        for p in range(nplanes):
            k = p % 3 if p < 3 * nc else 0
            vectors[p, :, k] = rng.normal(size=ndim)
        ycc = tuple(planes_arg)
    else:
        nplanes = planes_arg
        mean = rng.uniform(40, 220, (ndim, 3))
        vectors = rng.normal(size=(nplanes, ndim, 3))
        ycc = None
    vectors /= np.linalg.norm(vectors.reshape(nplanes, -1), axis=1)[:, None, None]
    basis, multipliers = quantise_basis(mean, vectors)
    coeffs = smooth_fields(nplanes, amplitude=[300.0 / (1 + p) for p in range(nplanes)], offset=0.0, seed=seed)
    planes, scale, bias = _quantise(coeffs)
    info = BundleInfo(type=kind, colorspace=space, width=WIDTH, height=HEIGHT, nplanes=nplanes,
                      scale=scale, bias=bias, lights=lights, range=multipliers, basis=basis,
                      sigma=sigma if kind == "rbf" else None, resolution=resolution, yccplanes=ycc)
    m, v = dequantise_basis(basis, multipliers)

    def expected(light, c):
        light = np.asarray(light, float) / np.linalg.norm(light)
        if kind == "rbf":
            w = rbf_weights(light, lights, sigma)[0]
        else:
            w = bilinear_weights(light, resolution)[0]
        colour = np.tensordot(w, m, axes=(0, 0)) + np.einsum("hwp,pk->hwk", c, np.tensordot(w, v, axes=(0, 1)))
        return ycc_to_rgb(colour) if space == "mycc" else colour

    return Case(Bundle(info, planes), coeffs, expected)


def node_light(resolution: int, index: int) -> np.ndarray:
    """Return the direction of octahedral node ``index``."""
    return octahedral_directions(resolution)[index]
