"""What a calibration leaves for people and programs: the calib.json document and a contact sheet.

``calib.json`` (``format: "rtiflow-calib"``, ``format_version: 2``) holds the camera model, the
spheres (centre, radius, ellipse, edge-fit RMS, how they were found), per frame the light
direction, where it came from, the spread between spheres, the 3D position and its residual,
and per sphere the highlight (position, peak, saturated; the spot's centroid and the lobe's
roughness when a glossy lobe was fitted) or why there is none, and both cues of the light
(``cues``: the highlight's and the shading's direction with their standard errors, and the
combined one's); and the list of rejected frames with the reason. Image points are
``[x, y]`` pixels, x to the right and y down from the top-left corner (``center_xy``,
``highlight_xy``), as ``rtiflow calibrate --sphere X,Y,R`` takes them; version 1 files gave
``(row, col)`` (``center_rc``): :func:`calib.io.read_calib_document` reads both. Lengths in
pixels are image pixels; positions are in object-plane pixels, and in mm when the pixel size is
known.

The contact sheet shows every frame's sphere crops side by side, brightened, with the fitted
silhouette in green and the highlight marked by a red cross, or a red X and the reason when a
frame gave no highlight, so a person checks a calibration at a glance.

Examples
--------
>>> import numpy as np
>>> rows, cols = np.mgrid[0:90, 0:120]
>>> def frame(r, c):
...     disc = (rows - 45) ** 2 + (cols - 60) ** 2 < 30**2
...     return np.where(disc, 0.02, 0.5) + 0.9 * np.exp(-((rows - r) ** 2 + (cols - c) ** 2) / 3.0)
>>> frames = [frame(40, 66), frame(50, 52), frame(38, 55), np.full((90, 120), 0.01)]
>>> cal = calibrate(frames, spheres=[(45, 60, 30)])
>>> document = calibration_document(cal)
>>> document["format"], len(document["lights"]), [r["name"] for r in document["rejected"]]
('rtiflow-calib', 4, ['frame-003'])
>>> contact_sheet(cal).shape[2]
3
"""

from __future__ import annotations

import datetime as _dt
import textwrap

import numpy as np

from calib import _cv
from calib.calibrate import calibrate  # noqa: F401 (doctest)
from calib.result import THUMBNAIL, Calibration

#: The version of calib.json written (1: points as (row, col); 2: as [x, y], and the cues).
FORMAT_VERSION = 2

GREEN = (60, 220, 60)
RED = (255, 50, 50)
WHITE = (235, 235, 235)
CAPTION = 42


def _num(value, digits: int = 6):
    """A JSON-safe number: None for NaN/inf, rounded floats."""
    if value is None:
        return None
    value = float(value)
    return round(value, digits) if np.isfinite(value) else None


def _vec(values, digits: int = 6):
    if values is None:
        return None
    values = np.asarray(values, float)
    if not np.all(np.isfinite(values)):
        return None
    return [round(float(v), digits) for v in values]


def _xy(point_rc, digits: int = 3):
    """An image point ``(row, col)`` as ``[x, y]``."""
    values = _vec(point_rc, digits)
    return None if values is None else [values[1], values[0]]


def _cue(direction, sigma):
    values = _vec(direction)
    if values is None or sigma is None or not np.isfinite(sigma):
        return None
    return {"direction": values, "sigma_deg": _num(sigma, 4)}


def spread_verdict(summary: dict, sources) -> str | None:
    """Say whether the spheres' agreement is good, and what to do when it is not.

    Parameters
    ----------
    summary : dict
        The ``summary`` of a calib.json document.
    sources : sequence of str
        The frames' ``direction_source``.

    Examples
    --------
    >>> spread_verdict({"mean_spread_deg": 0.2, "spheres": 2}, ["mean"])
    'spheres agree to 0.200 deg mean: good'
    >>> spread_verdict({"mean_spread_deg": 7.585, "spheres": 2, "mean_position_residual_px": 0.4}, ["position"]).split(": ")[1]
    'near lights seen from two places, as expected; their rays meet within 0.40 px (mean)'
    """
    spread = summary.get("mean_spread_deg")
    if spread is None:
        return None
    residual = summary.get("mean_position_residual_px")
    if "position" in set(sources) and residual is not None:
        good = residual < 2.0
        return (f"spheres see the lights {spread:.3f} deg apart (mean): near lights seen from two places, as expected; "
                f"their rays meet within {residual:.2f} px (mean): "
                + ("good" if good else "poor - check the sphere outlines on the contact sheet, give them with "
                   "--sphere X,Y,R if they are off, and give the lens (--focal-mm, --sensor-width-mm)"))
    if spread < 0.5:
        return f"spheres agree to {spread:.3f} deg mean: good"
    if spread < 2.0:
        return (f"spheres agree to {spread:.3f} deg mean: fair - check the sphere outlines on the contact sheet; "
                "if the lights are near (a dome), give --image-width-mm so their positions are triangulated")
    return (f"spheres agree to {spread:.3f} deg mean: poor - a sphere outline or highlight is off (see the contact "
            "sheet; give the spheres with --sphere X,Y,R), or the lights are near: give --image-width-mm and the lens "
            "(--focal-mm, --sensor-width-mm) so positions are triangulated")


def _angles(direction) -> tuple[float, float] | None:
    """Azimuth (degrees, counter-clockwise from image right) and elevation of a direction."""
    if direction is None or not np.all(np.isfinite(direction)):
        return None
    x, y, z = direction
    return float(np.degrees(np.arctan2(y, x))), float(np.degrees(np.arcsin(np.clip(z, -1, 1))))


def calibration_document(cal: Calibration, *, source: str | None = None, lp_name: str | None = None) -> dict:
    """Return the calib.json document of a calibration (JSON-ready: no NaN)."""
    spheres = []
    for sphere, geometry in zip(cal.spheres, cal.geometries):
        entry = {
            "center_xy": _xy(sphere.center),
            "radius_px": _num(sphere.radius, 3),
            "edge_rms_px": _num(sphere.rms, 4),
            "edge_points": int(len(sphere.edge_points)),
            "source": sphere.source,
            "center_3d_px": _vec(geometry.center, 3),
            "radius_3d_px": _num(geometry.radius, 3),
        }
        if sphere.ellipse is not None:
            e = sphere.ellipse
            entry["ellipse"] = {"center_xy": _xy(e.center), "axes_px": _vec(e.axes, 3),
                                "angle_deg": _num(np.degrees(e.angle), 3), "rms_px": _num(e.rms, 4)}
        spheres.append(entry)
    lights = []
    positions_mm = cal.positions_mm
    for i, name in enumerate(cal.names):
        per_sphere = []
        for s, found in enumerate(cal.highlights[i]):
            if found:
                item = {
                    "highlight_xy": _xy(found.position), "peak": _num(found.peak, 4),
                    "saturated": bool(found.saturated), "area_px": int(found.area),
                    "sigma_px": _num(found.sigma, 4), "radius_fraction": _num(found.radius_fraction, 4),
                    "direction": _vec(cal.sphere_directions[s, i]),
                    "reflection_point_px": _vec(cal.reflection_points[s, i], 3),
                }
                if found.centroid is not None:
                    item["centroid_xy"], item["roughness"] = _xy(found.centroid), _num(found.roughness, 4)
                if cal.cues is not None:
                    c = cal.cues
                    item["cues"] = {
                        "highlight": _cue(c.highlight[s, i], c.highlight_sigma_deg[s, i]),
                        "shading": _cue(c.shading[s, i], c.shading_sigma_deg[s, i]),
                        "sigma_deg": _num(c.sigma_deg[s, i], 4),
                    }
                per_sphere.append(item)
            else:
                per_sphere.append({"failed": found.reason})
        entry = {
            "name": name,
            "valid": bool(cal.valid[i]),
            "direction": _vec(cal.directions[i]),
            "direction_source": cal.direction_sources[i],
            "spread_deg": _num(cal.spread_deg[i], 4),
            "spheres": per_sphere,
        }
        angles = _angles(cal.directions[i])
        if angles:
            entry["azimuth_deg"], entry["elevation_deg"] = round(angles[0], 3), round(angles[1], 3)
        if cal.positions is not None:
            entry["position_px"] = _vec(cal.positions[i], 3)
            entry["position_residual_px"] = _num(cal.position_residuals[i], 4)
            entry["ray_angle_deg"] = _num(cal.ray_angles_deg[i], 3)
            if positions_mm is not None:
                entry["position_mm"] = _vec(positions_mm[i], 3)
        if name in cal.rejected:
            entry["rejected"] = cal.rejected[name]
        lights.append(entry)
    valid = cal.valid
    spreads = cal.spread_deg[valid & np.isfinite(cal.spread_deg)]
    summary = {
        "frames": len(cal.names),
        "valid": int(valid.sum()),
        "spheres": len(cal.spheres),
        "mean_spread_deg": _num(spreads.mean(), 4) if len(spreads) and len(cal.spheres) > 1 else None,
        "max_spread_deg": _num(spreads.max(), 4) if len(spreads) and len(cal.spheres) > 1 else None,
    }
    if cal.position_residuals is not None:
        residuals = cal.position_residuals[np.isfinite(cal.position_residuals)]
        summary["mean_position_residual_px"] = _num(residuals.mean(), 4) if len(residuals) else None
    return {
        "format": "rtiflow-calib",
        "format_version": FORMAT_VERSION,
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "source": source,
        "lp": lp_name,
        "image_size": [int(cal.image_shape[1]), int(cal.image_shape[0])],
        "camera": cal.camera.to_json(),
        "pixel_size_mm": cal.pixel_size_mm,
        "spheres": spheres,
        "lights": lights,
        "rejected": [{"name": n, "reason": r} for n, r in cal.rejected.items()],
        "warnings": list(cal.warnings),
        "summary": summary,
    }


def _to_thumb(point, thumb) -> tuple[float, float]:
    return tuple((p - o + 0.5) * thumb.scale - 0.5 for p, o in zip(point, thumb.origin))


def contact_sheet(cal: Calibration, *, width: int = 1600) -> np.ndarray:
    """Return the contact sheet: one tile per frame with its sphere crops, RGB uint8."""
    n_s = len(cal.spheres)
    tile_w = n_s * (THUMBNAIL + 4) + 4
    tile_h = THUMBNAIL + CAPTION + 6
    columns = max(1, min(len(cal.names), width // tile_w))
    rows = int(np.ceil(len(cal.names) / columns))
    sheet = np.full((rows * tile_h, columns * tile_w, 3), 24, np.uint8)
    for i, name in enumerate(cal.names):
        top, left = (i // columns) * tile_h, (i % columns) * tile_w
        for s, thumb in enumerate(cal.thumbnails[i]):
            x0 = left + 4 + s * (THUMBNAIL + 4)
            h, w = thumb.image.shape
            tile = np.repeat(thumb.image[:, :, None], 3, axis=2).copy()
            sphere = cal.spheres[s]
            if sphere.ellipse is not None:
                axes, angle = (sphere.ellipse.axes[0] * thumb.scale, sphere.ellipse.axes[1] * thumb.scale), sphere.ellipse.angle
            else:
                axes, angle = (sphere.radius * thumb.scale,) * 2, 0.0
            _cv.draw_ellipse(tile, _to_thumb(sphere.center, thumb), axes, angle, GREEN, 1)
            found = cal.highlights[i][s]
            if found:
                _cv.draw_cross(tile, _to_thumb(found.position, thumb), 9, RED, 1)
            else:
                _cv.draw_line(tile, (4, 4), (h - 5, w - 5), RED, 2)
                _cv.draw_line(tile, (4, w - 5), (h - 5, 4), RED, 2)
            sheet[top + 4 : top + 4 + h, x0 : x0 + w] = tile
        caption = name if len(name) <= 26 else "..." + name[-23:]
        _cv.put_text(sheet, caption, (top + THUMBNAIL + 17, left + 4), WHITE, 0.38)
        if cal.valid[i]:
            az, el = _angles(cal.directions[i])
            _cv.put_text(sheet, f"az {az:6.1f}  el {el:5.1f}", (top + THUMBNAIL + 31, left + 4), GREEN, 0.36)
        else:
            reason = textwrap.wrap(cal.rejected.get(name, "rejected"), 34 * n_s, max_lines=2, placeholder="...")
            for k, line in enumerate(reason):
                _cv.put_text(sheet, line, (top + THUMBNAIL + 31 + 12 * k, left + 4), RED, 0.32)
    return sheet


def contact_sheet_png(cal: Calibration) -> bytes:
    """Return the contact sheet encoded as PNG."""
    return _cv.encode_png(contact_sheet(cal))
