"""Encoding large captures: peak memory and time against the decode floor, 1024² to 8192².

Synthetic stacks of 48 lights (``bench_encode_speed.write_stack``: a textured relief, q95 JPEGs)
are written once into ``--scratch`` and kept there for reruns (48 × 8192² JPEGs: ~1 GB; the
encoder's pixel stack needs 9.7 GB more of temporary disk at 8192²). Each measurement runs in
its own child process, so each has its own peak RSS (``ru_maxrss`` from ``wait4``) and CPU time:

- ``decode (floor)``: decode the 48 images with the reader the encoder uses at that size
  (whole images up to ``formats.bands.WHOLE_DECODE_BYTES``, bands of rows above) on 2 threads
  and drop them: no encoder is faster than decoding its input once;
- ``encode rbf 18`` / ``encode bilinear 18``: ``encode.encoder.encode_folder_to``, the command
  line's path (band decode into the disk stack, fit on the sample, projection into the disk
  plane file, plane JPEGs written in strips), default rate control;
- with ``--dask``: the same encode with its bands spread over a local 2-worker Dask cluster
  (``encode.remote``, ``executor=`` a ``distributed.Client``), and whether its files are byte-identical to the one-process bundle.

Run ``python benchmarks/bench_encode_gigapixel.py --sizes 1024 4096 8192 [--dask]``; results
accumulate in ``--scratch``/results.json and the table is written to
``benchmarks/results/encode_gigapixel.md``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_encode_speed import NLIGHTS, dome, write_stack  # noqa: E402  (the same synthetic stacks)

METHODS = ("rbf", "bilinear")


def child_decode(folder: Path, workers: int) -> dict:
    from concurrent.futures import ThreadPoolExecutor

    from encode.images import probe_image, read_bands_uint8, read_image_uint8
    from formats.bands import decodes_whole

    paths = sorted(folder.glob("*.jpg"))
    head = probe_image(paths[0])
    bands = [(r0, min(r0 + 64, head.height)) for r0 in range(0, head.height, 64)]

    def one(path):
        if decodes_whole(head.width, head.height, head.bits):
            return read_image_uint8(path, bgr=True).shape
        return sum(len(rows) for rows in read_bands_uint8(path, bands, bgr=True))

    start = time.perf_counter()
    with ThreadPoolExecutor(workers) as pool:
        list(pool.map(one, paths))
    return {"seconds": time.perf_counter() - start}


def child_encode(folder: Path, out: Path, method: str, workers: int, dask_workers: int) -> dict:
    import shutil

    from encode.encoder import encode_folder_to

    shutil.rmtree(out, ignore_errors=True)
    paths = sorted(folder.glob("*.jpg"))
    start = time.perf_counter()
    if dask_workers:
        from distributed import Client, LocalCluster

        with LocalCluster(n_workers=dask_workers, threads_per_worker=1, processes=True,
                          dashboard_address=None, silence_logs=50) as cluster, Client(cluster) as client:
            encode_folder_to(out, paths, dome(NLIGHTS), method=method, planes=18, workers=workers,
                             executor=client)
    else:
        encode_folder_to(out, paths, dome(NLIGHTS), method=method, planes=18, workers=workers)
    seconds = time.perf_counter() - start
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # before the digest reads the files
    digest = hashlib.sha256()
    for path in sorted(out.iterdir()):
        digest.update(path.name.encode())
        with open(path, "rb") as handle:
            for piece in iter(lambda: handle.read(1 << 20), b""):
                digest.update(piece)
    size = sum(p.stat().st_size for p in out.iterdir())
    return {"seconds": seconds, "digest": digest.hexdigest()[:16], "kb": size / 1024, "encode_rss_mb": peak}


def run_child(args: list[str]) -> dict:
    """Run one measurement in a child; its peak RSS and CPU come from ``wait4``.

    A Dask run's workers are the child's children, reaped when its cluster closes: ``wait4``
    then counts their CPU too, and gives the peak RSS of the largest of these processes.
    """
    import subprocess

    process = subprocess.Popen([sys.executable, __file__, "--child", *args], stdout=subprocess.PIPE)
    output = process.stdout.read()
    _, status, usage = os.wait4(process.pid, 0)
    process.stdout.close()
    if status != 0:
        raise RuntimeError(f"child {args} failed with status {status}")
    result = json.loads(output.decode().strip().splitlines()[-1])
    result["rss_mb"] = usage.ru_maxrss / 1024
    result["cpu"] = usage.ru_utime + usage.ru_stime
    return result


def _table(results: dict) -> list[str]:
    lines = [
        "| size | run | wall s | CPU s | CPU × floor | peak RSS MB | RSS × 1024² | KB | bundle sha256 |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | --- |",
    ]
    sizes = sorted({int(k.split(":")[0]) for k in results})
    base = {run: results.get(f"1024:{run}", {}).get("rss_mb") for run in ("floor", *METHODS)}
    for size in sizes:
        floor = results.get(f"{size}:floor")
        for run in ("floor", *METHODS, *(f"{m}-dask2" for m in METHODS)):
            r = results.get(f"{size}:{run}")
            if r is None:
                continue
            label = "decode 48 images (floor)" if run == "floor" else f"encode {run.replace('-dask2', '')} 18" + (
                ", local Dask cluster of 2 workers (CPU: all processes)" if run.endswith("dask2") else "")
            ratio = f"{r['cpu'] / floor['cpu']:.2f}" if floor and run != "floor" and not run.endswith("dask2") else ""
            rss = base.get(run)
            rel = f"{r['rss_mb'] / rss:.2f}" if rss else ""
            lines.append(f"| {size}² | {label} | {r['seconds']:.1f} | {r['cpu']:.1f} | {ratio} | {r['rss_mb']:.0f} | {rel} | "
                         f"{r.get('kb', 0):.0f} | {r.get('digest', '')} |")
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1024, 4096, 8192])
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    parser.add_argument("--dask", action="store_true", help="also encode on a local 2-worker Dask cluster")
    parser.add_argument("--no-floor", action="store_true", help="skip the decode floor")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--scratch", type=Path, default=Path(tempfile.gettempdir()) / "rtiflow-gigapixel")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "encode_gigapixel.md")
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
            result = child_encode(Path(rest[0]), Path(rest[1]), rest[2], int(rest[3]), int(rest[4]))
        print(json.dumps(result))
        return 0
    args.scratch.mkdir(parents=True, exist_ok=True)
    store = args.scratch / "results.json"
    results = json.loads(store.read_text()) if store.exists() else {}
    for size in args.sizes:
        folder = args.scratch / f"stack-{size}"
        if not (folder / "done").exists():
            folder.mkdir(exist_ok=True)
            made = run_child(["make", str(folder), str(size)])
            (folder / "done").write_text(f"{made['seconds']:.0f} s\n")
            print(f"{size}²: stack written in {made['seconds']:.0f} s", flush=True)
        runs = [] if args.no_floor else [("floor", ["decode", str(folder), str(args.workers)])]
        for method in args.methods:
            out = args.scratch / f"out-{size}-{method}"
            runs.append((method, ["encode", str(folder), str(out), method, str(args.workers), "0"]))
            if args.dask:
                runs.append((f"{method}-dask2", ["encode", str(folder), str(out) + "-dask", method, str(args.workers), "2"]))
        for name, child in runs:
            results[f"{size}:{name}"] = r = run_child(child)
            r["load"] = os.getloadavg()[0]
            store.write_text(json.dumps(results, indent=1))
            print(size, name, json.dumps(r), flush=True)
    text = [
        "# Encoding large captures: peak memory and time",
        "",
        f"Synthetic stacks of {NLIGHTS} q95 JPEGs (`bench_encode_speed.write_stack`), {args.workers} workers, each run in",
        "its own child process (peak RSS = `ru_maxrss`, CPU = user + system of that process). Machine:",
        f"{os.cpu_count()} CPUs, 24 GB, shared with other jobs (load average at each run in results.json).",
        f"Generated by `benchmarks/bench_encode_gigapixel.py` on {time.strftime('%Y-%m-%d')}.",
        "",
        *_table(results),
        "",
    ]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(text))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
