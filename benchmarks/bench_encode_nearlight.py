"""Near lights: what the per-pixel correction gains on a dome that is not at infinity.

A synthetic relief (``dome.scene``, 240×180 px at 0.4 mm: a 96 × 72 mm object) is lit by 36
point lights on a hemisphere of radius R (inverse-square falloff, directions that change across
the frame). Each stack is encoded twice, with the positions taken as directions from the image
centre (``directional``) and with ``light_model="near"``; every 6th light is held out. The
figure is the PSNR of the bundle's render at each held-out light's nominal direction against the
same object rendered under that *directional* light, which is what a relightable image should
show, and the RMS error over the frame's corners against its centre (the shading ramp a
directional fit leaves). The last rows use the demo's geometry (``dome.camera.simulated_scene``:
640×480 px over 100 mm under a 250 mm dome). Run ``python benchmarks/bench_encode_nearlight.py``; it writes
``benchmarks/results/encode_nearlight.md`` (about a minute on a 2-core machine).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dome.scene import hemisphere_directions, render  # noqa: E402
from dome.scene.model import default_scene  # noqa: E402
from encode.encoder import encode_images, holdout_indices  # noqa: E402
from encode.render import render as render_bundle  # noqa: E402
from formats.colour import srgb_encode  # noqa: E402

WIDTH, HEIGHT, PIXEL_MM = 240, 180, 0.4
RADII = (120.0, 250.0, 500.0)
#: The demo's geometry (``dome.camera.simulated_scene``): 640×480 over 100 mm under a 250 mm dome.
DEMO = (640, 480, 100.0 / 640, 250.0)
METHODS = ("bilinear", "hsh")


def regions(width: int, height: int):
    """The four corner blocks (an eighth of each side) and a centre block of the same area."""
    corners = np.zeros((height, width), bool)
    h, w = height // 8, width // 8
    corners[:h, :w] = corners[:h, -w:] = corners[-h:, :w] = corners[-h:, -w:] = True
    centre = np.zeros((height, width), bool)
    centre[height // 2 - h // 2 : height // 2 + h // 2, width // 2 - w : width // 2 + w] = True
    return corners, centre


def srgb8(image):
    return np.rint(srgb_encode(np.clip(image, 0, 1)) * 255).astype(np.uint8)


def main() -> int:
    directions = hemisphere_directions(36, min_elevation_deg=20.0)
    held = holdout_indices(len(directions), 6)
    rows = []
    with tempfile.TemporaryDirectory(prefix="rtiflow-near-") as scratch:
        for width, height, pixel_mm, radius in [(WIDTH, HEIGHT, PIXEL_MM, r) for r in RADII] + [DEMO]:
            scene = default_scene(width, height, spheres=0, pixel_size_mm=pixel_mm, dome_radius_mm=radius)
            corners_mask, centre_mask = regions(width, height)
            label = f"{radius:g}" if (width, height) == (WIDTH, HEIGHT) else f"{radius:g} (demo: {width}×{height}, 100 mm)"
            positions = radius * directions
            folder = Path(scratch) / f"r{radius:g}-{width}"
            folder.mkdir()
            paths = []
            for i, p in enumerate(positions):
                paths.append(folder / f"led-{i:02d}.png")
                cv2.imwrite(str(paths[-1]), srgb8(render(scene, p, kind="point"))[..., ::-1])
            truth = {i: srgb8(render(scene, directions[i])).astype(float) for i in held}
            corner = np.degrees(np.arctan(np.hypot(width, height) * pixel_mm / 2 / radius))
            for method in METHODS:
                row = [label, f"{corner:.1f}°", method]
                for options in ({}, {"light_model": "near", "pixel_size_mm": pixel_mm}):
                    start = time.perf_counter()
                    bundle = encode_images(paths, positions, method=method, holdout=6, quality=95, **options)
                    seconds = time.perf_counter() - start
                    errors = [np.clip(render_bundle(bundle, directions[i]), 0, 255) - truth[i] for i in held]
                    mse = [np.mean(e**2) for e in errors]
                    corners = np.sqrt(np.mean([np.mean(e[corners_mask] ** 2) for e in errors]))
                    centre = np.sqrt(np.mean([np.mean(e[centre_mask] ** 2) for e in errors]))
                    row += [f"{np.mean(10 * np.log10(255.0**2 / np.array(mse))):.2f}", f"{corners:.2f} / {centre:.2f}",
                            f"{seconds:.1f}"]
                rows.append("| " + " | ".join(row) + " |")
                print(rows[-1], flush=True)
    text = [
        "# Near lights: held-out PSNR against the object under directional light",
        "",
        f"{WIDTH}×{HEIGHT} px at {PIXEL_MM} mm per pixel, 36 point lights on a hemisphere of radius R from 20° elevation,",
        "every 6th held out, q95 planes. *corner Δ*: how far a light's direction at the image corner is",
        "from its direction at the centre, at most (atan of half the diagonal over R). PSNR in dB,",
        "encode s is `encode_images` on a shared 2-core machine. *corners / centre*: RMS error in levels",
        "(0..255) over the four corner blocks (1/8 of each side) and over a centre block of the same",
        "area, all held-out lights: a shading ramp left by the directional model shows as corners ≫ centre.",
        f"Generated by `benchmarks/bench_encode_nearlight.py` on {time.strftime('%Y-%m-%d')}.",
        "",
        "| R (mm) | corner Δ | method | directional PSNR | corners / centre | s | near PSNR | corners / centre | s |",
        "| ---: | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: |",
        *rows,
        "",
    ]
    out = ROOT / "benchmarks" / "results" / "encode_nearlight.md"
    out.write_text("\n".join(text))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
