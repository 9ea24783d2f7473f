"""Reading and writing relight ``.dome`` files (JSON, as relight's ``Dome::toJson`` writes them).

Keys: ``label``, ``notes``, ``imageWidth`` (mm), ``domeDiameter`` (mm), ``verticalOffset`` (mm),
``lightConfiguration`` (``"directional"``, ``"spherical"`` or ``"lights3d"``), ``directions``,
``positionsSphere`` and ``positions3d`` (lists of ``{x, y, z}``, mm for positions) and
``ledAdjust`` (list of ``{r, g, b}`` gains). Frame: origin at the image centre, x right, y to the
image top, z up toward the camera. Unknown keys are ignored on read; arrays that are present
must all have one length.

Examples
--------
>>> import numpy as np
>>> dome = DomeFile(directions=np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8]]), dome_diameter_mm=500.0)
>>> text = format_dome(dome)
>>> back = parse_dome(text)
>>> back.light_configuration, back.directions.tolist(), back.dome_diameter_mm
('directional', [[0.0, 0.0, 1.0], [0.6, 0.0, 0.8]], 500.0)
>>> parse_dome('{"directions": [{"x": 0, "y": 0}]}', source="bad.dome")
Traceback (most recent call last):
...
calib.errors.CalibrationFileError: bad.dome: directions[0] must be an object with numbers x, y, z
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from calib.errors import CalibrationFileError
from formats.durable import write_text
from formats.jsonfile import parse_json

CONFIGURATIONS = ("directional", "spherical", "lights3d")


@dataclass(frozen=True)
class DomeFile:
    """The contents of a ``.dome`` file. Arrays are (N, 3) or None when absent."""

    directions: np.ndarray | None = None
    positions_sphere: np.ndarray | None = None
    positions_3d: np.ndarray | None = None
    led_adjust: np.ndarray | None = None
    label: str = ""
    notes: str = ""
    image_width_mm: float = 0.0
    dome_diameter_mm: float = 0.0
    vertical_offset_mm: float = 0.0
    light_configuration: str = "directional"
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.light_configuration not in CONFIGURATIONS:
            raise ValueError(f"light_configuration must be one of {CONFIGURATIONS}, not {self.light_configuration!r}")
        lengths = {len(a) for a in (self.directions, self.positions_sphere, self.positions_3d, self.led_adjust) if a is not None}
        if len(lengths) > 1:
            raise ValueError(f"the arrays of a dome must have one length, not {sorted(lengths)}")

    def __len__(self) -> int:
        for array in (self.directions, self.positions_sphere, self.positions_3d, self.led_adjust):
            if array is not None:
                return len(array)
        return 0


def _points(document, key, names, source):
    if key not in document or document[key] is None:
        return None
    items = document[key]
    if not isinstance(items, list):
        raise CalibrationFileError(f"{source}: {key} must be a list")
    out = []
    for i, item in enumerate(items):
        if not isinstance(item, dict) or not all(isinstance(item.get(n), (int, float)) and not isinstance(item.get(n), bool) for n in names):
            raise CalibrationFileError(f"{source}: {key}[{i}] must be an object with numbers {', '.join(names)}")
        out.append([float(item[n]) for n in names])
    array = np.asarray(out, np.float64).reshape(-1, len(names))
    if not np.all(np.isfinite(array)):
        raise CalibrationFileError(f"{source}: {key} holds a value that is not finite")
    return array if len(array) else None


def _number(document, key, source) -> float:
    value = document.get(key, 0.0)
    if value is None:
        return 0.0
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not np.isfinite(value):
        raise CalibrationFileError(f"{source}: {key} must be a number, not {value!r}")
    return float(value)


def parse_dome(text: str, *, source: str = "<dome>") -> DomeFile:
    """Parse the JSON text of a ``.dome`` file.

    Raises
    ------
    CalibrationFileError
        On text that is not a JSON object, a bad key value, or arrays of different lengths.
    """
    document = parse_json(text, source=source, error=CalibrationFileError, what=".dome file")
    config = document.get("lightConfiguration", "directional")
    if config not in CONFIGURATIONS:
        raise CalibrationFileError(f"{source}: lightConfiguration must be one of {CONFIGURATIONS}, not {config!r}")
    arrays = {
        "directions": _points(document, "directions", "xyz", source),
        "positions_sphere": _points(document, "positionsSphere", "xyz", source),
        "positions_3d": _points(document, "positions3d", "xyz", source),
        "led_adjust": _points(document, "ledAdjust", "rgb", source),
    }
    if arrays["directions"] is not None and np.any(np.linalg.norm(arrays["directions"], axis=1) < 1e-6):
        raise CalibrationFileError(f"{source}: directions holds a zero vector")
    known = {"label", "notes", "imageWidth", "domeDiameter", "verticalOffset", "lightConfiguration",
             "directions", "positionsSphere", "positions3d", "ledAdjust"}
    try:
        return DomeFile(
            **arrays,
            label=str(document.get("label", "")),
            notes=str(document.get("notes", "")),
            image_width_mm=_number(document, "imageWidth", source),
            dome_diameter_mm=_number(document, "domeDiameter", source),
            vertical_offset_mm=_number(document, "verticalOffset", source),
            light_configuration=config,
            extra={k: v for k, v in document.items() if k not in known},
        )
    except ValueError as exc:
        raise CalibrationFileError(f"{source}: {exc}") from None


def format_dome(dome: DomeFile) -> str:
    """Return the indented JSON text of a ``.dome`` file (relight's key names)."""

    def points(array, names):
        return None if array is None else [dict(zip(names, (float(v) for v in row))) for row in np.asarray(array)]

    document = {
        "label": dome.label,
        "notes": dome.notes,
        "imageWidth": dome.image_width_mm,
        "domeDiameter": dome.dome_diameter_mm,
        "verticalOffset": dome.vertical_offset_mm,
        "lightConfiguration": dome.light_configuration,
    }
    for key, array, names in (
        ("directions", dome.directions, "xyz"),
        ("positionsSphere", dome.positions_sphere, "xyz"),
        ("positions3d", dome.positions_3d, "xyz"),
        ("ledAdjust", dome.led_adjust, "rgb"),
    ):
        if array is not None:
            document[key] = points(array, names)
    return json.dumps(document, indent=4) + "\n"


def read_dome(path: str | os.PathLike) -> DomeFile:
    """Read a ``.dome`` file; see :func:`parse_dome`."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise CalibrationFileError(f"{path}: cannot read the dome file ({exc})") from None
    return parse_dome(text, source=str(path))


def write_dome(path: str | os.PathLike, dome: DomeFile) -> None:
    """Write a ``.dome`` file atomically."""
    write_text(path, format_dome(dome))


def spherical_positions(directions, dome_diameter_mm: float, vertical_offset_mm: float = 0.0) -> np.ndarray:
    """Return ``positionsSphere`` for directions: ``(diameter / 2) * dir + (0, 0, offset)``."""
    directions = np.asarray(directions, np.float64)
    directions = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    return directions * (dome_diameter_mm / 2.0) + [0.0, 0.0, vertical_offset_mm]
