"""Light-calibration accuracy on synthetic stacks with known lights (dome.scene).

Scenarios: chrome and black glossy spheres beside the relief; directional lights with an
orthographic camera; near point lights (on a 250 mm dome) with a perspective camera; each with
sensor noise and JPEG q90 frames; with a 24 mm lens (strongly elliptical silhouettes, the lit
table mirrored near the chrome sphere's rim) the spheres are found automatically, and given as
rough circles (2 px off, radius 3 % large, as ``--sphere`` gives them). Reports mean and max angular error of the .lp directions
(from the image centre), of each sphere's own direction, and the 3D position error as a
percentage of the dome radius.

Glossy spheres (``--part glossy``): one glossy dielectric sphere (diffuse albedo 0.5 plus a
Cook-Torrance lobe, radius 72 px) under lights at five elevations and four azimuths, for four
roughnesses, seen through a lens blur of 1 px, exposed so the highlight clips, with sensor noise,
the sRGB tone curve and 8-bit frames (``tone="srgb"``), and again as linear 16-bit frames. Rows are
roughness x elevation; columns the mean and max error against the truth of each cue: the spot's centroid
(what rtiflow gave before the lobe fit: the same numbers as the previous release), the fitted
lobe's mirror point, the Lambertian shading of the disc, and the two combined; and the mean
elevation and y errors of the centroid and of the combination (the signs of the real-data bias);
and, for the sRGB frames, the sphere given exactly, given roughly and refined on its silhouette,
and found automatically (fitted radius, centroid and combined errors).

Run: ``python benchmarks/bench_calib_synthetic.py [--quick] [--part {all,scenes,glossy}]``; it
writes ``benchmarks/results/calib_synthetic.md`` and ``calib_synthetic_glossy.md``.
"""

from __future__ import annotations

import argparse
import datetime
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from calib import Camera, calibrate
from calib.errors import SphereNotFoundError
from dome.scene import (
    Orthographic,
    Scene,
    expose,
    lens_blur,
    Perspective,
    SphereSpec,
    add_noise,
    default_scene,
    hemisphere_directions,
    highlight_truth,
    jpeg_roundtrip,
    quantize,
    render,
    sphere_outline,
)


def angles(a, b):
    cos = np.sum(a * b, axis=1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


def run(name, width, height, count, kind, lens, noise, jpeg, given=False):
    scene = default_scene(width, height, pixel_size_mm=120.0 / width)
    if lens is not None and lens < 30:  # a wide lens pushes the spheres out of the frame: move them in
        r = 0.08 * height
        scene = replace(scene, spheres=(SphereSpec((0.42 * height, 0.2 * width), r, "chrome"),
                                        SphereSpec((0.58 * height, 0.8 * width), r, "black")))
    directions = hemisphere_directions(count, min_elevation_deg=20.0)
    lights = directions if kind == "directional" else directions * scene.dome_radius_mm
    camera = Orthographic() if lens is None else Perspective(lens, 36.0)
    frames = []
    for i, light in enumerate(lights):
        image = render(scene, light, kind=kind, camera=camera)
        if noise:
            image = add_noise(image, noise, seed=i, shot=noise * 0.02)
        frames.append(quantize(jpeg_roundtrip(image, quality=90)) if jpeg else quantize(image, bits=16))
    model = Camera() if lens is None else Camera.from_lens(lens, 36.0, width)
    spheres = None
    if given:  # rough user circles (2 px off, radius 3 % large), as --sphere gives them
        spheres = []
        for spec in scene.spheres:
            outline = sphere_outline(scene, spec, camera)
            spheres.append((outline.center[0] + 2, outline.center[1] - 2, 1.03 * np.sqrt(outline.axes[0] * outline.axes[1])))
    start = time.perf_counter()
    cal = calibrate(frames, spheres=spheres, camera=model, pixel_size_mm=scene.pixel_size_mm)
    elapsed = time.perf_counter() - start
    error = angles(cal.directions, lights)
    row = {"scenario": name, "valid": f"{int(cal.valid.sum())}/{count}", "mean_deg": np.nanmean(error), "max_deg": np.nanmax(error)}
    for s, sphere in enumerate(scene.spheres):
        truth = np.array([highlight_truth(scene, light, kind=kind, camera=camera)[s].direction for light in lights])
        e = angles(cal.sphere_directions[s], truth)
        row[f"{sphere.material}_mean"] = np.nanmean(e)
        row[f"{sphere.material}_max"] = np.nanmax(e)
    if kind == "point" and cal.positions_mm is not None:
        err = np.linalg.norm(cal.positions_mm - lights, axis=1) / scene.dome_radius_mm * 100
        row["pos_mean_%R"] = np.nanmean(err)
        row["pos_max_%R"] = np.nanmax(err)
    row["s_per_frame"] = elapsed / count
    row["radius_px"] = scene.spheres[0].radius
    return row


ROUGHNESS = (0.02, 0.05, 0.1, 0.2)
ELEVATIONS = (20, 35, 50, 65, 80)
#: The glossy frames: small, so that the whole table runs in a few minutes on two cores.
GLOSSY_SIZE = (240, 200)
CUES = ("centroid (before)", "lobe", "shading", "combined (after)")


def glossy_lights(azimuths=4):
    lights = []
    for k, elevation in enumerate(ELEVATIONS):
        for j in range(azimuths):
            e, a = np.radians(elevation), np.radians(360.0 * j / azimuths + 15.0 * k)
            lights.append((elevation, np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])))
    return lights


def glossy_stack(roughness, size, curve, seed=0, azimuths=4):
    """Frames of one glossy sphere under the glossy lights: lens blur 1 px, clipped, noise."""
    w, h = size
    radius = 0.36 * h
    scene = Scene(w, h, (SphereSpec((0.5 * h, 0.5 * w), radius, "glossy", roughness=roughness, albedo=0.5),),
                  light_size_deg=0.5, background_albedo=0.15)
    lights = glossy_lights(azimuths)
    frames = []
    for i, (_, light) in enumerate(lights):
        image = lens_blur(render(scene, light), 1.0)
        image = expose(image, exposure=0.9, curve=curve)
        image = add_noise(image, 0.003, seed=seed + i)
        frames.append(quantize(image, bits=8 if curve == "srgb" else 16))
    return scene, lights, frames


def elevation_errors(found, truth):
    return np.degrees(np.arcsin(np.clip(found[:, 2], -1, 1)) - np.arcsin(truth[:, 2]))


def glossy_rows(size, curve, spheres=True):
    """Per roughness: the table's rows (one per elevation) and a summary row. With ``spheres``,
    also calibrated with the sphere given roughly and refined, and found automatically."""
    rows = []
    for roughness in ROUGHNESS:
        scene, lights, frames = glossy_stack(roughness, size, curve)
        spec = scene.spheres[0]
        tone = "srgb" if curve == "srgb" else "linear"
        truth = np.array([l for _, l in lights])
        start = time.perf_counter()
        cal = calibrate(frames, spheres=[(spec.center[0], spec.center[1], spec.radius)], refine=False, tone=tone)
        elapsed = time.perf_counter() - start
        cues = cal.cues
        columns = dict(zip(CUES, (cues.centroid[0], cues.highlight[0], cues.shading[0], cal.sphere_directions[0])))
        errors = {k: angles(v, truth) for k, v in columns.items()}
        elevations = np.array([e for e, _ in lights])
        for elevation in ELEVATIONS:
            pick = elevations == elevation
            row = {"roughness": roughness, "elevation": elevation}
            for k, e in errors.items():
                row[k] = (np.nanmean(e[pick]), np.nanmax(e[pick]), int(np.isfinite(e[pick]).sum()))
            row["d_elev"] = (np.nanmean(elevation_errors(columns[CUES[0]][pick], truth[pick])),
                             np.nanmean(elevation_errors(columns[CUES[-1]][pick], truth[pick])))
            row["shading sigma"] = np.nanmedian(cues.shading_sigma_deg[0][pick])
            rows.append(row)
        summary = {"roughness": roughness, "elevation": "all", "true": spec.radius,
                   "overall": {k: (np.nanmean(e), np.nanmax(e)) for k, e in errors.items()},
                   "dy": {k: np.nanmean(columns[k][:, 1] - truth[:, 1]) for k in (CUES[0], CUES[-1])},
                   "s_per_frame": elapsed / len(frames), "valid": f"{int(cal.valid.sum())}/{len(frames)}",
                   "spheres": {"given": (spec.radius, errors[CUES[0]], errors[CUES[-1]])}}
        if spheres:
            for label, given in (("refined", [(spec.center[0] + 1.5, spec.center[1] - 1.5, 1.02 * spec.radius)]),
                                 ("found", None)):
                try:
                    other = calibrate(frames, spheres=given, tone=tone, detect_size=max(size))
                except SphereNotFoundError:  # reported as a row of NaN
                    summary["spheres"][label] = (np.nan, np.full(len(truth), np.nan), np.full(len(truth), np.nan))
                    continue
                summary["spheres"][label] = (other.spheres[0].radius, angles(other.cues.centroid[0], truth),
                                             angles(other.sphere_directions[0], truth))
        rows.append(summary)
    return rows


def _pair(values):
    return f"{np.nanmean(values):.3f} / {np.nanmax(values):.3f}"


def glossy_markdown(size, quick):
    lines = ["# Light calibration on glossy spheres (dome.scene)", "",
             f"Generated by `benchmarks/bench_calib_synthetic.py --part glossy{' --quick' if quick else ''}` on "
             f"{datetime.date.today()}, on a 2-core machine shared with other jobs: one glossy sphere (GGX roughness "
             f"alpha, diffuse albedo 0.5, F0 0.04, light disc 0.5 deg), radius {0.36 * size[1]:.0f} px in "
             f"{size[0]}x{size[1]} frames, lens blur 1 px, highlights clipped, noise 0.003, "
             f"{len(glossy_lights()) // len(ELEVATIONS)} lights per elevation. In the tables the sphere is given "
             "exactly (not refined). Errors against the true direction, degrees, as mean / max; `n` = lights with "
             "a shading cue. `centroid (before)` is the spot's centroid, what rtiflow gave before the lobe fit (with "
             "today's spot detection: the release before it rejected most frames at 20-35 deg on these spheres); "
             "`combined (after)` what it gives now. `d_elev` = mean elevation error (negative: too low).", ""]
    for curve, label, spheres in (("srgb", "sRGB tone curve, 8-bit (calibrated with tone=\"srgb\")", True),
                                  ("linear", "linear, 16-bit", False)):
        lines += [f"## {label}", "",
                  "| alpha | elev ° | centroid (before) | lobe | shading (n) | combined (after) | d_elev before / after | shading sigma ° |",
                  "| ---: | ---: | --- | --- | --- | --- | --- | ---: |"]
        summary = []
        sphere_lines = []
        for row in glossy_rows(size, curve, spheres=spheres):
            if row["elevation"] == "all":
                o = row["overall"]
                summary.append(f"- alpha {row['roughness']}: all {row['valid']} lights: " + ", ".join(
                    f"{k} {m:.3f} / {x:.3f}" for k, (m, x) in o.items()) +
                    f"; mean y error before {row['dy'][CUES[0]]:+.4f}, after {row['dy'][CUES[-1]]:+.4f}; "
                    f"{row['s_per_frame']:.2f} s per frame")
                for which, (radius, before, after) in row["spheres"].items():
                    sphere_lines.append(f"| {row['roughness']} | {which} | {radius:.2f} ({row['true']:.1f}) | "
                                        f"{_pair(before)} | {_pair(after)} |")
                continue
            cells = []
            for k in CUES:
                m, x, n = row[k]
                cells.append(f"{m:.3f} / {x:.3f}" + (f" ({n})" if k == "shading" else ""))
            b, a = row["d_elev"]
            lines.append(f"| {row['roughness']} | {row['elevation']} | " + " | ".join(cells) +
                         f" | {b:+.3f} / {a:+.3f} | {row['shading sigma']:.3f} |")
            print(lines[-1], flush=True)
        lines += [""] + summary + [""]
        if spheres:
            lines += ["The sphere given exactly, given roughly (1.5 px off, radius 2 % large) and refined on its "
                      "silhouette, and found automatically: fitted radius (true), and the error of the centroid "
                      "and of the combined direction on that sphere, mean / max over all lights.", "",
                      "| alpha | sphere | radius px (true) | centroid (before) | combined (after) |",
                      "| ---: | --- | ---: | --- | --- |"] + sphere_lines + [""]
        print("\n".join(summary + sphere_lines), flush=True)
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller images and fewer lights")
    parser.add_argument("--part", choices=("all", "scenes", "glossy"), default="all", help="which tables to run")
    args = parser.parse_args()
    results = Path(__file__).resolve().parent / "results"
    if args.part in ("all", "glossy"):
        size = (160, 140) if args.quick else GLOSSY_SIZE
        lines = glossy_markdown(size, args.quick)
        if not args.quick:
            (results / "calib_synthetic_glossy.md").write_text("\n".join(lines))
            print(f"wrote {results / 'calib_synthetic_glossy.md'}")
    if args.part == "glossy":
        return
    w, h, n = (1200, 900, 16) if args.quick else (2000, 1500, 36)
    scenarios = [
        ("directional, orthographic, clean 16-bit", "directional", None, 0.0, False),
        ("directional, orthographic, noise + JPEG q90", "directional", None, 0.004, True),
        ("near lights, perspective 35 mm, clean 16-bit", "point", 35.0, 0.0, False),
        ("near lights, perspective 35 mm, noise + JPEG q90", "point", 35.0, 0.004, True),
        ("near lights, perspective 24 mm, noise + JPEG q90", "point", 24.0, 0.004, True),
        ("near lights, perspective 24 mm, noise + JPEG q90, spheres given roughly", "point", 24.0, 0.004, True),
    ]
    lines = ["# Light calibration on synthetic stacks (dome.scene)", "",
             f"Generated by `benchmarks/bench_calib_synthetic.py{' --quick' if args.quick else ''}` on "
             f"{datetime.date.today()}: {w}x{h} px, {n} lights, angles in degrees, positions in % of the "
             "dome radius, seconds per frame on this 2-core machine.", ""]
    print(lines[2])
    for name, kind, lens, noise, jpeg in scenarios:
        row = run(name, w, h, n, kind, lens, noise, jpeg, given="given" in name)
        text = ", ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items() if k != "scenario")
        lines.append(f"- {name}: {text}")
        print(lines[-1])
    if not args.quick:
        out = results / "calib_synthetic.md"
        out.write_text("\n".join(lines) + "\n")
        print(f"wrote {out}")


if __name__ == "__main__":
    main()
