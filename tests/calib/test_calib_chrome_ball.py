"""Opt-in: ``rtiflow calibrate`` on a real chrome ball (``../shared/datasets/chrome_ball``).

Skips with the reason when the dataset is absent (set ``RTIFLOW_DATASETS``). The folder holds the
12 frames and the ball's mask image, as it comes: the sphere must be found automatically, the
mask frame rejected with a reason, and the directions must beat the plain method of the dataset
notes (saturated centroid mirrored on the mask's circle: 3.14 deg mean on these frames).
"""

import json
import os
from pathlib import Path

import numpy as np
import pytest

from formats.lp import read_lp
from flows.cli import main


def chrome_ball() -> Path:
    env = os.environ.get("RTIFLOW_DATASETS")
    datasets = Path(env) if env else Path(__file__).resolve().parents[2] / ".." / "shared" / "datasets"
    folder = datasets / "chrome_ball"
    if not (folder / "lights.txt").is_file():
        pytest.skip(f"chrome_ball dataset not found at {folder} (set RTIFLOW_DATASETS)")
    return folder


def test_real_chrome_ball_found_automatically_and_better_than_plain(tmp_path):
    folder = chrome_ball()
    lp = tmp_path / "lights.lp"
    assert main(["calibrate", str(folder / "chrome"), "-o", str(lp)]) == 0
    document = json.loads((tmp_path / "calib.json").read_text())
    [sphere] = document["spheres"]
    # the mask's circle: centre (147.77, 253.28), radius 119.03 px
    assert abs(sphere["radius_px"] - 119.03) < 1.0 and sphere["source"] == "auto"
    assert np.hypot(sphere["center_xy"][1] - 147.77, sphere["center_xy"][0] - 253.28) < 1.5
    assert [r["name"] for r in document["rejected"]] == ["chrome.mask.tga"]
    lights = read_lp(lp)
    index = [int(Path(name).name.split(".")[1]) for name in lights.names]
    assert index == list(range(12))  # natural order: chrome.2 before chrome.10
    truth = np.loadtxt(folder / "lights.txt", skiprows=1)[index]
    truth /= np.linalg.norm(truth, axis=1, keepdims=True)
    error = np.degrees(np.arccos(np.clip(np.sum(lights.directions * truth, axis=1), -1, 1)))
    assert error.mean() < 3.0
    # frames 0 and 1 are the two where lights.txt points beside the visible highlight
    # (benchmarks/bench_calib_chrome_ball.py); the other ten agree to a few degrees
    others = [k for k, i in enumerate(index) if i not in (0, 1)]
    assert error[others].max() < 5.0 and error[others].mean() < 2.2
