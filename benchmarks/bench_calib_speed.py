"""Calibration time per frame at 24 MP (6000 x 4000), from 16-bit PNG files.

The frames are rendered once (dome.scene: two spheres of 250 px radius beside the relief) and
written as 16-bit PNG; :func:`calib.calibrate` then reads each file twice (a reduced copy to
find the spheres, then crops around them) and never processes whole frames beyond that. The
report separates PNG decoding from the calibration's own work.

Run: ``python benchmarks/bench_calib_speed.py [--frames N] [--keep DIR]``
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from calib import ImageStack, calibrate, read_image
from dome.scene import SphereSpec, default_scene, hemisphere_directions, quantize, render


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--keep", help="folder to keep the rendered frames in (reused when present)")
    args = parser.parse_args()
    folder = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="rtiflow-bench-"))
    folder.mkdir(parents=True, exist_ok=True)
    scene = default_scene(6000, 4000, pixel_size_mm=0.025, supersample=2)
    scene = replace(scene, spheres=(SphereSpec((1600.0, 700.0), 250.0, "chrome"), SphereSpec((2400.0, 5300.0), 250.0, "black")))
    lights = hemisphere_directions(args.frames, min_elevation_deg=25.0)
    paths = [folder / f"led-{i + 1:03d}.png" for i in range(args.frames)]
    start = time.perf_counter()
    for path, light in zip(paths, lights):
        if not path.exists():
            cv2.imwrite(str(path), quantize(render(scene, light), bits=16)[..., ::-1], [cv2.IMWRITE_PNG_COMPRESSION, 1])
    print(f"frames ready in {time.perf_counter() - start:.1f} s ({folder})")
    times = []
    for path in paths:
        start = time.perf_counter()
        read_image(path)
        times.append(time.perf_counter() - start)
    decode = float(np.median(times))
    start = time.perf_counter()
    cal = calibrate(ImageStack(paths))
    total = time.perf_counter() - start
    error = np.degrees(np.arccos(np.clip(np.sum(cal.directions * lights, axis=1), -1, 1)))
    print(f"24 MP, {args.frames} frames, this machine: PNG decoding {decode:.2f} s per read")
    print(f"- spheres found automatically (two reads per frame): {total / args.frames:.2f} s per frame")
    given = [(*s.center, s.radius) for s in cal.spheres]
    start = time.perf_counter()
    calibrate(ImageStack(paths), spheres=given)
    known = time.perf_counter() - start
    print(f"- spheres given (one read per frame): {known / args.frames:.2f} s per frame")
    frames = [read_image(path) for path in paths]  # in memory: the calibration's own work
    start = time.perf_counter()
    calibrate(frames)
    memory = time.perf_counter() - start
    start = time.perf_counter()
    calibrate(frames, spheres=given)
    memory_known = time.perf_counter() - start
    del frames
    print(f"- frames already in memory: {memory / args.frames:.2f} s per frame (found), "
          f"{memory_known / args.frames:.2f} s per frame (given)")
    print(f"accuracy: mean {error.mean():.3f} deg, max {error.max():.3f} deg")
    if not args.keep:
        shutil.rmtree(folder)


if __name__ == "__main__":
    main()
