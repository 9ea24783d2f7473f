"""Light calibration on a real chrome ball: 12 lights, known directions (lights.txt).

Dataset: ``../shared/datasets/chrome_ball`` (or ``$RTIFLOW_DATASETS/chrome_ball``): TGA frames
``chrome/chrome.<i>.tga``, the ball's mask ``chrome/chrome.mask.tga`` and ``lights.txt`` (count,
then ``x y z`` per frame index; x right, y up, z toward the camera).

Reported, as mean and max angular error against lights.txt:
- baseline: centroid of the saturated pixels, mirrored on the sphere taken from the mask
  (orthographic) - the README's "plain" method;
- rtiflow with the sphere from the mask as given, from the mask refined, and found automatically;
- a diagnostic: the best any mirror model can do with these highlights (sphere centre, radius
  and focal length fitted to lights.txt itself), which bounds how well lights.txt can be matched.

Run: ``python benchmarks/bench_calib_chrome_ball.py``
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

from calib import Camera, Sphere, calibrate, fit_circle, highlight_direction, read_image, sphere_geometry
from calib import _cv


def dataset() -> Path | None:
    base = Path(os.environ.get("RTIFLOW_DATASETS", Path(__file__).resolve().parents[1] / ".." / "shared" / "datasets"))
    folder = base / "chrome_ball"
    return folder if (folder / "lights.txt").exists() else None


def angles(a, b):
    cos = np.sum(a * b, axis=1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


def mask_circle(mask):
    labels, areas, _ = _cv.connected_components(mask)
    blob = labels == 1 + int(np.argmax(areas))
    edge = blob & ~np.pad(blob, 1)[2:, 1:-1] | blob & ~np.pad(blob, 1)[:-2, 1:-1]
    edge |= blob & ~np.pad(blob, 1)[1:-1, 2:] | blob & ~np.pad(blob, 1)[1:-1, :-2]
    rows, cols = np.nonzero(edge)
    return fit_circle(np.stack([rows, cols], axis=1).astype(float))


def main() -> int:
    folder = dataset()
    if folder is None:
        print("skipped: the chrome_ball dataset is not there (set RTIFLOW_DATASETS)")
        return 0
    frames = [read_image(folder / "chrome" / f"chrome.{i}.tga") for i in range(12)]
    truth = np.loadtxt(folder / "lights.txt", skiprows=1)
    mask = read_image(folder / "chrome" / "chrome.mask.tga")[..., 0] > 128
    circle = mask_circle(mask)
    shape = frames[0].shape[:2]
    print(f"mask circle: centre (row, col) {circle.center[0]:.2f}, {circle.center[1]:.2f}, radius {circle.radius:.2f}")
    # the plain method of the README
    sphere = Sphere(circle.center, circle.radius)
    geometry = sphere_geometry(sphere, Camera(), shape)
    plain = []
    for frame in frames:
        grey = frame.mean(axis=2)
        rows, cols = np.nonzero(grey >= 250)
        plain.append(highlight_direction(geometry, (rows.mean(), cols.mean()), Camera(), shape)[0])
    report("baseline: saturated centroid, mask sphere, orthographic", angles(np.array(plain), truth))
    for label, spheres, refine in (
        ("rtiflow, sphere from the mask as given", [(*circle.center, circle.radius)], False),
        ("rtiflow, sphere from the mask, refined on the images", [(*circle.center, circle.radius)], True),
        ("rtiflow, sphere found automatically", None, True),
    ):
        start = time.perf_counter()
        cal = calibrate(frames, spheres=spheres, refine=refine)
        elapsed = time.perf_counter() - start
        s = cal.spheres[0]
        report(f"{label} (centre {s.center[0]:.2f}, {s.center[1]:.2f}, r {s.radius:.2f}; {elapsed:.2f} s)",
               angles(cal.directions, truth))
    best(cal, truth, shape)
    return 0


def report(label, error):
    print(f"- {label}: mean {np.nanmean(error):.2f} deg, max {np.nanmax(error):.2f} deg; per light {np.round(error, 1).tolist()}")


def best(cal, truth, shape):
    """Fit sphere and focal length to lights.txt itself: how consistent lights.txt is with the images."""
    from scipy.optimize import least_squares

    spots = [h[0].position for h in cal.highlights]
    s0 = cal.spheres[0]

    def error(p):
        camera = Camera(float(np.exp(p[3])))
        geometry = sphere_geometry(Sphere((p[0], p[1]), p[2]), camera, shape)
        d = np.array([highlight_direction(geometry, spot, camera, shape)[0] for spot in spots])
        return angles(d, truth)

    fit = least_squares(error, [s0.center[0], s0.center[1], s0.radius, np.log(1000.0)])
    e = error(fit.x)
    print(f"- diagnostic, best mirror model fitted to lights.txt (centre {fit.x[0]:.1f}, {fit.x[1]:.1f}, "
          f"r {fit.x[2]:.1f}, focal {np.exp(fit.x[3]):.0f} px): mean {e.mean():.2f} deg, max {e.max():.2f} deg")


if __name__ == "__main__":
    sys.exit(main())
