"""Photometric stereo: angular error of the normals by method, and time and memory at 2048² × 48.

Accuracy, for plain least squares (``lsq``), trimming (``trimmed``) and reweighting (``irls``;
``robust`` is whichever of the two :data:`encode.photometric.ROBUST` names):

- analytic surfaces under 48 lights from 20° elevation up (``dome.scene.hemisphere_directions``),
  each *clean* (Lambertian, linear float, no noise: only the attached shadows the shape itself
  has) and *hard* (plus a Blinn-Phong highlight, cast shadows where the surface has them, noise
  of 0.5 % of white and 8-bit sRGB quantisation):
  a sphere (``dome.scene`` glossy sphere: gloss 0 clean, gloss 1 roughness 0.1 hard; the
  region is the disc of 0.95 radius), a plane tilted 40° toward +x (``dome.scene``'s flat plane
  rendered under the lights rotated into the plane's frame; a Blinn-Phong lobe added for the
  hard case) and a sinusoidal relief ``h = A sin(kx) cos(ky)`` (slopes up to 48°, shaded here:
  dome.scene has no analytic height field; ray-marched cast shadows in the hard case);
- SynthRTI Single and Multi (Object1, material1): fit on the 49 ``Dome`` JPEGs through
  :func:`encode.normals.compute_normals`, compared with ``Dome/normals.png``. Its convention
  is checked first: the error of the least-squares normals against the file read as it is and
  with x or y mirrored; the one that agrees is used and named in the results.

Speed: a synthetic stack of 48 16-bit PNGs of 2048² (a relief with colour, written once to a
temporary folder), then one child process per method running ``compute_normals`` and
``write_normal_maps`` on 2 workers, wall time and peak RSS (``ru_maxrss`` from ``wait4``).

Run ``python benchmarks/bench_normals.py [--quick]``; it writes ``benchmarks/results/normals.md``.
``--quick`` skips the 2048² run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from dome.scene import Scene, SphereSpec, hemisphere_directions, render  # noqa: E402
from encode.normals import compute_normals, read_normal_map  # noqa: E402
from encode.photometric import ROBUST, angular_error, fit_normals  # noqa: E402
from formats.colour import srgb_decode, srgb_encode  # noqa: E402
from formats.lp import read_lp  # noqa: E402

SYNTHRTI = ROOT.parent / "shared" / "datasets" / "synthrti"
METHODS = ("lsq", "trimmed", "irls")
LIGHTS = hemisphere_directions(48, min_elevation_deg=20.0)


def rotation_to_z(normal) -> np.ndarray:
    """The rotation taking the unit ``normal`` to (0, 0, 1) (Rodrigues)."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    v = np.cross(n, [0.0, 0.0, 1.0])
    s, c = np.linalg.norm(v), n[2]
    if s < 1e-12:
        return np.eye(3)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]]) / s
    return np.eye(3) + s * k + (1 - c) * k @ k


def blinn(normals, lights, strength=0.8, exponent=100.0) -> np.ndarray:
    """A Blinn-Phong highlight (N, H, W) for normals (H, W, 3), viewer at (0, 0, 1)."""
    half = lights + [0.0, 0.0, 1.0]
    half /= np.linalg.norm(half, axis=1, keepdims=True)
    cos = np.clip(np.einsum("hwc,nc->nhw", normals, half), 0.0, None)
    lit = np.einsum("hwc,nc->nhw", normals, lights) > 0
    return strength * cos**exponent * lit


def degrade(images, seed=0) -> np.ndarray:
    """Noise of 0.5 % of white, clip, 8-bit sRGB quantisation, back to linear."""
    rng = np.random.default_rng(seed)
    noisy = np.clip(images + rng.normal(0.0, 0.005, images.shape), 0.0, 1.0)
    return srgb_decode(np.round(srgb_encode(noisy) * 255) / 255).astype(np.float32)


def sphere(size=128, hard=False):
    """dome.scene's glossy sphere: (images, truth normals, region)."""
    radius, centre = 0.45 * size, ((size - 1) / 2, (size - 1) / 2)
    spec = SphereSpec(centre, radius, "glossy", roughness=0.1, albedo=0.7, gloss=1.0 if hard else 0.0)
    scene = Scene(size, size, (spec,), background_albedo=0.3)
    images = np.stack([render(scene, light) for light in LIGHTS])
    rows, cols = np.mgrid[0:size, 0:size].astype(float)
    x, y = (cols - centre[1]) / radius, (centre[0] - rows) / radius
    q = x * x + y * y
    truth = np.stack([x, y, np.sqrt(np.clip(1 - q, 0, None))], -1)
    return (degrade(images) if hard else images), truth, q < 0.95**2


def plane(size=64, hard=False, tilt_deg=40.0):
    """dome.scene's flat plane under the lights rotated into a plane tilted toward +x."""
    t = np.radians(tilt_deg)
    normal = np.array([np.sin(t), 0.0, np.cos(t)])
    rotate = rotation_to_z(normal)
    scene = Scene(size, size, background_albedo=0.6)
    images = np.stack([render(scene, rotate @ light) for light in LIGHTS])
    truth = np.broadcast_to(normal, (size, size, 3)).copy()
    if hard:
        images = degrade(images + blinn(truth, LIGHTS)[..., None])
    return images, truth, np.ones((size, size), bool)


def relief_height(x, y, amplitude, k):
    return amplitude * np.sin(k * x) * np.cos(k * y)


def relief(size=96, hard=False, wavelength=32.0, amplitude=4.0):
    """A sinusoidal relief (pixel units), Lambertian with colour; cast shadows and highlights if hard."""
    k = 2 * np.pi / wavelength
    rows, cols = np.mgrid[0:size, 0:size].astype(float)
    x, y = cols, -rows
    hx = amplitude * k * np.cos(k * x) * np.cos(k * y)
    hy = -amplitude * k * np.sin(k * x) * np.sin(k * y)
    truth = np.stack([-hx, -hy, np.ones_like(hx)], -1)
    truth /= np.linalg.norm(truth, axis=-1, keepdims=True)
    albedo = np.stack([0.6 + 0.2 * np.sin(x / 7), 0.5 + 0.2 * np.cos(y / 9), 0.4 + 0.1 * np.sin((x + y) / 11)], -1)
    shade = np.clip(np.einsum("hwc,nc->nhw", truth, LIGHTS), 0.0, None)
    if hard:
        h0 = relief_height(x, y, amplitude, k)
        for i, light in enumerate(LIGHTS):
            flat = np.hypot(light[0], light[1])
            if flat < 1e-6:
                continue
            dx, dy, rise = light[0] / flat, light[1] / flat, light[2] / flat
            shadow = np.zeros_like(h0, bool)
            for step in np.arange(0.5, 2 * amplitude / rise + 1, 0.5):
                shadow |= relief_height(x + step * dx, y + step * dy, amplitude, k) > h0 + step * rise
            shade[i][shadow] = 0.0
    images = shade[..., None] * albedo
    if hard:
        images = degrade(images + blinn(truth, LIGHTS)[..., None])
    return images.astype(np.float32), truth, np.ones((size, size), bool)


def errors(normals, truth, region) -> tuple[float, float]:
    e = angular_error(normals, truth)[region]
    return float(e.mean()), float(np.median(e))


def analytic_rows() -> list[dict]:
    rows = []
    for name, make in (("sphere", sphere), ("tilted plane 40°", plane), ("sinusoidal relief", relief)):
        for hard in (False, True):
            images, truth, region = make(hard=hard)
            row = {"case": name, "condition": "shadows+highlights+noise" if hard else "clean"}
            for method in METHODS:
                started = time.perf_counter()
                normals, _, _ = fit_normals(images, LIGHTS, method=method)
                row[method] = errors(normals, truth, region)
                row[method + "_s"] = time.perf_counter() - started
            rows.append(row)
            print(json.dumps(row), flush=True)
    return rows


def mirrored(truth, variant):
    out = truth.copy()
    if "x" in variant:
        out[..., 0] *= -1
    if "y" in variant:
        out[..., 1] *= -1
    return out


def synthrti_rows() -> tuple[list[dict], list[str]]:
    rows, notes = [], []
    for case in ("Single", "Multi"):
        folder = SYNTHRTI / case / "Object1" / "material1" / "Dome"
        if not folder.is_dir():
            notes.append(f"SynthRTI {case}: not found, skipped")
            continue
        lights = read_lp(folder / "dirs.lp")
        paths = [folder / name for name in lights.names]
        truth = read_normal_map(folder / "normals.png").astype(np.float64)
        region = np.ones(truth.shape[:2], bool)
        maps = {m: compute_normals(paths, lights.vectors, method=m).normals for m in METHODS}
        # the surface is nearly flat (tilts under 3.4°): the mean error barely tells a mirrored x or
        # y apart, the sign of the correlation of each component on the most tilted tenth does
        tilt = np.degrees(np.arccos(np.clip(truth[..., 2], -1, 1)))
        steep = tilt > np.percentile(tilt, 90)
        corr = [float(np.corrcoef(maps["irls"][..., c][steep], truth[..., c][steep])[0, 1]) for c in (0, 1)]
        best = "".join(axis for axis, r in zip("xy", corr) if r < 0) or "as stored"
        notes.append(f"SynthRTI {case} convention check: correlation of the fitted (irls) and stored x, y "
                     f"components on the 10 % most tilted pixels {corr[0]:+.2f}, {corr[1]:+.2f} -> "
                     + ("read as stored (x right, y up)" if best == "as stored" else f"mirrored: {best}"))
        truth = mirrored(truth, best)
        row = {"case": f"SynthRTI {case} Object1/material1", "condition": "49 Dome JPEGs"}
        for method in METHODS:
            row[method] = errors(maps[method], truth, region)
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows, notes


CHILD = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1])
from encode.normals import compute_normals, write_normal_maps
from formats.lp import read_lp
from pathlib import Path
folder, out, method = Path(sys.argv[2]), Path(sys.argv[3]), sys.argv[4]
lights = read_lp(folder / "lights.lp")
t0 = time.perf_counter()
maps = compute_normals([folder / n for n in lights.names], lights.vectors, method=method, workers=2)
t1 = time.perf_counter()
write_normal_maps(maps, out)
t2 = time.perf_counter()
print(json.dumps({"compute_s": t1 - t0, "write_s": t2 - t1}))
"""


def write_big_stack(folder: Path, size: int = 2048, count: int = 48) -> None:
    lights = hemisphere_directions(count, min_elevation_deg=20.0)
    rows, cols = np.mgrid[0:size, 0:size].astype(np.float32)
    k = np.float32(2 * np.pi / 64)
    hx = 0.8 * np.cos(k * cols) * np.cos(k * rows)
    hy = -0.8 * np.sin(k * cols) * np.sin(k * rows)
    n = np.stack([-hx, -hy, np.ones_like(hx)], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    albedo = np.stack([0.7 + 0.2 * np.sin(cols / 50), 0.6 + 0.2 * np.cos(rows / 70), 0.5 + 0.0 * rows], -1)
    names = []
    for i, light in enumerate(lights):
        image = np.clip(n @ light.astype(np.float32), 0, None)[..., None] * albedo
        name = f"led-{i + 1:03d}.png"
        cv2.imwrite(str(folder / name), np.round(np.clip(image, 0, 1) * 65535).astype(np.uint16)[..., ::-1],
                    [cv2.IMWRITE_PNG_COMPRESSION, 1])
        names.append(name)
    text = f"{count}\n" + "".join(f"{nm} {x:.6f} {y:.6f} {z:.6f}\n" for nm, (x, y, z) in zip(names, lights))
    (folder / "lights.lp").write_text(text)


def speed_rows() -> list[dict]:
    work = Path(tempfile.mkdtemp(prefix="bench-normals-"))
    try:
        stack = work / "stack"
        stack.mkdir()
        write_big_stack(stack)
        rows = []
        for method in ("lsq", "robust"):
            started = time.perf_counter()
            child = subprocess.Popen([sys.executable, "-c", CHILD, str(ROOT), str(stack), str(work / method), method],
                                     stdout=subprocess.PIPE, text=True)
            out = child.stdout.read()
            _, status, usage = os.wait4(child.pid, 0)
            wall = time.perf_counter() - started
            if status != 0:
                raise RuntimeError(f"child for {method} failed ({status})")
            times = json.loads(out.strip().splitlines()[-1])
            row = {"method": method, "wall_s": wall, "cpu_s": usage.ru_utime + usage.ru_stime,
                   "peak_rss_mb": usage.ru_maxrss / 1024, **times}
            rows.append(row)
            print(json.dumps(row), flush=True)
        return rows
    finally:
        shutil.rmtree(work, ignore_errors=True)


def cell(pair) -> str:
    return f"{pair[0]:.3f} / {pair[1]:.3f}"


def report(analytic, synth, notes, speed) -> str:
    lines = [
        "# Normals by photometric stereo: angular error and speed",
        "",
        "Written by `benchmarks/bench_normals.py` (its docstring says how each case is made).",
        f"`robust`, the default of `rtiflow normals` and `encode.normals.compute_normals`, runs `{ROBUST}`.",
        "",
        "## Angular error, degrees: mean / median",
        "",
        "| surface | condition | lsq | trimmed | irls |",
        "| --- | --- | --- | --- | --- |",
    ]
    for row in analytic + synth:
        lines.append(f"| {row['case']} | {row['condition']} | " + " | ".join(cell(row[m]) for m in METHODS) + " |")
    lines += ["", *[f"- {note}" for note in notes]]
    if speed:
        lines += [
            "",
            "## 2048² × 48 lights (16-bit PNGs), 2 workers",
            "",
            f"Machine: {platform.machine()}, {os.cpu_count()} cores, load average "
            f"{os.getloadavg()[0]:.1f} at the end (shared with other work: times are indicative).",
            "",
            "| method | wall s | compute s (decode + fit) | write s (4 PNGs) | CPU s | peak RSS MB |",
            "| --- | --- | --- | --- | --- | --- |",
        ]
        for row in speed:
            lines.append(f"| {row['method']} | {row['wall_s']:.1f} | {row['compute_s']:.1f} | {row['write_s']:.1f} "
                         f"| {row['cpu_s']:.1f} | {row['peak_rss_mb']:.0f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="skip the 2048² run")
    args = parser.parse_args(argv)
    analytic = analytic_rows()
    synth, notes = synthrti_rows()
    speed = [] if args.quick else speed_rows()
    text = report(analytic, synth, notes, speed)
    out = ROOT / "benchmarks" / "results" / "normals.md"
    out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
