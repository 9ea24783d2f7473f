"""How far a simulated session's calibrated lights are from the simulator's ground truth.

A simulated session holds ``simulator.json``: the image size, the simulated camera's spheres and
the LED positions in mm. The true light of a frame, as a sphere calibration sees it, is the
direction from each sphere's reflection point toward the LED (near point lights), averaged over
the spheres — :func:`dome.scene.highlight_truth` computes it. The error is the angle between
that and the direction ``lights.lp`` gives the frame.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from calib.io import led_indices
from calib.lp import read_lp
from dome import scene as dome_scene
from dome.camera import simulated_scene

__all__ = ["angle_deg", "calibration_error", "true_directions"]


def angle_deg(a, b) -> np.ndarray:
    """Angles in degrees between rows of ``a`` and ``b`` (normalised here).

    Examples
    --------
    >>> angle_deg([[0, 0, 1]], [[0, 1, 1]]).round(6).tolist()
    [45.0]
    """
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def true_directions(truth: dict, leds) -> np.ndarray:
    """Ground-truth light direction of each LED in ``leds``, shape (N, 3)."""
    width, height = truth["image_size"]
    scene = simulated_scene(int(width), int(height), seed=int(truth.get("seed", 0)))
    positions = {int(led["index"]): led["position_mm"] for led in truth["leds"]}
    out = []
    for led in leds:
        directions = [h.direction for h in dome_scene.highlight_truth(scene, positions[int(led)], kind="point")]
        mean = np.mean(directions, axis=0)
        out.append(mean / np.linalg.norm(mean))
    return np.array(out)


def calibration_error(session_dir) -> dict | None:
    """Mean and max angle (degrees) between ``lights.lp`` and the ground truth, or None.

    None when the session is not simulated (no ``simulator.json``) or has no lights yet.
    """
    folder = Path(session_dir)
    truth_path, lights_path = folder / "simulator.json", folder / "lights.lp"
    if not truth_path.exists() or not lights_path.exists():
        return None
    truth = json.loads(truth_path.read_text(encoding="utf-8"))
    lights = read_lp(lights_path)
    leds = led_indices([Path(n).name for n in lights.names])
    errors = angle_deg(lights.directions, true_directions(truth, leds))
    worst = int(np.argmax(errors))
    return {
        "lights": len(leds),
        "mean_deg": float(errors.mean()),
        "max_deg": float(errors.max()),
        "worst_led": int(leds[worst]),
    }
