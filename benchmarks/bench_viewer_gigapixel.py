"""Viewer benchmark on a 100-megapixel DeepZoom bundle: first frame, tiles fetched, browser memory.

    python benchmarks/bench_viewer_gigapixel.py [--size 10000] [--runs 2] [--unbounded] [--fallbacks 2,1,0]
        [--work DIR] [--out benchmarks/results/viewer_gigapixel.md]

1. A ``size`` × ``size`` PTM bundle (lrgb, 6 planes in two JPEGs: a raw base colour and the
   luminance terms a0, a1, a2) is made procedurally, with per-pixel texture, straight as
   DeepZoom pyramids: each plane image is computed in bands of rows into a file-backed
   ``numpy.memmap`` and cut with :func:`publish.tiles.write_pyramid`, so the process holds
   about one level below the full one (a quarter of a plane), never the 100 MP planes in RAM.
2. It is published with :func:`publish.publish_bundle` (the check reads every tile, the copy is
   fsync'd) and served with :func:`publish.serve_site`.
3. Headless Debian Chromium (WebGL 2 on SwiftShader: software rendering on the two CPUs) opens
   it at 1280 × 800 in a fresh context per run, in the fit view and at 1:1 (100 %), and reports
   per run: seconds from ``page.goto`` to ``rtiViewer.ready`` (first complete frame), tile
   requests for it, the JS heap (CDP ``Performance.getMetrics`` after a forced GC), the
   renderer and GPU processes' RSS and PSS (``/proc``, Chromium's children found by their
   ``--type=``), and the viewer's tile cache (``rtiViewer.tileStats``).
4. A tour from the 1:1 view: a serpentine over the whole image at 100 % (every view waits for
   its complete frame), then zooms (200 %, 50 %, 25 %, fit, 100 % elsewhere); memory after every
   step (the largest and the last are reported), tiles fetched, textures evicted.
   ``--unbounded`` repeats the tour with the largest cache (``cache=4096``) for comparison;
   ``--fallbacks 1,2,0`` runs one tour per value of the viewer's ``fallback=N`` (the levels
   coarser asked for first on a pan; 0: none).

Nothing is asserted (speed and memory goals are benchmarks, not tests); the figures depend on
the load of the machine, which is printed beside them.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from encode.bundle import BundleInfo  # noqa: E402
from formats.info_json import format_info  # noqa: E402
from publish.server import serve_site  # noqa: E402
from publish.site import publish_bundle  # noqa: E402
from publish.tiles import deepzoom_levels, write_pyramid  # noqa: E402

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
]
VIEWPORT = {"width": 1280, "height": 800}
TILE = 256
TILE_URL = re.compile(r"/plane_(\d+)_files/(\d+)/(\d+)_(\d+)\.jpg$")
BAND_ROWS = 512


# ------------------------------------------------------------------ the bundle


def plane_rows(j: int, y0: int, y1: int, width: int) -> np.ndarray:
    """Rows ``y0:y1`` of plane image ``j`` (0: base colour, 1: a0, a1, a2), uint8 (rows, width, 3)."""
    y, x = np.mgrid[y0:y1, 0:width].astype(np.float32)
    xi, yi = x.astype(np.uint32), y.astype(np.uint32)
    noise = ((((xi * np.uint32(73856093)) ^ (yi * np.uint32(19349663))) >> np.uint32(7)) % np.uint32(25)).astype(np.float32) - 12
    if j == 0:
        fields = (128 + 80 * np.sin(x / 53) * np.cos(y / 71) + noise, 128 + 80 * np.sin((x + y) / 97) - noise,
                  100 + 60 * np.cos(x / 29 - y / 43) + noise)
    else:
        fields = (180 + 40 * np.sin(x / 211 + y / 157), 128 + 40 * np.sin(y / 89) + noise / 2,
                  128 + 40 * np.cos(x / 131) - noise / 2)
    out = np.empty((y1 - y0, width, 3), np.uint8)
    for c, field in enumerate(fields):
        out[..., c] = np.clip(np.rint(field), 0, 255)
    return out


def make_bundle(folder: Path, scratch: Path, size: int) -> dict:
    """Write the procedural DeepZoom bundle into ``folder``; return what it cost."""
    folder.mkdir(parents=True)
    info = BundleInfo(type="ptm", colorspace="lrgb", width=size, height=size, nplanes=6,
                      scale=np.array([1, 1, 1, 1, 2, 2], float), bias=np.array([0, 0, 0, 0, 0.5, 0.5]),
                      lights=np.array([[0.0, 0.0, 1.0]]))
    start = time.perf_counter()
    for j in range(2):
        path = scratch / f"plane_{j}.u8"
        plane = np.memmap(path, dtype=np.uint8, mode="w+", shape=(size, size, 3))
        for y0 in range(0, size, BAND_ROWS):
            plane[y0 : y0 + BAND_ROWS] = plane_rows(j, y0, min(size, y0 + BAND_ROWS), size)
        plane.flush()
        write_pyramid(plane, folder, f"plane_{j}", tile_size=TILE, quality=95)
        del plane
        path.unlink()
    (folder / "info.json").write_text(format_info(info), encoding="utf-8")
    tiles = sum(cols * rows for _, _, cols, rows in deepzoom_levels(size, size, TILE)) * 2
    files = list(folder.rglob("*.jpg"))
    return {"seconds": time.perf_counter() - start, "tiles": tiles, "bytes": sum(p.stat().st_size for p in files),
            "max_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


# ------------------------------------------------------------------ browser processes


def _children(pid: int) -> list[int]:
    """Every descendant of ``pid`` (from /proc/*/stat's parent ids)."""
    parents = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            parents[int(entry)] = int(stat.rsplit(")", 1)[1].split()[1])
    out, frontier = [], [pid]
    while frontier:
        p = frontier.pop()
        kids = [c for c, parent in parents.items() if parent == p]
        out += kids
        frontier += kids
    return out


def _memory_kib(pid: int) -> tuple[int, int]:
    """(RSS, PSS) of ``pid`` in KiB, (0, 0) if it is gone."""
    try:
        rss = int(re.search(r"VmRSS:\s+(\d+)", Path(f"/proc/{pid}/status").read_text()).group(1))
        pss = int(re.search(r"^Pss:\s+(\d+)", Path(f"/proc/{pid}/smaps_rollup").read_text(), re.M).group(1))
        return rss, pss
    except (OSError, AttributeError):
        return 0, 0


def chromium_memory() -> dict:
    """RSS and PSS (MiB) of Chromium's processes below this one, by kind.

    ``renderer`` is the largest renderer (the page's; spare renderers hold a few tens of MiB),
    ``gpu`` the GPU process (SwiftShader keeps every texture there, in ordinary memory),
    ``total`` every Chromium process.
    """
    out = {"renderer": (0, 0), "gpu": (0, 0), "total": [0, 0]}
    for pid in _children(os.getpid()):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ")
        except OSError:
            continue
        if b"chrom" not in cmd.split(b" ", 1)[0]:  # Chromium's children rewrite argv as one string
            continue
        rss, pss = _memory_kib(pid)
        out["total"][0] += rss
        out["total"][1] += pss
        found = re.search(rb"--type=(\S+)", cmd)
        kind = found.group(1).decode() if found else "browser"
        if kind == "renderer" and rss > out["renderer"][0]:
            out["renderer"] = (rss, pss)
        elif kind == "gpu-process":
            out["gpu"] = (rss, pss)
    return {k: (v[0] / 1024, v[1] / 1024) for k, v in out.items()}


def measure(page, cdp) -> dict:
    """The page's JS heap after a GC, Chromium's memory, and the viewer's tile cache."""
    cdp.send("HeapProfiler.collectGarbage")
    metrics = {m["name"]: m["value"] for m in cdp.send("Performance.getMetrics")["metrics"]}
    return {"heap_mib": metrics.get("JSHeapUsedSize", 0) / 2**20, "heap_total_mib": metrics.get("JSHeapTotalSize", 0) / 2**20,
            "proc": chromium_memory(), "tiles": page.evaluate("window.rtiViewer.tileStats")}


# ------------------------------------------------------------------ runs


def open_viewer(browser, url: str):
    context = browser.new_context(viewport=VIEWPORT, device_scale_factor=1)
    page = context.new_page()
    page.requests = []
    page.on("request", lambda r: page.requests.append(r.url))
    cdp = context.new_cdp_session(page)
    cdp.send("Performance.enable")
    start = time.perf_counter()
    page.goto(url)
    page.wait_for_function("window.rtiViewer !== undefined")
    page.evaluate("window.rtiViewer.ready")
    seconds = time.perf_counter() - start
    return context, page, cdp, seconds


def tile_levels(urls) -> dict:
    out = {}
    for m in filter(None, map(TILE_URL.search, urls)):
        level = int(m.group(2))
        out[level] = out.get(level, 0) + 1
    return dict(sorted(out.items()))


def tour_views(size: int) -> list:
    """A serpentine at 100 % over the whole image, then zooms."""
    xs = list(range(0, size - VIEWPORT["width"] // 2, 2000))
    ys = list(range(0, size - VIEWPORT["height"] // 2, 2000))
    views = []
    for i, y in enumerate(ys):
        for x in (xs if i % 2 == 0 else xs[::-1]):
            views.append({"scale": 1, "x": x, "y": y})
    views += [{"scale": 2, "x": size / 2, "y": size / 2}, {"scale": 0.5, "x": size / 4, "y": size / 4},
              {"scale": 0.25, "x": 0, "y": 0}, "fit", {"scale": 1, "x": size - 1280, "y": 0}]
    return views


def jump_views(size: int) -> list:
    """Ten jumps at 100 % to regions not seen yet (two rows of five, 2000 pixels apart)."""
    return [{"scale": 1, "x": x, "y": y} for y in (0, size * 2 // 5) for x in range(0, size - 1000, 2000)][:10]


def run_tour(browser, url: str, size: int, cache: int | None, fallback: int | None = None, views=None) -> dict:
    query = "?view=1:1" + (f"&cache={cache}" if cache else "") + (f"&fallback={fallback}" if fallback is not None else "")
    context, page, cdp, first = open_viewer(browser, url + query)
    try:
        start_mem = measure(page, cdp)
        page.requests.clear()
        draws0 = page.evaluate("window.rtiViewer.stats.draws - window.rtiViewer.stats.frames")
        samples, steps = [], []
        views = views or tour_views(size)
        for view in views:
            t0 = time.perf_counter()
            page.evaluate("(v) => window.rtiViewer.setView(v)", view)
            steps.append(time.perf_counter() - t0)
            samples.append(measure(page, cdp))
        seconds = sum(steps)
        return {"first": first, "start": start_mem, "samples": samples, "end": samples[-1], "seconds": seconds,
                "step_median": statistics.median(steps),
                "partials": page.evaluate("window.rtiViewer.stats.draws - window.rtiViewer.stats.frames") - draws0,
                "views": len(views), "requests": tile_levels(page.requests)}
    finally:
        context.close()


def first_frames(browser, url: str, query: str, runs: int) -> list[dict]:
    out = []
    for _ in range(runs):
        context, page, cdp, seconds = open_viewer(browser, url + query)
        try:
            timing = page.evaluate("window.rtiViewer.timing")
            mem = measure(page, cdp)
            out.append({"seconds": seconds, "requests": tile_levels(page.requests), "timing": timing, **mem,
                        "level": page.evaluate("window.rtiViewer.tileStats.byLevel")})
        finally:
            context.close()
    return out


# ------------------------------------------------------------------ report


def _mib(pair) -> str:
    return f"{pair[0]:.0f} / {pair[1]:.0f}"


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def report(args, made, published_s, cases, tours, chromium_version, loads) -> str:
    size = args.size
    levels = deepzoom_levels(size, size, TILE)
    lines = [
        f"# Viewer on a {size * size / 1e6:.0f}-megapixel DeepZoom bundle: first frame, tiles, memory",
        "",
        f"Generated by `python benchmarks/bench_viewer_gigapixel.py --size {size} --runs {args.runs}"
        f"{' --unbounded' if args.unbounded else ''}"
        f"{' --fallbacks ' + ','.join('default' if f is None else str(f) for f in args.fallbacks) if args.fallbacks != [None] else ''}"
        f"{' --jumps ' + ','.join(map(str, args.jumps)) if args.jumps else ''}` on {dt.date.today().isoformat()}. Machine: {os.cpu_count()} CPUs "
        f"shared with other jobs, load average {loads[0]} before, {loads[1]} after; {chromium_version}, headless, "
        "WebGL 2 on SwiftShader (software rendering on the CPU: a real GPU draws and uploads far faster, and keeps "
        "textures in its own memory instead of the GPU process's RSS).",
        "",
        f"Bundle: {size} × {size}, PTM lrgb 6 planes (2 JPEGs a tile), {len(levels)} levels of {TILE}-pixel tiles "
        f"({levels[-1][2]} × {levels[-1][3]} at full resolution), {made['tiles']} tiles, {made['bytes'] / 1e6:.0f} MB, "
        f"procedural with per-pixel texture. Written as pyramids from a memmap in {made['seconds']:.0f} s "
        f"(peak RSS of the benchmark process {made['max_rss_mib']:.0f} MiB; one plane image is "
        f"{size * size * 3 / 2**20:.0f} MiB), published (checked, copied, fsync'd) in {published_s:.0f} s.",
        "",
        "Viewport 1280 × 800 (canvas a little smaller: the toolbar), device pixel ratio 1, a fresh browser context "
        "per run (nothing cached). Memory: JS heap used after a forced GC (CDP `Performance.getMetrics`); RSS / PSS "
        "in MiB of the page's renderer process and of the GPU process (`/proc`), and of all Chromium processes.",
        "",
        "## First complete frame",
        "",
        "| view | first frame, s (runs) | tile images fetched (level: count; 2 a tile) | JS heap MiB | renderer RSS/PSS | GPU process RSS/PSS | all Chromium RSS/PSS | textures |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for label, runs in cases:
        last = runs[-1]
        reqs = ", ".join(f"{lv}: {n}" for lv, n in last["requests"].items())
        lines.append(
            f"| {label} | {', '.join(format(r['seconds'], '.2f') for r in runs)} (median {statistics.median(r['seconds'] for r in runs):.2f}) "
            f"| {reqs} | {last['heap_mib']:.1f} | {_mib(last['proc']['renderer'])} | {_mib(last['proc']['gpu'])} "
            f"| {_mib(last['proc']['total'])} | {last['tiles']['textures']} |")
    lines += ["", "Viewer marks of the last run of each (ms since navigation):", ""]
    for label, runs in cases:
        t = runs[-1]["timing"]
        keys = ("opened", "requested", "firstRequest", "lastFetched", "lastDecoded", "lastUpload", "ready")
        lines.append(f"- {label}: " + ", ".join(f"{k} {t.get(k, 0):.0f}" for k in keys)
                     + f"; decode {t.get('decodeMs', 0):.0f}, upload {t.get('uploadMs', 0):.0f}, mipmaps {t.get('mipmapMs', 0):.0f} ms summed")
    lines += ["", "## Tour", "",
              f"From the 1:1 view: {tours[0][1]['views']} views, a serpentine at 100 % over the whole image (2000-pixel steps), "
              "then 200 %, 50 %, 25 %, fit and 100 % at the top right; every view waits for its complete frame. "
              "Memory after each view; the largest and the last are given.", "",
              "| cache, fallback | tour, s (median per view) | tile images fetched (level: count; 2 a tile) | textures: budget / peak / last / evicted | JS heap MiB start → max → last "
              "| renderer RSS start → max → last | GPU process RSS start → max → last |",
              "| --- | --- | --- | --- | --- | --- | --- |"]
    for label, tour in tours:
        tiles = tour["end"]["tiles"]
        heap = [s["heap_mib"] for s in tour["samples"]]
        ren = [s["proc"]["renderer"][0] for s in tour["samples"]]
        gpu = [s["proc"]["gpu"][0] for s in tour["samples"]]
        reqs = ", ".join(f"{lv}: {n}" for lv, n in tour["requests"].items())
        lines.append(
            f"| {label} | {tour['seconds']:.1f} ({tour['step_median']:.2f}) | {reqs} | {tiles['maxTiles']} / {tiles['peakTextures']} / {tiles['textures']} / {tiles['evicted']} "
            f"| {tour['start']['heap_mib']:.1f} → {max(heap):.1f} → {heap[-1]:.1f} "
            f"| {tour['start']['proc']['renderer'][0]:.0f} → {max(ren):.0f} → {ren[-1]:.0f} "
            f"| {tour['start']['proc']['gpu'][0]:.0f} → {max(gpu):.0f} → {gpu[-1]:.0f} |")
    lines.append("")
    return "\n".join(lines)


def jumps_report(args, jumps) -> str:
    lines = ["## Fallback, interleaved", "",
             f"`--jumps {','.join(str(f) for f, _, _ in jumps)}`: ten jumps at 100 % to unseen regions (two rows of five, "
             "2000 pixels apart) from a fresh 1:1 page, per value of the viewer's `fallback=N`, in this order.", "",
             "| fallback | ten jumps, s (median per jump) | tile images fetched (level: count) | partial frames | load average after |",
             "| --- | --- | --- | --- | --- |"]
    for fallback, run, after in jumps:
        reqs = ", ".join(f"{lv}: {n}" for lv, n in run["requests"].items())
        lines.append(f"| {fallback} | {run['seconds']:.1f} ({run['step_median']:.2f}) | {reqs} | {run['partials']} | {after} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", type=int, default=10000)
    parser.add_argument("--runs", type=int, default=2)
    parser.add_argument("--unbounded", action="store_true", help="repeat the tour with cache=4096 (MiB) for comparison")
    parser.add_argument("--fallbacks", type=lambda v: [None if x == "default" else int(x) for x in v.split(",")],
                        default=[None], help="tours to run, by the viewer's fallback=N (levels coarser; 0: none), "
                        "comma-separated, 'default' for none given (default: default)")
    parser.add_argument("--jumps", type=lambda v: [int(x) for x in v.split(",")], default=[],
                        help="also time ten jumps at 100 %% per fallback=N value, in this order (e.g. 0,2,1,2,0: "
                        "interleaved, so that a change of the machine's load shows)")
    parser.add_argument("--out", type=Path, help="also write the report (markdown) here")
    parser.add_argument("--work", type=Path, help="keep the bundle and site here (default: a temporary folder, removed)")
    args = parser.parse_args(argv)
    from playwright.sync_api import sync_playwright

    os.nice(5)  # leave the shared cores to interactive work first
    loads = [load()]
    work = args.work or Path(tempfile.mkdtemp(prefix="bench-gigapixel-"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        bundle, site = work / "bundle", work / "site"
        made_file = work / "bundle-made.json"  # what building the bundle cost, for a rerun with --work
        if not (bundle / "info.json").is_file() or not made_file.is_file():
            shutil.rmtree(bundle, ignore_errors=True)
            shutil.rmtree(site, ignore_errors=True)
            made = make_bundle(bundle, work, args.size)
            made_file.write_text(json.dumps(made), encoding="utf-8")
        else:
            made = json.loads(made_file.read_text(encoding="utf-8"))
        print(f"bundle: {made}", flush=True)
        start = time.perf_counter()
        publish_bundle(bundle, site, "giga", title="100 MP procedural PTM")
        published_s = time.perf_counter() - start
        print(f"published in {published_s:.1f} s", flush=True)
        version = subprocess.run([CHROMIUM, "--version"], capture_output=True, text=True).stdout.strip() or "Chromium"
        with serve_site(site) as (_server, url), sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
            page_url = f"{url}giga/index.html"
            cases = []
            for label, query in (("fit", "?light=0.3,0.4,0.866"), ("1:1 (100 %)", "?view=1:1&light=0.3,0.4,0.866")):
                runs = first_frames(browser, page_url, query, args.runs)
                cases.append((label, runs))
                print(label, [(round(r["seconds"], 2), r["requests"]) for r in runs], flush=True)
            default = f"{runs[-1]['tiles']['budgetBytes'] >> 20} MiB"
            tours = []
            for fallback in args.fallbacks:
                label = f"{default}, {'default (0)' if fallback is None else fallback}"
                tours.append((label, run_tour(browser, page_url, args.size, None, fallback)))
                print("tour", label, tours[-1][1]["seconds"], tours[-1][1]["end"]["tiles"], flush=True)
            if args.unbounded:
                tours.append(("4096 MiB, default (0)", run_tour(browser, page_url, args.size, 4096)))
                print("tour unbounded", tours[-1][1]["seconds"], tours[-1][1]["end"]["tiles"], flush=True)
            jumps = []
            for fallback in args.jumps:
                run = run_tour(browser, page_url, args.size, None, fallback, jump_views(args.size))
                jumps.append((fallback, run, load()))
                print("jumps", fallback, run["seconds"], run["requests"], flush=True)
            browser.close()
        loads.append(load())
        text = report(args, made, published_s, cases, tours, version, loads)
        if jumps:
            text += "\n" + jumps_report(args, jumps)
        print(text)
        if args.out:
            args.out.write_text(text, encoding="utf-8")
    finally:
        if not args.work:
            shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
