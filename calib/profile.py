"""Versioned dome profiles: LED index -> light direction, 3D position and intensity gain.

A profile file is one JSON document that keeps every calibration of a dome; a new calibration
is *appended* as the next version and the older versions are kept unchanged (the file is
rewritten through a temporary file and a rename, so a reader never sees half a file, and a file
that does not parse is never replaced). The format is described in ``docs/dome-profile.md``.

Examples
--------
>>> import tempfile, pathlib
>>> import numpy as np
>>> path = pathlib.Path(tempfile.mkdtemp()) / "dome.json"
>>> first = DomeProfile(leds=[1, 2], directions=[[0, 0, 1], [0.6, 0, 0.8]], dome_diameter_mm=500.0)
>>> add_profile_version(path, first, label="lab dome").version
1
>>> second = DomeProfile(leds=[1, 2], directions=[[0, 0.01, 1], [0.6, 0, 0.8]], gains=[1.0, 0.9])
>>> add_profile_version(path, second).version
2
>>> profile = read_profile(path)
>>> profile.version, profile.leds.tolist(), profile.gains.tolist(), profile_versions(path)
(2, [1, 2], [1.0, 0.9], [1, 2])
>>> read_profile(path, version=1).direction(2).tolist()
[0.6, 0.0, 0.8]
"""

from __future__ import annotations

import datetime as _dt
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from calib.errors import CalibrationFileError
from formats.durable import write_json
from formats.jsonfile import read_json

FORMAT = "rtiflow-dome-profile"
FORMAT_VERSION = 1


@dataclass(frozen=True)
class DomeProfile:
    """One version of a dome's light calibration.

    Attributes
    ----------
    leds : ndarray of int, shape (N,)
        LED indices (as the dome firmware numbers them).
    directions : ndarray of shape (N, 3)
        Unit directions from the image centre toward each LED, dome frame.
    positions_mm : ndarray of shape (N, 3) or None
        3D LED positions in mm (NaN rows where unknown), or None.
    gains : ndarray of shape (N,)
        Relative intensity of each LED (1 = typical); divide a frame by its LED's gain.
    dome_diameter_mm : float or None
    version : int or None
        Assigned when the profile is added to a file.
    created : str or None
        ISO 8601 time the version was added.
    source : str
        Where the calibration came from (a capture folder, "design", ...).
    notes : str
    residuals : dict
        Summary figures of the calibration (e.g. ``mean_spread_deg``).
    spread_deg, position_residual_mm : ndarray of shape (N,) or None
        Per-LED residuals: angle between spheres, RMS ray distance to the position.
    """

    leds: np.ndarray
    directions: np.ndarray
    positions_mm: np.ndarray | None = None
    gains: np.ndarray | None = None
    dome_diameter_mm: float | None = None
    version: int | None = None
    created: str | None = None
    source: str = ""
    notes: str = ""
    residuals: dict = field(default_factory=dict)
    spread_deg: np.ndarray | None = None
    position_residual_mm: np.ndarray | None = None

    def __post_init__(self):
        leds = np.asarray(self.leds)
        if leds.ndim != 1 or len(leds) == 0 or not np.issubdtype(leds.dtype, np.integer):
            raise ValueError("leds must be a non-empty list of integers")
        if len(set(leds.tolist())) != len(leds):
            raise ValueError("leds must not repeat an index")
        directions = np.asarray(self.directions, np.float64)
        if directions.shape != (len(leds), 3):
            raise ValueError(f"directions must have shape ({len(leds)}, 3), not {directions.shape}")
        norms = np.linalg.norm(directions, axis=1)
        if not np.all(np.isfinite(directions)) or np.any(norms < 1e-9):
            raise ValueError("directions must be finite and non-zero")
        gains = np.ones(len(leds)) if self.gains is None else np.asarray(self.gains, np.float64)
        if gains.shape != (len(leds),) or not np.all(np.isfinite(gains)) or np.any(gains <= 0):
            raise ValueError(f"gains must be {len(leds)} positive numbers")
        positions = None if self.positions_mm is None else np.asarray(self.positions_mm, np.float64)
        if positions is not None and positions.shape != (len(leds), 3):
            raise ValueError(f"positions_mm must have shape ({len(leds)}, 3), not {positions.shape}")
        for name in ("spread_deg", "position_residual_mm"):
            value = getattr(self, name)
            if value is not None:
                value = np.asarray(value, np.float64)
                if value.shape != (len(leds),):
                    raise ValueError(f"{name} must have {len(leds)} values")
                object.__setattr__(self, name, value)
        object.__setattr__(self, "leds", leds.astype(np.int64))
        object.__setattr__(self, "directions", directions / norms[:, None])
        object.__setattr__(self, "gains", gains)
        object.__setattr__(self, "positions_mm", positions)

    def __len__(self) -> int:
        return len(self.leds)

    def index_of(self, led: int) -> int:
        """Return the row of LED ``led``; KeyError when the profile has no such LED."""
        rows = np.nonzero(self.leds == int(led))[0]
        if len(rows) == 0:
            raise KeyError(f"LED {led} is not in the dome profile")
        return int(rows[0])

    def direction(self, led: int) -> np.ndarray:
        """Return the unit direction of LED ``led``."""
        return self.directions[self.index_of(led)]


def _clean(value):
    if value is None:
        return None
    value = float(value)
    return round(value, 9) if np.isfinite(value) else None


def _row(values):
    if values is None or not np.all(np.isfinite(values)):
        return None
    return [round(float(v), 9) for v in values]


def _to_json(profile: DomeProfile) -> dict:
    leds = []
    for i, led in enumerate(profile.leds):
        leds.append({
            "index": int(led),
            "direction": _row(profile.directions[i]),
            "position_mm": None if profile.positions_mm is None else _row(profile.positions_mm[i]),
            "gain": _clean(profile.gains[i]),
            "spread_deg": None if profile.spread_deg is None else _clean(profile.spread_deg[i]),
            "position_residual_mm": None if profile.position_residual_mm is None else _clean(profile.position_residual_mm[i]),
        })
    return {
        "version": profile.version,
        "created": profile.created,
        "source": profile.source,
        "notes": profile.notes,
        "dome_diameter_mm": _clean(profile.dome_diameter_mm),
        "residuals": {k: _clean(v) if isinstance(v, (int, float)) else v for k, v in profile.residuals.items()},
        "leds": leds,
    }


def _vector(item, key, source, where):
    value = item.get(key)
    if value is None:
        return None
    if not (isinstance(value, list) and len(value) == 3 and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
        raise CalibrationFileError(f"{source}: {where}.{key} must be a list of 3 numbers")
    return [float(v) for v in value]


def _from_json(entry, source) -> DomeProfile:
    where = f"version {entry.get('version')}"
    items = entry.get("leds")
    if not isinstance(items, list) or not items:
        raise CalibrationFileError(f"{source}: {where} has no 'leds' list")
    leds, directions, positions, gains, spreads, residuals = [], [], [], [], [], []
    for k, item in enumerate(items):
        spot = f"{where} leds[{k}]"
        if not isinstance(item, dict) or not isinstance(item.get("index"), int) or isinstance(item.get("index"), bool):
            raise CalibrationFileError(f"{source}: {spot} needs an integer 'index'")
        direction = _vector(item, "direction", source, spot)
        if direction is None:
            raise CalibrationFileError(f"{source}: {spot} needs a 'direction'")
        leds.append(item["index"])
        directions.append(direction)
        position = _vector(item, "position_mm", source, spot)
        positions.append(position if position is not None else [np.nan] * 3)
        gain = item.get("gain", 1.0)
        gains.append(1.0 if gain is None else gain)
        spreads.append(np.nan if item.get("spread_deg") is None else item["spread_deg"])
        residuals.append(np.nan if item.get("position_residual_mm") is None else item["position_residual_mm"])
    positions = np.asarray(positions, float)
    try:
        return DomeProfile(
            leds=np.asarray(leds, np.int64),
            directions=directions,
            positions_mm=None if np.all(np.isnan(positions)) else positions,
            gains=np.asarray(gains, float),
            dome_diameter_mm=entry.get("dome_diameter_mm"),
            version=entry.get("version"),
            created=entry.get("created"),
            source=str(entry.get("source") or ""),
            notes=str(entry.get("notes") or ""),
            residuals=dict(entry.get("residuals") or {}),
            spread_deg=np.asarray(spreads, float),
            position_residual_mm=np.asarray(residuals, float),
        )
    except (ValueError, TypeError) as exc:
        raise CalibrationFileError(f"{source}: {where}: {exc}") from None


def _load(path: Path) -> dict:
    document = read_json(path, error=CalibrationFileError, what="dome profile")
    if document.get("format") != FORMAT:
        raise CalibrationFileError(f"{path}: not a dome profile (expected \"format\": \"{FORMAT}\")")
    if document.get("format_version") != FORMAT_VERSION:
        raise CalibrationFileError(f"{path}: unsupported profile format_version {document.get('format_version')!r}")
    versions = document.get("versions")
    if not isinstance(versions, list) or not versions:
        raise CalibrationFileError(f"{path}: the profile has no versions")
    numbers = [v.get("version") if isinstance(v, dict) else None for v in versions]
    if any(not isinstance(n, int) or isinstance(n, bool) for n in numbers) or len(set(numbers)) != len(numbers):
        raise CalibrationFileError(f"{path}: every version needs a distinct integer 'version'")
    return document


def profile_versions(path: str | os.PathLike) -> list[int]:
    """Return the version numbers stored in a profile file, oldest first."""
    return sorted(v["version"] for v in _load(Path(path))["versions"])


def read_profile(path: str | os.PathLike, *, version: int | None = None) -> DomeProfile:
    """Read one version of a dome profile (the latest by default).

    Raises
    ------
    CalibrationFileError
        When the file is not a valid profile, or has no such version.
    """
    path = Path(path)
    document = _load(path)
    versions = {v["version"]: v for v in document["versions"]}
    number = max(versions) if version is None else int(version)
    if number not in versions:
        raise CalibrationFileError(f"{path}: no version {number} (versions: {sorted(versions)})")
    return _from_json(versions[number], str(path))


def add_profile_version(path: str | os.PathLike, profile: DomeProfile, *, label: str | None = None) -> DomeProfile:
    """Append ``profile`` to a profile file as its next version; return it with its number.

    The file is created when missing. Older versions are kept as they are; an existing file that
    does not parse is left untouched and raises :class:`CalibrationFileError`.
    """
    path = Path(path)
    if path.exists():
        document = _load(path)
    else:
        document = {"format": FORMAT, "format_version": FORMAT_VERSION, "dome": label or "", "versions": []}
    if label is not None:
        document["dome"] = label
    number = max((v["version"] for v in document["versions"]), default=0) + 1
    created = profile.created or _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    added = replace(profile, version=number, created=created)
    document["versions"].append(_to_json(added))
    write_json(path, document)
    return added


def profile_from_calibration(cal, leds, *, dome_diameter_mm: float | None = None, gains=None, source: str = "", notes: str = "") -> DomeProfile:
    """Build a profile version from a :class:`calib.calibrate.Calibration` (valid frames only).

    Parameters
    ----------
    cal : Calibration
    leds : sequence of int
        The LED index of each frame of ``cal`` (see :func:`calib.io.led_indices`).
    dome_diameter_mm : float, optional
    gains : sequence of float, optional
        Per-frame gains (default 1).
    source, notes : str
    """
    leds = np.asarray(leds, np.int64)
    if len(leds) != len(cal.names):
        raise ValueError(f"leds ({len(leds)}) must give one index per frame ({len(cal.names)})")
    keep = cal.valid
    positions = cal.positions_mm
    residual_mm = None
    if positions is not None:
        residual_mm = cal.position_residuals * cal.pixel_size_mm
    gains = np.ones(len(leds)) if gains is None else np.asarray(gains, np.float64)
    summary = {}
    spreads = cal.spread_deg[keep]
    if len(cal.spheres) > 1 and np.isfinite(spreads).any():
        summary["mean_spread_deg"] = float(np.nanmean(spreads))
        summary["max_spread_deg"] = float(np.nanmax(spreads))
    if residual_mm is not None and np.isfinite(residual_mm[keep]).any():
        summary["mean_position_residual_mm"] = float(np.nanmean(residual_mm[keep]))
    summary["lights"] = int(keep.sum())
    summary["rejected"] = int((~keep).sum())
    return DomeProfile(
        leds=leds[keep],
        directions=cal.directions[keep],
        positions_mm=None if positions is None else positions[keep],
        gains=gains[keep],
        dome_diameter_mm=dome_diameter_mm,
        source=source,
        notes=notes,
        residuals=summary,
        spread_deg=cal.spread_deg[keep],
        position_residual_mm=None if residual_mm is None else residual_mm[keep],
    )
