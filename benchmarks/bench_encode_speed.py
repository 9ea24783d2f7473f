"""Encoder speed and memory against the floor of merely decoding the input JPEGs.

Synthetic stacks of 48 lights (a textured relief under each light, written as q95 JPEGs in a
temporary folder) at 1024², 2048² and, with ``--big``, 4096². For each size three child
processes run, so each has its own peak RSS (``ru_maxrss`` from ``wait4``):

- ``decode``: decode the 48 JPEGs with the encoder's reader (OpenCV, no colour conversion) on
  ``--workers`` threads and drop them
  (the floor: no encoder can be faster than decoding its input once);
- ``encode rbf18`` and ``encode bilinear18``: ``encode_images`` + ``write_bundle`` (decode into the pixel
  stack, fit, project, quantise, write the plane JPEGs), with the time of each stage.

Run ``python benchmarks/bench_encode_speed.py [--big]``; it writes
``benchmarks/results/encode_speed.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

NLIGHTS = 48

NOTES = [
    "Where it goes. *decode+stack*: every image decoded once (the floor: most of its kernel time is",
    "faulting in each fresh decoded image), split into R, G, B band by band (cache-sized pieces) and",
    "written with pwritev into the disk-backed band stack (2.4 GB of page cache at 4096², reserved",
    "with posix_fallocate: filling a sparse ext4 file cost 3-10x more kernel time), plus the pixel",
    "sample (one `take` per image). *fit+project*: the fit on a 32 MB pixel sample (size-independent,",
    "0.2-0.7 s of CPU) plus the projection: per band, blocks of 2048 pixels converted to float32 in",
    "cache and multiplied as one sgemm (18 × 144)·(144 × 2048); 87 GFLOP at 4096², about 2.5 s of",
    "CPU. Both run with OpenBLAS limited to one thread per worker (`encode.fit.one_blas_thread`):",
    "OpenBLAS's own threads, fighting the workers for two shared cores, made the fit 3-5x and the",
    "projection 2-3x slower. What is left of the stage beyond the sgemm is the uint8 → float32 cast,",
    "the pread of the band and faulting in the fresh uint8 planes. *write JPEGs*:",
    "`encode.bundle.write_bundle`, six q95 4:4:4 planes with optimised Huffman tables (libjpeg's",
    "statistics pass is about 2/3 of the time); each plane is copied once into an RGBX buffer that",
    "Pillow uses in place. Two planes are written at once while their working memory (RGBX copy +",
    "libjpeg's whole-image coefficient buffer, ~10.5 bytes a pixel each) fits",
    "`encode.bundle.WRITER_MEMORY` (256 MB), so up to 2048² in parallel and 4096² one after another;",
    "in parallel 4096² writes ~2.5 s faster but peaks ~760 MB. Peak RSS is the uint8 planes",
    "(19 / 75 / 302 MB for 18 planes) plus one decoded image per worker, or the writer's buffers;",
    "the stack itself never counts (it is read and written with pread/pwrite, not mapped).",
    "",
    "Before these changes (2026-12-13, rbf 18 at 4096²): 31.8 s wall / 26.2 CPU s with the machine",
    "busy, 12.8-13.3 s / 24 CPU s / ~800 MB when idle (OpenBLAS's threads and two JPEG writers then",
    "borrow the idle core); after: 11.0-11.6 s / 16-17 CPU s / 600 MB idle, and the gap widens",
    "under load because no CPU is spent on BLAS threads spinning against the workers.",
    "",
]


def dome(n: int):
    import numpy as np

    i = np.arange(n) + 0.5
    z = 1 - i / n * (1 - np.sin(np.radians(15)))
    r = np.sqrt(1 - z * z)
    phi = i * np.pi * (3 - np.sqrt(5))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)


def write_stack(folder: Path, size: int) -> list[Path]:
    """Write 48 JPEGs of a textured relief, one per light."""
    import cv2
    import numpy as np

    rng = np.random.default_rng(0)
    tile = cv2.GaussianBlur(rng.normal(size=(512, 512)).astype(np.float32), (0, 0), 2.0)
    reps = size // 512
    texture = np.tile(tile, (reps, reps))
    y, x = np.mgrid[0:size, 0:size].astype(np.float32) / size
    height = 0.02 * np.sin(40 * x) * np.cos(31 * y) + 0.004 * texture
    gy, gx = np.gradient(height * size / 8)
    normal = np.stack([-gx, gy, np.ones_like(gx)], -1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    albedo = np.stack([0.55 + 0.2 * np.sin(7 * x), 0.45 + 0.1 * texture, 0.35 + 0.15 * np.cos(5 * y)], -1)
    del gx, gy, height, x, y
    paths = []
    for i, light in enumerate(dome(NLIGHTS)):
        shade = np.clip(normal @ light.astype(np.float32), 0, None)[..., None]
        image = np.clip(255 * albedo * (0.1 + 0.9 * shade), 0, 255).astype(np.uint8)
        path = folder / f"led-{i:03d}.jpg"
        cv2.imwrite(str(path), image[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 95])
        paths.append(path)
    return paths


def child_decode(folder: Path, workers: int) -> dict:
    from encode.images import read_image_uint8

    paths = sorted(folder.glob("*.jpg"))
    start = time.perf_counter()
    with ThreadPoolExecutor(workers) as pool:  # the encoder's decode: same reader, same threads
        for _ in pool.map(lambda p: read_image_uint8(p, bgr=True).shape, paths):
            pass
    return {"seconds": time.perf_counter() - start}


def child_encode(folder: Path, out: Path, method: str, workers: int) -> dict:
    from PIL import ImageFile

    from encode.bundle import write_bundle
    from encode.encoder import encode_images

    # Pillow's optimised JPEG writer needs a buffer as big as the output; its guess (2·W·H) is too
    # small for detailed 4:4:4 planes (reported for encode/bundle.py). Harmless when fixed there.
    ImageFile.MAXBLOCK = max(ImageFile.MAXBLOCK, 4 * 4096 * 4096)

    stamps = {}

    def progress(done, total):
        if done == NLIGHTS:
            stamps["decoded"] = time.perf_counter()

    shutil.rmtree(out, ignore_errors=True)  # a previous repeat's bundle
    paths = sorted(folder.glob("*.jpg"))
    start = time.perf_counter()
    bundle = encode_images(paths, dome(NLIGHTS), method=method, planes=18, workers=workers, progress=progress)
    encoded = time.perf_counter()
    write_bundle(out, bundle)
    end = time.perf_counter()
    return {
        "seconds": end - start,
        "decode_stack": stamps["decoded"] - start,
        "fit_project": encoded - stamps["decoded"],
        "write_jpegs": end - encoded,
    }


def run_child(args: list[str]) -> dict:
    # The parent stays small (no numpy, the stacks are written by a child too): Linux starts a
    # child's ru_maxrss at the size of the process that spawned it.
    process = subprocess.Popen([sys.executable, __file__, "--child", *args], stdout=subprocess.PIPE)
    output = process.stdout.read()
    _, status, usage = os.wait4(process.pid, 0)
    process.stdout.close()
    if status != 0:
        raise RuntimeError(f"child {args} failed with status {status}")
    result = json.loads(output)
    result["rss_mb"] = usage.ru_maxrss / 1024
    result["cpu"] = usage.ru_utime + usage.ru_stime
    return result


def best_of(repeats: int, args: list[str]) -> dict:
    """Run a child ``repeats`` times and keep the fastest run (the machine is shared)."""
    return min((run_child(args) for _ in range(repeats)), key=lambda r: r["seconds"])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--big", action="store_true", help="also run 4096² (2.4 GB of pixels)")
    parser.add_argument("--sizes", type=int, nargs="*", help="image sides to run (default 1024 2048 [4096])")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=2, help="runs per measurement; the fastest is kept")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "encode_speed.md")
    parser.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        kind, *rest = args.child
        if kind == "make":
            start = time.perf_counter()
            write_stack(Path(rest[0]), int(rest[1]))
            result = {"seconds": time.perf_counter() - start}
        elif kind == "decode":
            result = child_decode(Path(rest[0]), int(rest[1]))
        else:
            result = child_encode(Path(rest[0]), Path(rest[1]), rest[2], int(rest[3]))
        print(json.dumps(result))
        return 0
    sizes = args.sizes or ([1024, 2048, 4096] if args.big else [1024, 2048])
    lines = [
        "| size | run | wall s | × floor (wall) | CPU s | × floor (CPU) | peak RSS MB | decode+stack s | fit+project s | write JPEGs s |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for size in sizes:
        with tempfile.TemporaryDirectory(prefix="rtiflow-speed-") as scratch:
            folder = Path(scratch) / "in"
            folder.mkdir()
            made = run_child(["make", str(folder), str(size)])
            print(f"{size}²: stack written in {made['seconds']:.0f} s", flush=True)
            floor = best_of(args.repeats, ["decode", str(folder), str(args.workers)])
            lines.append(
                f"| {size}² | decode 48 JPEGs (floor) | {floor['seconds']:.2f} | 1.00 | {floor['cpu']:.2f} | 1.00 | "
                f"{floor['rss_mb']:.0f} | | | |"
            )
            print(lines[-1], flush=True)
            for method in ("rbf", "bilinear"):
                out = Path(scratch) / f"out-{method}"
                r = best_of(args.repeats, ["encode", str(folder), str(out), method, str(args.workers)])
                lines.append(
                    f"| {size}² | encode {method} 18 | {r['seconds']:.2f} | {r['seconds'] / floor['seconds']:.2f} | "
                    f"{r['cpu']:.2f} | {r['cpu'] / floor['cpu']:.2f} | {r['rss_mb']:.0f} | {r['decode_stack']:.2f} | "
                    f"{r['fit_project']:.2f} | {r['write_jpegs']:.2f} |"
                )
                print(lines[-1], flush=True)
    text = [
        "# Encoder speed and peak memory",
        "",
        f"Synthetic stacks of {NLIGHTS} q95 JPEGs, {args.workers} workers, each run in its own child process",
        f"(peak RSS = ``ru_maxrss``, CPU = user + system), fastest of {args.repeats} runs. Machine: {os.cpu_count()} CPUs,",
        "shared with other jobs, so wall times vary from run to run; CPU times are steadier. Generated by",
        f"`benchmarks/bench_encode_speed.py{' --big' if args.big else ''}` on {time.strftime('%Y-%m-%d')}.",
        "",
        *lines,
        "",
        *NOTES,
    ]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(text))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
