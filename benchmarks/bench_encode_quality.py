"""Encoder quality on real stacks: held-out and in-sample PSNR/SSIM, bundle size and encode time.

RealRTI items 3, 7 and 10 (their ``dirs.lp``), every 6th light held out of the fit (indices 5,
11, ...), sRGB. Each configuration is encoded with the encoder's default JPEG rate control
(``quality=None``: at most 0.1 dB of in-sample PSNR spent on the JPEGs) and again with every plane
at quality 95, written, read back and rendered at every light with rtiflow's reference renderer
(relight's Gaussian RBF kernel unless noted); the table gives the mean over the three items. The
reference tool's figures on the same split (relight, sRGB mode, q95) are quoted for comparison.
"bilinear 18, former prior" is the BILINEAR default before the kriging prior (the Gaussian /
polynomial prior search at relight's 8×8 grid), selected with ``EncodeOptions(prior="gaussian")``.

Run ``python benchmarks/bench_encode_quality.py [--all]`` (about 5 minutes on a 2-core machine,
10 with ``--all``); it writes ``benchmarks/results/encode_quality.md``. Set ``RTIFLOW_DATASETS``
if the data is elsewhere.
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
from encode.tuning import choose_bilinear_prior, choose_kriging_prior  # noqa: E402

DATASETS = Path(os.environ.get("RTIFLOW_DATASETS", ROOT / ".." / "shared" / "datasets"))
ITEMS = (3, 7, 10)
HOLDOUT = 6

#: JPEG qualities each configuration runs at: None is the default rate control.
QUALITIES = (None, 95)
FORMER = {"prior": "gaussian", "resolution": 8}  # the BILINEAR default before the kriging prior

#: (label, method, options, kernel, reference (held-out PSNR, KB) at q95, or None)
CONFIGS = [
    ("bilinear 18, former prior (8×8)", "bilinear", {"planes": 18, **FORMER}, "sigma", (27.93, 871)),
    ("bilinear 12", "bilinear", {"planes": 12}, "sigma", None),
    ("bilinear 18", "bilinear", {"planes": 18}, "sigma", (27.93, 871)),
    ("bilinear 24", "bilinear", {"planes": 24}, "sigma", None),
    ("hsh 27", "hsh", {}, "sigma", (27.63, 479)),
    ("rbf 18", "rbf", {"planes": 18}, "sigma", (26.52, 859)),
    ("ycc 18 (6,6)", "ycc", {"planes": 18}, "sigma", None),
]

#: Variants that document design choices (``--all``), at the default rate control.
VARIANTS = [
    ("bilinear 18, former prior at 12×12", "bilinear", {"planes": 18, "prior": "gaussian"}, "sigma", None),
    ("bilinear 18, kriging prior at 8×8", "bilinear", {"planes": 18, "resolution": 8}, "sigma", None),
    ("bilinear 18, kriging prior at 16×16", "bilinear", {"planes": 18, "resolution": 16}, "sigma", None),
    ("bilinear 27", "bilinear", {"planes": 27}, "sigma", None),
    ("ycc 18 (6,6), former prior (8×8)", "ycc", {"planes": 18, **FORMER}, "sigma", None),
    ("ycc 18 (6,6), rbf base", "ycc", {"planes": 18, "ycc_base": "rbf"}, "sigma", None),
    ("ycc 18 (10,4) ⚠ OpenLIME", "ycc", {"ycc_planes": (10, 4)}, "sigma", None),
    ("rbf 9", "rbf", {"planes": 9}, "sigma", None),
    ("rbf 27", "rbf", {"planes": 27}, "sigma", None),
    ("rbf 18, relight σ 0.125", "rbf", {"planes": 18, "sigma": 0.125}, "sigma", None),
    ("rbf 18, OpenLIME kernel", "rbf", {"planes": 18}, "adaptive", None),
    ("ptm 18", "ptm", {}, "sigma", None),
    ("lptm 9", "lptm", {}, "sigma", None),
]


NOTES = [
    "## Reading it",
    "",
    "- BILINEAR: the resampling prior is a Gaussian-process (kriging) interpolation of each pixel's",
    "  light samples at the grid nodes, with no mean, an HSH mean of 4 or 9 terms or the PTM terms",
    "  (encode.resample); its length, nugget and mean and the Tikhonov and smoothing weights of the",
    "  correction are chosen by leave-one-light-out among 96 candidates (encode.tuning), on a 12×12",
    "  grid. The bundle stays a plain bilinear/mrgb one: only the resampling matrix changed. The",
    "  former default (relight's Gaussian kernel or a polynomial fit as the prior, 8×8) is the first",
    "  row; at 12×12 it gains 0.6 dB but stays behind kriging (variants), and its best candidate",
    "  never wins the cross-validation against kriging's (table above). The held-out PSNR gain is",
    "  on every item; the held-out SSIM rises on items 3 and 7 and falls on item 10 (coin, fine",
    "  detail), where kriging's choice trades 0.016 SSIM for 0.8 dB.",
    "- Rate control (the default) chooses a quality per plane image so that the JPEGs cost at most",
    "  0.1 dB of in-sample PSNR; the q95 rows show what uniform quality 95 costs in bytes.",
    "- RBF: sigma is cross-validated (leave-one-light-out, mean PSNR over lights) after the fit;",
    "  relight's fixed 0.125 and RelightLab's 0.125·100/N are worse at held-out lights. OpenLIME",
    "  ignores sigma (adaptive kernel): the same rbf 18 bundle scores lower there.",
    "- YCC: bilinear/mycc, with the same prior search as BILINEAR; the default layout is NY = NC",
    "  (viewer-safe); (10,4) is better but OpenLIME mis-renders it.",
    "- PTM/LPTM/HSH: a ridge on the non-constant terms is chosen by exact leave-one-light-out.",
    "",
]


def describe(r: dict) -> str:
    """The chosen kernel widths / prior of one encode, and the plane qualities, as text."""
    prior, parts = r["prior"], []
    if r["sigma"]:
        parts.append(f"σ {r['sigma']:.3f}")
    if prior.get("family") == "kriging":
        parts.append(f"kriging {prior['mean']} ℓ {prior['length']:g} ν {prior['noise']:g} "
                     f"k {prior['regularisation']:g} μ {prior['smoothing']:g}")
    elif prior:
        text = f"gaussian σ {prior['sigma']:.3f} k {prior['regularisation']:g}"
        if prior.get("blend"):
            text += f", {prior['polynomial']} prior"
        if prior.get("smoothing"):
            text += f", μ {prior['smoothing']:g}"
        parts.append(text)
    q = r["plane_quality"]
    if q:
        parts.append(f"q {min(q)}–{max(q)}" if min(q) != max(q) else f"q {q[0]}")
    return "; ".join(parts)


def load(item: int):
    folder = DATASETS / "realrti" / f"item{item}"
    light_file = read_lp(folder / "dirs.lp")
    matched = match_images(folder, light_file.names, light_file.vectors, source="dirs.lp")
    images = np.stack([read_image(p) for p in matched.paths])
    return matched, images


#: Stacks on which the two prior families' cross-validations are compared (fit lights only).
CV_SETS = [(f"item{i}", ("realrti", f"item{i}")) for i in ITEMS] + [
    (f"SynthRTI {kind}", ("synthrti", kind, "Object1", "material1", "Dome")) for kind in ("Single", "Multi")
]
CV_RESOLUTION = 12
CV_SAMPLE = 32 * 2**20 // (12 * CV_RESOLUTION**2)  # the encoder's default 32 MB sample at 12×12


def cross_validation(name: str, parts) -> str:
    """The best leave-one-light-out PSNR of each prior family (and of kriging's smaller mean sets)."""
    folder = DATASETS.joinpath(*parts)
    light_file = read_lp(folder / "dirs.lp")
    matched = match_images(folder, light_file.names, light_file.vectors, source="dirs.lp")
    lights = np.asarray(matched.lights, dtype=np.float64)
    lights /= np.linalg.norm(lights, axis=1, keepdims=True)
    fit = np.arange(len(lights))
    if parts[0] == "realrti":
        fit = np.setdiff1d(fit, holdout_indices(len(lights), HOLDOUT))
    images = np.stack([read_image(matched.paths[j]) for j in fit])
    flat = images.reshape(len(fit), -1, 3)
    pick = np.sort(np.random.default_rng(0).choice(flat.shape[1], min(flat.shape[1], CV_SAMPLE), replace=False))
    sample = flat[:, pick].transpose(1, 0, 2)
    ell = lights[fit]
    scores = []
    for means in (("none", "hsh4"), ("none", "hsh4", "hsh9"), None):
        kw = {} if means is None else {"means": means}
        t = choose_kriging_prior(sample, ell, CV_RESOLUTION, **kw)
        scores.append(f"{t.psnr:.2f} ({t.value[0]})")
    g = choose_bilinear_prior(sample, ell, CV_RESOLUTION)
    gauss = f"{g.psnr:.2f} ({g.value[3]} prior)" if g.value[2] else f"{g.psnr:.2f} (σ {g.value[0]:.3f})"
    return f"| {name} | {len(fit)} | " + " | ".join(scores) + f" | {gauss} |"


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
        "plane_quality": bundle.info.extra.get("rate", {}).get("plane_quality", []),
    }


def quality_label(quality) -> str:
    return "rate control" if quality is None else f"q{quality}"


def table(rows) -> list[str]:
    lines = [
        "| config | JPEG | bundle KB | in-sample PSNR | in-sample SSIM | held-out PSNR | held-out SSIM | encode s | reference held-out PSNR @ KB | Δ held-out |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for label, quality, per_item, ref in rows:
        mean = {k: float(np.mean([r[k] for r in per_item]))
                for k in ("kb", "in_psnr", "in_ssim", "held_psnr", "held_ssim", "seconds")}
        ref = ref if quality == 95 else None
        ref_text = f"{ref[0]:.2f} @ {ref[1]}" if ref else "–"
        delta = f"{mean['held_psnr'] - ref[0]:+.2f} dB" if ref else "–"
        lines.append(
            f"| {label} | {quality_label(quality)} | {mean['kb']:.0f} | {mean['in_psnr']:.2f} | {mean['in_ssim']:.4f} | "
            f"{mean['held_psnr']:.2f} | {mean['held_ssim']:.4f} | {mean['seconds']:.2f} | {ref_text} | {delta} |"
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
    runs = [(label, q, method, options, kernel, ref) for label, method, options, kernel, ref in CONFIGS
            for q in QUALITIES]
    if args.all:
        runs += [(label, None, method, options, kernel, ref) for label, method, options, kernel, ref in VARIANTS]
    results = {(label, q): [] for label, q, *_ in runs}
    details = []
    with tempfile.TemporaryDirectory(prefix="rtiflow-bench-") as scratch:
        for item in ITEMS:
            matched, images = load(item)
            for label, q, method, options, kernel, _ in runs:
                r = measure(matched, images, method, {**options, "quality": q}, kernel, Path(scratch))
                results[(label, q)].append(r)
                details.append(
                    f"| item{item} | {label} | {quality_label(q)} | {r['kb']:.0f} | {r['in_psnr']:.2f} | "
                    f"{r['held_psnr']:.2f} | {r['held_ssim']:.4f} | {r['seconds']:.1f} | {describe(r)} |"
                )
                print(details[-1], flush=True)
    cv = []
    for name, parts in CV_SETS:
        if (DATASETS.joinpath(*parts) / "dirs.lp").is_file():
            cv.append(cross_validation(name, parts))
            print(cv[-1], flush=True)
    rows = [(label, q, results[(label, q)], ref) for label, q, _, _, _, ref in runs]
    text = [
        "# Encoder quality on RealRTI items 3, 7, 10",
        "",
        f"Every {HOLDOUT}th light held out of the fit (indices {HOLDOUT - 1}, {2 * HOLDOUT - 1}, ...), sRGB,",
        "renders by rtiflow's reference renderer (relight's Gaussian RBF kernel unless noted), PSNR/SSIM",
        "averaged over the lights of each item, then the mean over the three items. JPEG: the default",
        "rate control (at most 0.1 dB of in-sample PSNR spent on the JPEGs) or every plane at q95.",
        "Sizes are whole bundle folders (planes + info.json); encode s is `encode_images` alone",
        "(decode, fit, cross-validation, projection, rate control), 2 workers on a shared 2-core machine.",
        "Reference: relight on the same split, sRGB mode, q95.",
        f"Generated by `benchmarks/bench_encode_quality.py{' --all' if args.all else ''}` on {time.strftime('%Y-%m-%d')}.",
        "",
        *table(rows),
        "",
        "## Cross-validation of the two prior families at 12×12",
        "",
        "Best mean leave-one-light-out PSNR (dB) over each search, with the chosen mean or prior, on",
        f"the fit lights of each stack and a {CV_SAMPLE}-pixel sample (the encoder's default at 12×12):",
        "the kriging search with the means {none, hsh4}, with hsh9 added, and the default (all four:",
        "+ ptm), then the former Gaussian/polynomial search (`prior=\"gaussian\"`). SynthRTI: the",
        "`Dome` lights of `Object1/material1`.",
        "",
        "| stack | fit lights | kriging none/hsh4 | + hsh9 | kriging (default) | former prior |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
        *cv,
        "",
        "## Per item",
        "",
        "| item | config | JPEG | KB | in-sample PSNR | held-out PSNR | held-out SSIM | encode s | chosen prior / widths; plane qualities |",
        "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | --- |",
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
