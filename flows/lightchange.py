"""How far the lights moved between two calibrations: the angle between old and new directions.

A recalibration replaces the light directions of a capture (``lights.lp``) or adds a version to
a dome profile; :func:`light_change` says by how much, light by light, so the operator can tell
a routine refresh (tenths of a degree) from a dome that was knocked or a calibration that went
wrong (degrees). Lights are matched by name: the image file name in a capture, the LED index in
a profile; lights only one side has are counted, not compared.

Examples
--------
>>> old = {"led-001.png": [0.0, 0.0, 1.0], "led-002.png": [1.0, 0.0, 1.0]}
>>> new = {"led-001.png": [0.0, 0.01745, 0.99985], "led-002.png": [1.0, 0.0, 1.0]}
>>> change = light_change(old, new)
>>> round(change.mean_deg, 2), round(change.max_deg, 2), change.worst
(0.5, 1.0, 'led-001.png')
>>> describe(change)
'lights moved 0.50 deg mean, 1.00 deg max (led-001.png), over 2 lights'
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

__all__ = ["LightChange", "angles_deg", "describe", "light_change", "lp_lights", "profile_lights"]


@dataclass(frozen=True)
class LightChange:
    """The angular change between two sets of light directions.

    Attributes
    ----------
    count : int
        Lights in both sets (compared).
    mean_deg, max_deg : float
        Mean and largest angle between a light's old and new direction, in degrees.
    worst : str
        The name of the light that moved most.
    only_old, only_new : int
        Lights that only the old, or only the new, set has.
    """

    count: int
    mean_deg: float
    max_deg: float
    worst: str
    only_old: int = 0
    only_new: int = 0

    def as_dict(self) -> dict:
        """The fields, ready for JSON."""
        return asdict(self)


def angles_deg(old, new) -> np.ndarray:
    """Angles in degrees between matching rows of two (N, 3) arrays of directions (any length).

    Computed as ``atan2(|u × v|, u · v)``, exact for small angles (``arccos`` of the dot
    product loses them below about 0.01°).

    Examples
    --------
    >>> angles_deg([[0, 0, 1], [1, 0, 0]], [[0, 0, 2], [0, 1, 0]]).round(6).tolist()
    [0.0, 90.0]
    """
    u = np.asarray(old, dtype=np.float64)
    v = np.asarray(new, dtype=np.float64)
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    v = v / np.linalg.norm(v, axis=-1, keepdims=True)
    cross = np.linalg.norm(np.cross(u, v), axis=-1)
    return np.degrees(np.arctan2(cross, np.sum(u * v, axis=-1)))


def light_change(old: dict, new: dict) -> LightChange | None:
    """Compare two ``{name: direction}`` mappings; None when they share no light.

    Parameters
    ----------
    old, new : dict of str to array_like of shape (3,)
        Light directions (unit or not) by name.

    Returns
    -------
    LightChange or None
    """
    common = [name for name in new if name in old]
    only_old = sum(1 for name in old if name not in new)
    only_new = len(new) - len(common)
    if not common:
        return None
    angles = angles_deg([old[n] for n in common], [new[n] for n in common])
    worst = int(np.argmax(angles))
    return LightChange(count=len(common), mean_deg=float(angles.mean()), max_deg=float(angles[worst]),
                       worst=str(common[worst]), only_old=only_old, only_new=only_new)


def describe(change: LightChange | None) -> str:
    """One line for the operator: mean and largest change, and the light that moved most.

    Examples
    --------
    >>> describe(None)
    'lights moved: no earlier lights to compare with'
    >>> describe(LightChange(40, 0.2, 0.9, "LED 7", only_old=2))
    'lights moved 0.20 deg mean, 0.90 deg max (LED 7), over 40 lights (2 only in the old lights)'
    """
    if change is None:
        return "lights moved: no earlier lights to compare with"
    line = (f"lights moved {change.mean_deg:.2f} deg mean, {change.max_deg:.2f} deg max ({change.worst}), "
            f"over {change.count} lights")
    notes = []
    if change.only_old:
        notes.append(f"{change.only_old} only in the old lights")
    if change.only_new:
        notes.append(f"{change.only_new} only in the new lights")
    return line + (f" ({', '.join(notes)})" if notes else "")


def lp_lights(path) -> dict:
    """``{image file name: direction}`` of an ``.lp`` file; empty when the file does not exist.

    Examples
    --------
    >>> import tempfile
    >>> path = Path(tempfile.mkdtemp()) / "lights.lp"
    >>> _ = path.write_text("1\\ndeveloped/led-001.png 0 0 1\\n")
    >>> lp_lights(path)
    {'led-001.png': [0.0, 0.0, 1.0]}
    >>> lp_lights(path.parent / "none.lp")
    {}
    """
    from formats.lp import read_lp

    path = Path(path)
    if not path.is_file():
        return {}
    lights = read_lp(path)
    return {Path(name).name: [float(v) for v in d] for name, d in zip(lights.names, lights.directions)}


def profile_lights(profile, version: int | None = None) -> dict:
    """``{"LED n": direction}`` of a dome profile's version (default: the latest); empty when the
    file does not exist."""
    if not Path(profile).is_file():
        return {}
    from calib.profile import read_profile

    read = read_profile(profile, version=version)
    return {f"LED {int(led)}": [float(v) for v in d] for led, d in zip(read.leds, read.directions)}
