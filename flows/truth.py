"""How far a simulated session's calibrated lights are from the simulator's ground truth.

A simulated session holds ``simulator.json``: the image size, the simulated camera's spheres and
the LED positions in mm. What the true light of a frame is depends on what the calibration
could estimate (``calib.json``): with two or more spheres it triangulates the LED's position and
``lights.lp`` gives the direction from the image centre toward it, so the truth is the direction
from the origin of the dome frame toward the LED; with one sphere the lights are the directions
that sphere sees, so the truth is the direction from its reflection point toward the LED
(:func:`dome.scene.highlight_truth`, averaged over the spheres). The error is the angle between
the truth and the direction ``lights.lp`` gives the frame.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from calib.io import led_indices
from formats.lp import read_lp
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


def true_directions(truth: dict, leds, *, from_centre: bool = False) -> np.ndarray:
    """Ground-truth light direction of each LED in ``leds``, shape (N, 3).

    ``from_centre``: the direction from the image centre toward the LED (what a triangulated
    calibration reports) instead of the mean of what the spheres see.
    """
    width, height = truth["image_size"]
    positions = {int(led["index"]): led["position_mm"] for led in truth["leds"]}
    if from_centre:
        vectors = np.array([positions[int(led)] for led in leds], float)
        return vectors / np.linalg.norm(vectors, axis=1, keepdims=True)
    scene = simulated_scene(int(width), int(height), seed=int(truth.get("seed", 0)))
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
    calib_path = folder / "calib.json"
    sources = set()
    if calib_path.exists():
        calib = json.loads(calib_path.read_text(encoding="utf-8"))
        sources = {light.get("direction_source") for light in calib.get("lights", []) if light.get("valid")}
    triangulated = sources == {"position"}
    errors = angle_deg(lights.directions, true_directions(truth, leds, from_centre=triangulated))
    worst = int(np.argmax(errors))
    return {
        "lights": len(leds),
        "mean_deg": float(errors.mean()),
        "max_deg": float(errors.max()),
        "worst_led": int(leds[worst]),
        "truth": "direction from the image centre to the LED" if triangulated else "mean of the spheres' directions",
    }
