"""Small previews of a bundle (thumbnails for the site index), rendered on the CPU.

The planes are decoded at reduced size (JPEG draft decoding, or the one-tile level of a DeepZoom
pyramid) and relit with the same arithmetic as the viewer's shader (reference
``relight-format.md`` §3): per-plane RGB weights for the light, ``rgb = base + Σ_p c_p·W_p`` with
``c_p = (t_p − bias_p)·scale_p``, the LRGB base colour read raw, YCoCg folded into the weights for
mycc, relight's Gaussian RBF kernel with the bundle's sigma (OpenLIME's adaptive kernel when
there is none). publish cannot use ``encode``'s renderer (the packages are independent), so
this is a second, small implementation, checked against it by the tests.

Examples
--------
>>> import numpy as np
>>> info = {"type": "ptm", "colorspace": "rgb", "nplanes": 9,
...         "materials": [{"scale": [1] * 9, "bias": [0] * 9}]}
>>> base, weights = light_weights(info, (0.6, 0.0, 0.8))
>>> weights[:, 0].round(2).tolist()
[1.0, 0.0, 0.0, 0.6, 0.0, 0.0, 0.0, 0.0, 0.0]
"""

from __future__ import annotations

import math

import numpy as np
from PIL import Image

from publish.bundle import BundleSummary
from publish.bundlefiles import open_file

__all__ = ["light_weights", "relight", "render_preview", "THUMBNAIL_LIGHT"]

#: A raking light from the upper left, which shows relief well.
THUMBNAIL_LIGHT = (-0.45, 0.45, 0.77)

_YCC_TO_RGB = np.array([[1.0, 0.5, -0.5], [1.0, 0.0, 0.5], [1.0, -0.5, -0.5]])  # rows R, G, B


def _unit(light) -> np.ndarray:
    v = np.asarray(light, dtype=np.float64)
    if v.shape != (3,) or not np.all(np.isfinite(v)) or np.linalg.norm(v) < 1e-9:
        raise ValueError(f"light must be 3 finite numbers, not all zero, got {light!r}")
    return v / np.linalg.norm(v)


def _term_weights(kind: str, ell: np.ndarray, nterms: int) -> np.ndarray:
    x, y, z = ell
    if kind == "ptm":
        return np.array([1, x, y, x * x, x * y, y * y][:nterms])
    if kind == "sh":
        a, b = 0.5 * math.sqrt(3 / math.pi), 0.5 * math.sqrt(15 / math.pi)
        terms = [0.5 / math.sqrt(math.pi), a * y, a * z, a * x, b * x * y, b * y * z,
                 0.25 * math.sqrt(5 / math.pi) * (3 * z * z - 1), b * x * z, 0.25 * math.sqrt(15 / math.pi) * (x * x - y * y)]
        return np.array(terms[:nterms])
    phi = math.atan2(y, x) % (2 * math.pi)
    theta = min(math.acos(max(-1.0, min(1.0, z))), math.pi / 2 - 0.01)
    ct, cp, sp = math.cos(theta), math.cos(phi), math.sin(phi)
    ct2 = ct * ct
    k = math.sqrt(max(ct - ct2, 0.0))
    pi = math.pi
    terms = [1 / math.sqrt(2 * pi), math.sqrt(6 / pi) * cp * k, math.sqrt(3 / (2 * pi)) * (2 * ct - 1),
             math.sqrt(6 / pi) * k * sp, math.sqrt(30 / pi) * math.cos(2 * phi) * (ct2 - ct),
             math.sqrt(30 / pi) * cp * (2 * ct - 1) * k, math.sqrt(5 / (2 * pi)) * (1 - 6 * ct + 6 * ct2),
             math.sqrt(30 / pi) * (2 * ct - 1) * k * sp, math.sqrt(30 / pi) * (ct2 - ct) * math.sin(2 * phi)]
    return np.array(terms[:nterms])


def _sample_weights(info: dict, ell: np.ndarray) -> np.ndarray:
    """Interpolation weights over the basis samples (lights for rbf, grid nodes for bilinear)."""
    if info["type"] == "bilinear":
        res = int(info["resolution"])
        s = np.abs(ell).sum()
        g = (np.array([(ell[0] + ell[1]) / s, (ell[1] - ell[0]) / s]) + 1) / 2 * (res - 1)
        sx, sy = (int(np.clip(np.floor(v), 0, res - 2)) for v in g)
        dx, dy = g[0] - sx, g[1] - sy
        w = np.zeros(res * res)
        for node, value in ((sx + sy * res, (1 - dx) * (1 - dy)), (sx + 1 + sy * res, dx * (1 - dy)),
                            (sx + (sy + 1) * res, (1 - dx) * dy), (sx + 1 + (sy + 1) * res, dx * dy)):
            w[node] += value
        return w
    lights = np.asarray(info["lights"], dtype=np.float64).reshape(-1, 3)
    d2 = ((lights - ell) ** 2).sum(axis=1)
    sigma = info.get("sigma")
    if isinstance(sigma, (int, float)) and sigma > 0:
        w = np.exp(-(d2 - d2.min()) / (sigma * sigma))
        w /= w.sum()
        w[w <= 0.001] = 0.0
        return w / w.sum()
    d = np.sqrt(d2)
    e = np.exp(-2 * d)
    eps = 8.0 / max(float((d * e).sum() / e.sum()), 1e-12)
    w = np.exp(-eps * (d2 - d2.min()))
    return w / w.sum()


def light_weights(info: dict, light) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(base (3,), weights (nplanes, 3))`` of a bundle at ``light``, in 0..1 units.

    ``info`` is the parsed ``info.json`` (basis inline for rbf/bilinear). The rendered colour
    is ``base + Σ_p c_p·weights[p]`` (times the raw base colour for lrgb).
    """
    ell = _unit(light)
    kind, space = info["type"], info["colorspace"]
    ycc = info.get("yccplanes")
    nplanes = sum(ycc) if space == "mycc" else int(info["nplanes"])
    weights = np.zeros((nplanes, 3))
    base = np.zeros(3)
    if kind in ("ptm", "hsh", "sh"):
        if space == "lrgb":
            weights[3:, :] = _term_weights(kind, ell, nplanes - 3)[:, None]
        else:
            terms = _term_weights(kind, ell, nplanes // 3)
            for p in range(nplanes):
                weights[p, p % 3] = terms[p // 3]
        return base, weights
    material = info["materials"][0]
    w = _sample_weights(info, ell)
    raw = np.asarray(info["basis"], dtype=np.float64).reshape(nplanes + 1, w.size, 3)
    mean = raw[0] / 255.0
    vectors = (raw[1:] - 127.0) / np.asarray(material["range"], dtype=np.float64)[:, None, None]
    base = w @ mean
    slots = np.einsum("d,pdk->pk", w, vectors)
    if space == "mrgb":
        return base, slots
    nc = int(ycc[1])
    for p in range(nplanes):
        k = p % 3 if p < 3 * nc else 0
        weights[p, k] = slots[p, k]
    return _YCC_TO_RGB @ base, weights @ _YCC_TO_RGB.T


def relight(info: dict, planes: np.ndarray, light) -> np.ndarray:
    """Relight plane bytes ``planes`` (H, W, 3·J) under ``light``; return uint8 (H, W, 3).

    Examples
    --------
    >>> info = {"type": "ptm", "colorspace": "rgb", "nplanes": 9,
    ...         "materials": [{"scale": [1] * 9, "bias": [0] * 9}]}
    >>> planes = np.array([[[100, 100, 100, 50, 0, 0, 0, 0, 0]]], np.uint8)
    >>> relight(info, planes, (0.6, 0.0, 0.8)).tolist()
    [[[130, 100, 100]]]
    """
    base, weights = light_weights(info, light)
    nplanes = weights.shape[0]
    material = info["materials"][0]
    scale = np.asarray(material["scale"], dtype=np.float64)[:nplanes].copy()
    bias = np.asarray(material["bias"], dtype=np.float64)[:nplanes].copy()
    lrgb = info["colorspace"] == "lrgb"
    if lrgb:
        scale[:3], bias[:3] = 1.0, 0.0
    t = planes[..., :nplanes].astype(np.float32) / 255.0
    folded = (scale[:, None] * weights).astype(np.float32)
    shift = (base - (bias * scale) @ weights).astype(np.float32)
    rgb = t @ folded + shift
    if lrgb:
        rgb *= t[..., :3]
    return np.rint(np.clip(rgb, 0.0, 1.0) * 255.0).astype(np.uint8)


def _fit(width: int, height: int, max_side: int) -> tuple[int, int]:
    k = min(1.0, max_side / max(width, height))
    return max(1, round(width * k)), max(1, round(height * k))


def _read_reduced(summary: BundleSummary, name: str, size: tuple[int, int]) -> np.ndarray:
    rel = name
    if name.endswith(".dzi"):
        # Level 0 of a onetile pyramid is one tile holding the whole image.
        fmt = summary.dzi["format"] if summary.dzi else "jpg"
        rel = f"{name[:-4]}_files/0/0_0.{fmt}"
    # Opened as check_bundle opened it: a regular file of the bundle, no link followed.
    with open_file(summary.folder, rel, what="plane image") as handle, Image.open(handle) as image:
        image.draft("RGB", (size[0], size[1]))
        image = image.convert("RGB")
        pixels = np.asarray(image.resize(size, Image.Resampling.BOX))
    # A WebP or AVIF plane image is greyscale and holds one plane (formats.bundle.plane_images).
    return pixels if summary.format == "jpg" else pixels[..., :1]


def render_preview(summary: BundleSummary, light=THUMBNAIL_LIGHT, *, max_side: int = 320) -> np.ndarray:
    """Render a bundle at reduced size, at most ``max_side`` pixels on its longer side.

    The planes are box-filtered before relighting, which is exact for every type but lrgb (a
    product) up to clamping; a thumbnail needs no more.

    Parameters
    ----------
    summary : BundleSummary
        From :func:`publish.bundle.check_bundle`.
    light : array_like of shape (3,), optional
        Light direction (normalised here); a raking light from the upper left by default.
    max_side : int, optional

    Returns
    -------
    ndarray of shape (h, w, 3), uint8
    """
    if isinstance(max_side, bool) or int(max_side) != max_side or max_side < 1:
        raise ValueError(f"max_side must be a positive integer, got {max_side!r}")
    size = _fit(summary.width, summary.height, int(max_side))
    planes = np.concatenate([_read_reduced(summary, name, size) for name in summary.planes], axis=2)
    return relight(summary.info, planes, light)
