"""Encoder quality on real stacks: held-out and in-sample PSNR/SSIM and bundle size per method.

RealRTI items 3, 7 and 10 (their ``dirs.lp``), every 6th light held out of the fit (indices 5,
11, ...), JPEG quality 95, sRGB. Each configuration is encoded, written, read back and rendered
at every light with rtiflow's reference renderer (relight's Gaussian RBF kernel unless noted);
the table gives the mean over the three items. The reference tool's figures on the same split
(relight, sRGB mode, q95) are quoted for comparison.

Run ``python benchmarks/bench_encode_quality.py`` (a few minutes on a 2-core machine); it writes
``benchmarks/results/encode_quality.md``. Set ``RTIFLOW_DATASETS`` if the data is elsewhere.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from formats.lp import read_lp  # noqa: E402
from encode.bundle import read_bundle, write_bundle  # noqa: E402
from encode.encoder import encode_images, holdout_indices  # noqa: E402
from encode.images import match_images, read_image  # noqa: E402
from encode.quality import evaluate_bundle  # noqa: E402

DATASETS = Path(os.environ.get("RTIFLOW_DATASETS", ROOT / ".." / "shared" / "datasets"))
ITEMS = (3, 7, 10)
HOLDOUT = 6

#: (label, method, options, kernel, reference (held-out PSNR, KB) or None)
CONFIGS = [
    ("rbf 9", "rbf", {"planes": 9}, "sigma", None),
    ("rbf 18", "rbf", {"planes": 18}, "sigma", (26.52, 859)),
    ("rbf 27", "rbf", {"planes": 27}, "sigma", None),
    ("bilinear 18", "bilinear", {"planes": 18}, "sigma", (27.93, 871)),
    ("bilinear 27", "bilinear", {"planes": 27}, "sigma", None),
    ("ycc 18 (6,6)", "ycc", {"planes": 18}, "sigma", None),
    ("ptm 18", "ptm", {}, "sigma", None),
    ("lptm 9", "lptm", {}, "sigma", None),
    ("hsh 27", "hsh", {}, "sigma", (27.63, 479)),
]

#: Variants that document design choices (``--all``).
VARIANTS = [
    ("rbf 18, relight σ 0.125", "rbf", {"planes": 18, "sigma": 0.125}, "sigma", None),
    ("rbf 18, OpenLIME kernel", "rbf", {"planes": 18}, "adaptive", None),
    ("bilinear 18, relight σ 0.125 k 0.1", "bilinear", {"planes": 18, "sigma": 0.125, "regularisation": 0.1}, "sigma", None),
    ("bilinear 18, resolution 10", "bilinear", {"planes": 18, "resolution": 10}, "sigma", None),
    ("ycc 18 (6,6), rbf base", "ycc", {"planes": 18, "ycc_base": "rbf"}, "sigma", None),
    ("ycc 18 (10,4) ⚠ OpenLIME", "ycc", {"ycc_planes": (10, 4)}, "sigma", None),
    ("ycc 18 (10,4), rbf base", "ycc", {"ycc_planes": (10, 4), "ycc_base": "rbf"}, "sigma", None),
]


NOTES = [
    "## Reading it",
    "",
    "- RBF: sigma is cross-validated (leave-one-light-out, mean PSNR over lights) after the fit and",
    "  lands at 0.19–0.22 on these stacks (40–60 fit lights); relight's fixed 0.125 reproduces the",
    "  reference (≈26.7 held-out / 36.8 in-sample) and RelightLab's 0.125·100/N is wider still and",
    "  worse. OpenLIME ignores sigma (adaptive kernel): the same rbf 18 bundle scores lower there.",
    "- BILINEAR: the resampling is cross-validated the same way: relight's Gaussian prior (width σ)",
    "  or a low-order polynomial fit of the samples (HSH 4/9 terms, PTM) as the prior the grid nodes",
    "  are pulled toward, the Tikhonov weight k and a grid-Laplacian smoothing μ (encode.tuning).",
    "  The polynomial prior is what lifts item 7 (+5.9 dB held-out); the grid side stays 8",
    "  (relight's default). Half-and-half blends score more PSNR but lose SSIM on item 10.",
    "- YCC: the bilinear base beats the rbf base at held-out lights, so `ycc` is bilinear/mycc. The",
    "  default layout is NY = NC (viewer-safe); (10,4) is better but OpenLIME mis-renders it.",
    "- PTM/LPTM/HSH: a ridge on the non-constant terms is chosen by exact leave-one-light-out; it",
    "  is 0–0.02 (0 is relight's plain least squares) on the domes and 0.05–0.2 on the hand-held item 3,",
    "  which gains most (HSH +2 dB held-out there).",
    "",
]


def load(item: int):
    folder = DATASETS / "realrti" / f"item{item}"
    light_file = read_lp(folder / "dirs.lp")
    matched = match_images(folder, light_file.names, light_file.vectors, source="dirs.lp")
    images = np.stack([read_image(p) for p in matched.paths])
    return matched, images


def measure(matched, images, method, options, kernel, scratch: Path) -> dict:
    start = time.perf_counter()
    bundle = encode_images(matched.paths, matched.lights, method=method, holdout=HOLDOUT, **options)
    seconds = time.perf_counter() - start
    folder = write_bundle(scratch / f"b{time.monotonic_ns()}", bundle)
    size_kb = sum(f.stat().st_size for f in folder.iterdir()) / 1024
    back = read_bundle(folder)
    held = holdout_indices(len(matched.paths), HOLDOUT)
    result = evaluate_bundle(back, images, matched.lights, holdout=held, rbf_kernel=kernel)
    return {
        "kb": size_kb,
        "in_psnr": result["in_sample"]["psnr_mean"],
        "in_ssim": result["in_sample"]["ssim_mean"],
        "held_psnr": result["held_out"]["psnr_mean"],
        "held_ssim": result["held_out"]["ssim_mean"],
        "seconds": seconds,
        "sigma": back.info.sigma,
        "prior": bundle.info.extra.get("prior", {}),
    }


def table(rows: list[tuple[str, list[dict], tuple | None]]) -> list[str]:
    lines = [
        "| config | bundle KB | in-sample PSNR | in-sample SSIM | held-out PSNR | held-out SSIM | reference held-out PSNR @ KB | Δ held-out |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for label, per_item, ref in rows:
        mean = {k: float(np.mean([r[k] for r in per_item])) for k in ("kb", "in_psnr", "in_ssim", "held_psnr", "held_ssim")}
        ref_text = f"{ref[0]:.2f} @ {ref[1]}" if ref else "–"
        delta = f"{mean['held_psnr'] - ref[0]:+.2f} dB" if ref else "–"
        lines.append(
            f"| {label} | {mean['kb']:.0f} | {mean['in_psnr']:.2f} | {mean['in_ssim']:.4f} | "
            f"{mean['held_psnr']:.2f} | {mean['held_ssim']:.4f} | {ref_text} | {delta} |"
        )
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--all", action="store_true", help="also run the design-choice variants")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "encode_quality.md")
    args = parser.parse_args(argv)
    if not (DATASETS / "realrti").is_dir():
        print(f"skipped: {DATASETS / 'realrti'} not found (set RTIFLOW_DATASETS)")
        return 0
    configs = CONFIGS + (VARIANTS if args.all else [])
    results = {label: [] for label, *_ in configs}
    details = []
    with tempfile.TemporaryDirectory(prefix="rtiflow-bench-") as scratch:
        for item in ITEMS:
            matched, images = load(item)
            for label, method, options, kernel, _ in configs:
                r = measure(matched, images, method, options, kernel, Path(scratch))
                results[label].append(r)
                widths = f"σ {r['sigma']:.3f}" if r["sigma"] else ""
                prior = r["prior"]
                if prior:
                    widths += f" prior σ {prior['sigma']:.3f} k {prior['regularisation']:g}"
                    if prior.get("blend"):
                        widths += f", {prior['polynomial']} prior"
                    if prior.get("smoothing"):
                        widths += f", smoothing μ {prior['smoothing']:g}"
                details.append(
                    f"| item{item} | {label} | {r['kb']:.0f} | {r['in_psnr']:.2f} | {r['held_psnr']:.2f} | "
                    f"{r['held_ssim']:.4f} | {r['seconds']:.1f} | {widths.strip()} |"
                )
                print(details[-1], flush=True)
    rows = [(label, results[label], ref) for label, _, _, _, ref in configs]
    text = [
        "# Encoder quality on RealRTI items 3, 7, 10",
        "",
        f"Every {HOLDOUT}th light held out of the fit (indices {HOLDOUT - 1}, {2 * HOLDOUT - 1}, ...), JPEG q95, sRGB,",
        "renders by rtiflow's reference renderer (relight's Gaussian RBF kernel unless noted), PSNR/SSIM",
        "averaged over the lights of each item, then the mean over the three items. Sizes are whole",
        "bundle folders (planes + info.json). Reference: relight on the same split, sRGB mode, q95.",
        f"Generated by `benchmarks/bench_encode_quality.py{' --all' if args.all else ''}` on {time.strftime('%Y-%m-%d')}.",
        "",
        *table(rows),
        "",
        "## Per item",
        "",
        "| item | config | KB | in-sample PSNR | held-out PSNR | held-out SSIM | encode s | chosen widths |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | --- |",
        *details,
        "",
        *NOTES,
    ]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(text))
    print("\n".join(table(rows)))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
