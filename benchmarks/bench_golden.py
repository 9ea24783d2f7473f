"""Golden figures: our reader + renderer against relight's own renders of its own bundles.

Run ``python benchmarks/bench_golden.py`` from the repository root. It reads every bundle of
``../shared/datasets/relight-bundles`` (or ``$RTIFLOW_DATASETS/relight-bundles``), renders it at
relight's three golden lights and prints, per bundle, the mean and max absolute difference (8-bit
levels) against relight's C++ renders, plus read and render times. For RBF bundles it also
shows how far OpenLIME's adaptive kernel is from relight's sigma kernel (not a defect of ours:
the viewers disagree, reference §3.2.4).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from encode.bundle import read_bundle  # noqa: E402
from encode.render import render, to_uint8  # noqa: E402

LIGHTS = [(0.0, 0.0, 1.0), (0.5, 0.3, 0.8), (-0.6, 0.2, 0.77)]
BUNDLES = ["rbf27", "bilinear18", "ycc1044", "ptm", "lptm", "hsh", "demo"]
DEMO_CROP = (slice(1100, 1612), slice(1100, 1612))


def bundles_root() -> Path:
    env = os.environ.get("RTIFLOW_DATASETS")
    return (Path(env) if env else ROOT / ".." / "shared" / "datasets") / "relight-bundles"


def golden(folder: Path, index: int, demo: bool) -> np.ndarray:
    name = f"light_{index}_crop1100_1100_512.png" if demo else f"light_{index}.png"
    return np.asarray(Image.open(folder / "golden" / name).convert("RGB")).astype(np.int16)


def main() -> int:
    root = bundles_root()
    if not root.is_dir():
        print(f"relight reference bundles not found at {root}; set RTIFLOW_DATASETS")
        return 1
    header = (f"{'bundle':<11} {'type/space':<14} {'size':>9} {'planes':>6} {'read s':>7} "
              f"{'render s':>8} {'mean|d|':>8} {'max|d|':>6} {'differ %':>8} {'adaptive mean|d|':>16}")
    print(header)
    print("-" * len(header))
    for name in BUNDLES:
        folder = root / name
        start = time.perf_counter()
        bundle = read_bundle(folder)
        read_s = time.perf_counter() - start
        info = bundle.info
        demo = name == "demo"
        means, maxes, over, times, adaptive = [], [], [], [], []
        for index, light in enumerate(LIGHTS):
            start = time.perf_counter()
            image = render(bundle, light)  # the whole image, timed
            times.append(time.perf_counter() - start)
            if demo:
                image = image[DEMO_CROP]
            diff = np.abs(to_uint8(image, truncate=True).astype(np.int16) - golden(folder, index, demo))
            means.append(diff.mean())
            maxes.append(int(diff.max()))
            over.append(100.0 * (diff > 0).mean())
            if info.type == "rbf":
                other = render(bundle, light, rbf_kernel="adaptive", region=DEMO_CROP if demo else None)
                adaptive.append(np.abs(to_uint8(other, truncate=True).astype(np.int16)
                                       - golden(folder, index, demo)).mean())
        size = f"{info.width}x{info.height}"
        adaptive_text = f"{np.mean(adaptive):.3f}" if adaptive else "-"
        print(f"{name:<11} {info.type + '/' + info.colorspace:<14} {size:>9} {info.nplanes:>6} "
              f"{read_s:>7.2f} {np.mean(times):>8.3f} {np.mean(means):>8.1e} {max(maxes):>6} "
              f"{np.mean(over):>8.3f} {adaptive_text:>16}")
    print("\nmean|d|, max|d|: 8-bit levels against relight's truncated C++ renders, averaged "
          "(mean) or worst (max) over the 3 golden lights; differ %: share of values not identical;\n"
          "demo: the 512x512 crop only. Times: this machine, whole image, one light.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
