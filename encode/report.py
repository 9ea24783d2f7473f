"""The quality report of a bundle: ``quality.json`` and a one-glance PNG.

The PNG shows, left, every light on a polar plot of its direction (centre = zenith, rings every
30° of elevation, +x to the right, +y up as in the dome frame), coloured by PSNR, held-out lights
drawn as squares, the worst one ringed; right, the error image of the worst light. It is drawn
with OpenCV only.

Examples
--------
>>> import numpy as np
>>> result = {"bundle": {"type": "ptm", "colorspace": "rgb", "nplanes": 18, "width": 4, "height": 4},
...           "lights": [{"index": 0, "name": "a.jpg", "light": [0, 0, 1], "held_out": False,
...                       "psnr": 31.0, "ssim": 0.95, "mae": 2.0}],
...           "in_sample": None, "held_out": None, "worst": 0, "kernel": None}
>>> draw_report(result, worst_error=np.zeros((4, 4))).shape
(720, 1280, 3)
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np

from encode.errors import EncodeError
from encode.render import render, to_uint8
from formats.durable import write_bytes

__all__ = ["error_map", "draw_report", "write_report", "write_quality_json", "quality_table"]

WIDTH, HEIGHT = 1280, 720
FONT = cv2.FONT_HERSHEY_SIMPLEX
INK = (30, 30, 30)
GREY = (150, 150, 150)
WORST = (220, 30, 30)
DISC_CENTRE, DISC_RADIUS = (330, 405), 240
ERROR_BOX = (760, 130, 480, 470)  # x, y, width, height


def error_map(bundle, image, light, *, rbf_kernel: str = "sigma") -> np.ndarray:
    """Return ``|render − image|`` averaged over channels, (H, W) float32 in 8-bit levels.

    The render is clamped and rounded to 8 bits, as a viewer shows it.

    Examples
    --------
    >>> from encode.bundle import Bundle, BundleInfo
    >>> info = BundleInfo(type="ptm", colorspace="rgb", width=2, height=1, nplanes=9,
    ...                   scale=np.ones(9), bias=np.zeros(9), lights=np.zeros((0, 3)))
    >>> b = Bundle(info, np.zeros((1, 2, 9), np.uint8))
    >>> error_map(b, np.full((1, 2, 3), 6.0), [0, 0, 1]).tolist()
    [[6.0, 6.0]]
    """
    shown = to_uint8(render(bundle, light, rbf_kernel=rbf_kernel)).astype(np.float32)
    reference = np.asarray(image, dtype=np.float32)
    if reference.shape != shown.shape:
        raise ValueError(f"image must have shape {shown.shape}, got {reference.shape}")
    return np.abs(shown - reference).mean(axis=2)


def _colour(values: np.ndarray, cmap: int) -> np.ndarray:
    """Map values in [0, 1] to RGB with an OpenCV colormap; returns (..., 3) uint8."""
    v = np.clip(np.nan_to_num(np.asarray(values, float)), 0, 1)
    q = np.rint(v * 255).astype(np.uint8).reshape(-1, 1)
    rgb = cv2.applyColorMap(q, cmap)[:, 0, ::-1]
    return rgb.reshape(*np.shape(values), 3)


def _text(canvas, text, org, *, scale=0.5, colour=INK, thickness=1, centre=False, right=False):
    (w, h), _ = cv2.getTextSize(text, FONT, scale, thickness)
    x, y = org
    if centre:
        x -= w // 2
    elif right:
        x -= w
    cv2.putText(canvas, text, (int(x), int(y)), FONT, scale, colour, thickness, cv2.LINE_AA)


def _fmt_db(value) -> str:
    return "inf" if value is None or not math.isfinite(value) else f"{value:.1f}"


def _summary_line(label: str, summary) -> str:
    if not summary:
        return f"{label}: none"
    return (f"{label}: {summary['count']} lights, PSNR mean {_fmt_db(summary['psnr_mean'])} dB "
            f"(min {_fmt_db(summary['psnr_min'])}), SSIM mean {summary['ssim_mean']:.3f} "
            f"(min {summary['ssim_min']:.3f})")


def _disc_position(light) -> tuple[int, int]:
    x, y, z = (float(v) for v in light)
    zenith = math.degrees(math.acos(max(-1.0, min(1.0, z / max(1e-12, math.sqrt(x * x + y * y + z * z))))))
    r = min(zenith, 90.0) / 90.0 * DISC_RADIUS
    az = math.atan2(y, x)
    return (int(round(DISC_CENTRE[0] + r * math.cos(az))), int(round(DISC_CENTRE[1] - r * math.sin(az))))


def _draw_disc(canvas, rows, worst, lo, hi) -> None:
    cx, cy = DISC_CENTRE
    cv2.circle(canvas, DISC_CENTRE, DISC_RADIUS, (245, 245, 245), -1, cv2.LINE_AA)
    for elevation in (60, 30, 0):
        r = int((90 - elevation) / 90 * DISC_RADIUS)
        cv2.circle(canvas, DISC_CENTRE, r, GREY, 1, cv2.LINE_AA)
        # labels on the lower-left diagonal, just outside each ring
        lx, ly = cx - (r + 4) * 0.7071, cy + (r + 4) * 0.7071
        _text(canvas, f"{elevation}", (lx, ly + 12), scale=0.42, colour=GREY, right=True)
    cv2.line(canvas, (cx - DISC_RADIUS, cy), (cx + DISC_RADIUS, cy), GREY, 1, cv2.LINE_AA)
    cv2.line(canvas, (cx, cy - DISC_RADIUS), (cx, cy + DISC_RADIUS), GREY, 1, cv2.LINE_AA)
    _text(canvas, "+x", (cx + DISC_RADIUS + 6, cy + 5), scale=0.5, colour=GREY)
    _text(canvas, "+y", (cx, cy - DISC_RADIUS - 8), scale=0.5, colour=GREY, centre=True)
    _text(canvas, "light directions seen from the camera: +x image right, +y image top;",
          (cx, cy + DISC_RADIUS + 22), scale=0.42, colour=GREY, centre=True)
    _text(canvas, "centre = zenith, rings = elevation 60/30/0 deg (rim = horizon)",
          (cx, cy + DISC_RADIUS + 40), scale=0.42, colour=GREY, centre=True)
    span = max(hi - lo, 1e-9)
    for row in sorted(rows, key=lambda r: r["held_out"]):
        value = row["psnr"] if row["psnr"] is not None and math.isfinite(row["psnr"]) else hi
        colour = tuple(int(c) for c in _colour((value - lo) / span, cv2.COLORMAP_VIRIDIS))
        x, y = _disc_position(row["light"])
        if row["held_out"]:
            cv2.rectangle(canvas, (x - 9, y - 9), (x + 9, y + 9), colour, -1)
            cv2.rectangle(canvas, (x - 9, y - 9), (x + 9, y + 9), INK, 2)
        else:
            cv2.circle(canvas, (x, y), 8, colour, -1, cv2.LINE_AA)
            cv2.circle(canvas, (x, y), 8, INK, 1, cv2.LINE_AA)
        if row["index"] == worst:
            cv2.circle(canvas, (x, y), 16, WORST, 2, cv2.LINE_AA)
            _text(canvas, f"worst #{row['index']}", (x + 18, y - 10), scale=0.45, colour=WORST)


def _draw_colour_bar(canvas, lo, hi) -> None:
    x0, y0, w, h = 640, 170, 22, 490
    ramp = _colour(np.linspace(1, 0, h)[:, None].repeat(w, axis=1), cv2.COLORMAP_VIRIDIS)
    canvas[y0 : y0 + h, x0 : x0 + w] = ramp
    cv2.rectangle(canvas, (x0, y0), (x0 + w, y0 + h), INK, 1)
    _text(canvas, "PSNR (dB)", (x0 + w // 2, y0 - 12), scale=0.5, centre=True)
    for t in np.linspace(0, 1, 5):
        y = int(round(y0 + (1 - t) * (h - 1)))
        cv2.line(canvas, (x0 + w, y), (x0 + w + 5, y), INK, 1)
        _text(canvas, f"{lo + t * (hi - lo):.1f}", (x0 + w + 8, y + 5), scale=0.45)


def _draw_error(canvas, error, row) -> None:
    bx, by, bw, bh = ERROR_BOX
    if row is not None:
        name = f" {row['name']}" if row.get("name") else ""
        light = ", ".join(f"{v:.2f}" for v in row["light"])
        _text(canvas, f"Worst light #{row['index']}{name}  ({'held out' if row['held_out'] else 'in-sample'})",
              (bx, by - 40), scale=0.55, thickness=1)
        _text(canvas, f"light ({light})  PSNR {_fmt_db(row['psnr'])} dB  SSIM {row['ssim']:.3f}",
              (bx, by - 16), scale=0.5)
    if error is None:
        _text(canvas, "(no error image)", (bx + bw // 2, by + bh // 2), scale=0.6, colour=GREY, centre=True)
        return
    err = np.asarray(error, dtype=np.float32)
    top = max(1.0, float(np.percentile(err, 99.5)))
    shown = _colour(err / top, cv2.COLORMAP_INFERNO)
    h, w = err.shape
    zoom = min(bw / w, bh / h)
    size = (max(1, int(w * zoom)), max(1, int(h * zoom)))
    shown = cv2.resize(shown, size, interpolation=cv2.INTER_NEAREST if zoom >= 1 else cv2.INTER_AREA)
    ox, oy = bx + (bw - size[0]) // 2, by + (bh - size[1]) // 2
    canvas[oy : oy + size[1], ox : ox + size[0]] = shown
    cv2.rectangle(canvas, (ox - 1, oy - 1), (ox + size[0], oy + size[1]), INK, 1)
    # horizontal colour bar under the image
    cy = by + bh + 22
    ramp = _colour(np.linspace(0, 1, bw)[None, :].repeat(14, axis=0), cv2.COLORMAP_INFERNO)
    canvas[cy : cy + 14, bx : bx + bw] = ramp
    cv2.rectangle(canvas, (bx, cy), (bx + bw, cy + 14), INK, 1)
    for t in (0.0, 0.5, 1.0):
        x = int(bx + t * (bw - 1))
        label = f"{t * top:.1f}" + ("+" if t == 1.0 else "")
        _text(canvas, label, (x, cy + 32), scale=0.45, centre=True)
    _text(canvas, "|render - photo|, mean of R,G,B (8-bit levels)", (bx + bw // 2, cy + 52),
          scale=0.45, centre=True)


def draw_report(result: dict, *, worst_error=None, title: str | None = None) -> np.ndarray:
    """Draw the quality report of :func:`encode.quality.evaluate_bundle`'s ``result``.

    Parameters
    ----------
    result : dict
        As returned by ``evaluate_bundle``.
    worst_error : ndarray of shape (H, W), optional
        The worst light's error image (:func:`error_map`).
    title : str, optional
        First line; defaults to the bundle's type and size.

    Returns
    -------
    ndarray of shape (720, 1280, 3), uint8 RGB
    """
    canvas = np.full((HEIGHT, WIDTH, 3), 255, np.uint8)
    b = result.get("bundle", {})
    if title is None:
        kernel = f", RBF kernel {result['kernel']}" if result.get("kernel") else ""
        title = (f"rtiflow quality: {b.get('type')}/{b.get('colorspace')}, {b.get('nplanes')} planes, "
                 f"{b.get('width')}x{b.get('height')}{kernel}")
    _text(canvas, title, (24, 34), scale=0.75, thickness=2)
    _text(canvas, _summary_line("In-sample", result.get("in_sample")), (24, 62), scale=0.5)
    _text(canvas, _summary_line("Held out", result.get("held_out")), (24, 84), scale=0.5)
    rows = result.get("lights", [])
    finite = [r["psnr"] for r in rows if r["psnr"] is not None and math.isfinite(r["psnr"])]
    lo, hi = (min(finite), max(finite)) if finite else (0.0, 1.0)
    if hi - lo < 1.0:
        lo, hi = lo - 0.5, hi + 0.5
    _draw_disc(canvas, rows, result.get("worst"), lo, hi)
    _draw_colour_bar(canvas, lo, hi)
    # legend
    lx, ly = 24, 118
    cv2.circle(canvas, (lx + 8, ly), 8, (120, 120, 120), -1, cv2.LINE_AA)
    cv2.circle(canvas, (lx + 8, ly), 8, INK, 1, cv2.LINE_AA)
    _text(canvas, "in-sample light", (lx + 22, ly + 5), scale=0.45)
    cv2.rectangle(canvas, (lx + 150, ly - 9), (lx + 168, ly + 9), (120, 120, 120), -1)
    cv2.rectangle(canvas, (lx + 150, ly - 9), (lx + 168, ly + 9), INK, 2)
    _text(canvas, "held-out light", (lx + 176, ly + 5), scale=0.45)
    cv2.circle(canvas, (lx + 308, ly), 11, WORST, 2, cv2.LINE_AA)
    _text(canvas, "worst", (lx + 324, ly + 5), scale=0.45, colour=WORST)
    worst = next((r for r in rows if r["index"] == result.get("worst")), None)
    _draw_error(canvas, worst_error, worst)
    return canvas


def _atomic_write(path: Path, data: bytes) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_bytes(path, data)
    except OSError as exc:
        raise EncodeError(f"{path}: cannot write: {exc.strerror or exc}") from None


def write_report(path, result: dict, *, worst_error=None, title: str | None = None) -> Path:
    """Draw the report (:func:`draw_report`) and write it as a PNG, atomically; return the path.

    Examples
    --------
    >>> import tempfile
    >>> rows = [{"index": 0, "name": None, "light": [0.3, 0, 0.95], "held_out": True,
    ...          "psnr": 25.0, "ssim": 0.8, "mae": 3.0}]
    >>> path = write_report(Path(tempfile.mkdtemp()) / "quality.png", {"lights": rows, "worst": 0})
    >>> cv2.imread(str(path)).shape
    (720, 1280, 3)
    """
    image = draw_report(result, worst_error=worst_error, title=title)
    ok, data = cv2.imencode(".png", np.ascontiguousarray(image[..., ::-1]))
    if not ok:  # pragma: no cover - OpenCV always encodes an 8-bit RGB image
        raise EncodeError(f"{path}: PNG encoding failed")
    _atomic_write(Path(path), data.tobytes())
    return Path(path)


def _finite_or_none(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite_or_none(v) for v in value]
    return value


def write_quality_json(path, result: dict) -> Path:
    """Write ``result`` as JSON (atomically); infinite PSNR (identical images) becomes null.

    Examples
    --------
    >>> import tempfile, json
    >>> p = write_quality_json(Path(tempfile.mkdtemp()) / "quality.json", {"psnr": float("inf")})
    >>> json.loads(p.read_text())
    {'psnr': None}
    """
    text = json.dumps(_finite_or_none(result), indent=1, allow_nan=False) + "\n"
    _atomic_write(Path(path), text.encode("utf-8"))
    return Path(path)


def quality_table(result: dict, *, limit: int = 12) -> str:
    """Return a short text table: the summaries, then the ``limit`` worst lights.

    Examples
    --------
    >>> rows = [{"index": 0, "name": "a.jpg", "light": [0, 0, 1], "held_out": True,
    ...          "psnr": 30.0, "ssim": 0.9, "mae": 1.5}]
    >>> print(quality_table({"lights": rows, "in_sample": None, "held_out": None}))
    set          lights  PSNR mean   PSNR min  SSIM mean
    in-sample         0          -          -          -
    held out          0          -          -          -
    <BLANKLINE>
    worst lights    #  name                      PSNR    SSIM  held out
                    0  a.jpg                     30.0   0.900  yes
    """
    lines = [f"{'set':<12} {'lights':>6} {'PSNR mean':>10} {'PSNR min':>10} {'SSIM mean':>10}"]
    for label, key in (("in-sample", "in_sample"), ("held out", "held_out")):
        s = result.get(key)
        if s:
            lines.append(f"{label:<12} {s['count']:>6} {_fmt_db(s['psnr_mean']):>10} "
                         f"{_fmt_db(s['psnr_min']):>10} {s['ssim_mean']:>10.3f}")
        else:
            lines.append(f"{label:<12} {0:>6} {'-':>10} {'-':>10} {'-':>10}")
    rows = sorted(result.get("lights", []), key=lambda r: (r["psnr"] if r["psnr"] is not None else math.inf))
    lines.append("")
    lines.append(f"{'worst lights':<12} {'#':>4}  {'name':<22} {'PSNR':>7} {'SSIM':>7}  held out")
    for r in rows[:limit]:
        name = (r.get("name") or "")[:22]
        lines.append(f"{'':<12} {r['index']:>4}  {name:<22} {_fmt_db(r['psnr']):>7} {r['ssim']:>7.3f}  "
                     f"{'yes' if r['held_out'] else 'no'}")
    return "\n".join(lines)
