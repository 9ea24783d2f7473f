"""Viewer benchmark: time from navigation to the first complete frame, and bundle bytes per type.

    python benchmarks/bench_viewer.py [--runs 3] [--size 2048]

1. A 2048 × 2048, 18-plane bilinear bundle (cropped from the reference tool's ``demo`` bundle
   when ``../shared/datasets`` is there, synthetic with fine texture otherwise) is published and
   opened in headless Debian Chromium: the time from ``page.goto`` to ``rtiViewer.ready``
   (first complete frame) is measured in a fresh browser context each run (empty cache), in the
   fit view at 1280 × 800 and at 1:1, flat and as DeepZoom tiles. Chromium here draws with
   SwiftShader (software WebGL on the CPU); a real GPU is far faster. Under each row: the
   median of the viewer's own marks (``rtiViewer.timing``, ms since navigation): module start,
   bundle described, first images requested, last fetched, last decoded, ready.
2. Bytes per bundle type: rtiflow's encoder (``encode.encoder.encode_images``) on a real capture
   (RealRTI item3, 402 × 395, 72 lights), when the datasets are there.

Prints a table; nothing is asserted (speed goals are benchmarks, not tests).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from publish.server import serve_site  # noqa: E402
from publish.site import publish_bundle  # noqa: E402

DATASETS = Path(os.environ.get("RTIFLOW_DATASETS", ROOT / ".." / "shared" / "datasets"))
CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
]


def crop_demo(out: Path, size: int) -> Path | None:
    """A size × size crop of the reference demo bundle (bilinear, 18 planes), or None."""
    source = DATASETS / "relight-bundles" / "demo"
    if not (source / "info.json").is_file():
        return None
    out.mkdir(parents=True)
    info = json.loads((source / "info.json").read_text())
    x0 = (info["width"] - size) // 2
    y0 = (info["height"] - size) // 2
    for j in range(6):
        with Image.open(source / f"plane_{j}.jpg") as plane:
            plane.crop((x0, y0, x0 + size, y0 + size)).save(
                out / f"plane_{j}.jpg", quality=95, subsampling=0, keep_rgb=True, optimize=True)
    info["width"] = info["height"] = size
    (out / "info.json").write_text(json.dumps(info))
    return out


def synthetic(out: Path, size: int) -> Path:
    from encode.bundle import Bundle, BundleInfo, write_bundle
    from encode.quantise import quantise_basis

    rng = np.random.default_rng(0)
    rows, cols = np.mgrid[0:size, 0:size] / size
    planes = np.empty((size, size, 18), np.uint8)
    for p in range(18):
        field = 128 + 60 * np.sin(2 * np.pi * (rng.uniform(1, 4) * cols + rng.uniform(1, 4) * rows))
        planes[..., p] = np.clip(field + rng.normal(0, 12, (size, size)), 0, 255)
    vectors = rng.normal(size=(18, 64, 3))
    vectors /= np.linalg.norm(vectors.reshape(18, -1), axis=1)[:, None, None]
    basis, multipliers = quantise_basis(rng.uniform(60, 200, (64, 3)), vectors)
    info = BundleInfo(type="bilinear", colorspace="mrgb", width=size, height=size, nplanes=18,
                      scale=np.full(18, 2.0), bias=np.full(18, 0.5), lights=np.zeros((0, 3)),
                      range=multipliers, basis=basis, resolution=8)
    return write_bundle(out, Bundle(info, planes))


MARKS = ("start", "opened", "requested", "lastFetched", "lastDecoded", "ready")


def first_frame_times(browser, url: str, runs: int, viewport, marks=None) -> list[float]:
    """Seconds from ``page.goto`` to ``rtiViewer.ready``; ``rtiViewer.timing`` of each run is
    appended to ``marks`` when given."""
    times = []
    for _ in range(runs):
        context = browser.new_context(viewport=viewport, device_scale_factor=1)
        page = context.new_page()
        start = time.perf_counter()
        page.goto(url)
        page.wait_for_function("window.rtiViewer !== undefined")
        page.evaluate("window.rtiViewer.ready")
        times.append(time.perf_counter() - start)
        if marks is not None:
            marks.append(page.evaluate("window.rtiViewer.timing"))
        context.close()
    return times


def bundle_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.iterdir() if p.is_file())


def bytes_per_type(work: Path) -> list[tuple[str, str, int, int]]:
    capture = DATASETS / "realrti" / "item3"
    if not (capture / "dirs.lp").is_file():
        return []
    from formats.lp import read_lp
    from encode.bundle import write_bundle
    from encode.encoder import encode_images
    from encode.images import match_images

    lp = read_lp(capture / "dirs.lp")
    matched = match_images(capture, lp.names, lp.vectors)
    out = []
    for method in ("ptm", "lptm", "hsh", "rbf", "bilinear", "ycc"):
        bundle = encode_images(matched.paths, matched.lights, method=method, workers=2)
        folder = write_bundle(work / f"item3-{method}", bundle)
        info = bundle.info
        out.append((method, f"{info.type}/{info.colorspace} {info.nplanes}", bundle_bytes(folder), info.width * info.height))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--size", type=int, default=2048)
    parser.add_argument("--no-bytes", action="store_true", help="skip the encoder run for bytes per type")
    args = parser.parse_args(argv)
    from playwright.sync_api import sync_playwright

    work = Path(tempfile.mkdtemp(prefix="bench-viewer-"))
    try:
        bundle = crop_demo(work / "bundle", args.size)
        origin = "crop of the reference demo bundle (real data)"
        if bundle is None:
            bundle = synthetic(work / "bundle", args.size)
            origin = "synthetic planes with fine texture"
        site = work / "site"
        publish_bundle(bundle, site, "flat", tiles=False)
        publish_bundle(bundle, site, "tiled", tiles=True)
        print(f"bundle: {args.size}x{args.size}, 18 planes bilinear/mrgb, {origin}, {bundle_bytes(bundle) / 1e6:.1f} MB")
        print("browser: Debian Chromium headless, WebGL 2 on SwiftShader (software rendering on the CPU)")
        print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} CPUs")
        with serve_site(site) as (_server, url), sync_playwright() as p:
            browser = p.chromium.launch(executable_path="/usr/bin/chromium", headless=True, args=CHROMIUM_ARGS)
            print(f"{'layout':8} {'view':22} {'first complete frame, s (runs)':34} median")
            for layout in ("flat", "tiled"):
                for label, query, viewport in (("fit, 1280x800", "", {"width": 1280, "height": 800}),
                                               ("1:1, 1280x800", "?view=1:1", {"width": 1280, "height": 800})):
                    marks = []
                    times = first_frame_times(browser, f"{url}{layout}/index.html{query}", args.runs, viewport, marks)
                    print(f"{layout:8} {label:22} {', '.join(f'{t:.2f}' for t in times):34} {statistics.median(times):.2f}")
                    steps = {m: statistics.median(t.get(m, 0) for t in marks) for m in MARKS}
                    print(f"{'':8} median ms since navigation: " + ", ".join(f"{m} {v:.0f}" for m, v in steps.items()))
            browser.close()
        print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        if not args.no_bytes:
            rows = bytes_per_type(work)
            if rows:
                print("\nbytes per bundle type (rtiflow encoder, RealRTI item3 402x395, 72 lights, quality 95):")
                for method, kind, size, pixels in rows:
                    print(f"  {method:9} {kind:16} {size / 1024:8.1f} KiB  {size / pixels:5.2f} B/pixel")
            else:
                print("\nbytes per type: skipped (no ../shared/datasets/realrti/item3)")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
