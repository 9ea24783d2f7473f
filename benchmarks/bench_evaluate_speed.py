"""``rtiflow evaluate`` against ``rtiflow encode`` of the same stack: wall and CPU seconds.

Two stacks of 48 lights:

- ``demo``: the developed frames of ``rtiflow demo --no-prefect`` (16-bit PNGs, 640x480 by
  default, ``--demo-size``) and the demo's ``lights.lp``;
- ``1024``: the textured relief of ``bench_encode_speed.py`` at 1024² (q95 JPEGs) with the
  same dome's lights in a ``.lp``.

For each stack ``rtiflow encode STACK -o BUNDLE --holdout 8`` runs, then ``rtiflow evaluate
BUNDLE STACK -o REPORT``, each as a child process (``ru_utime + ru_stime`` from ``wait4`` for
its CPU seconds), ``--repeats`` times, alternating; the fastest wall time of each is kept, with
the 1-minute load average read just before that run. The machine is shared, so the CPU seconds
(which the load moves less) are the better comparison; the ratio evaluate / encode is given
for both. ``--before TREE`` also runs both commands from another source tree (a copy of the
repository as it was), in the same rounds, so that before and after meet the same load.

Usage::

    python benchmarks/bench_evaluate_speed.py [--before /tmp/rtiflow-before] [--repeats 3]

It writes ``benchmarks/results/evaluate_speed.md`` (``--out``). The commands run as
subprocesses (benchmarks do not import ``flows``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAIN = "import sys; from flows.cli import main; sys.exit(main())"


def run_command(tree: Path, args: list[str], cwd: Path) -> dict:
    """Run ``rtiflow ARGS`` from the source tree ``tree``; wall and CPU seconds, load before."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    load = os.getloadavg()[0]
    started = time.perf_counter()
    process = subprocess.Popen([sys.executable, "-c", MAIN, *args], cwd=cwd, env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(process.pid, 0)
    wall = time.perf_counter() - started
    errors = process.stderr.read().decode(errors="replace")
    process.stderr.close()
    if status != 0:
        raise SystemExit(f"rtiflow {' '.join(args)} failed ({status}):\n{errors[-3000:]}")
    return {"wall": wall, "cpu": usage.ru_utime + usage.ru_stime, "load": load}


def make_demo_stack(scratch: Path, size: str) -> Path:
    """The developed frames of a library-only demo run; return the folder (with lights.lp)."""
    run_command(ROOT, ["demo", "--no-prefect", "--size", size, "--out", str(scratch / "demo"),
                       "--session-id", "bench"], scratch)
    session = scratch / "demo" / "captures" / "bench"
    (session / "developed" / "lights.lp").write_text((session / "lights.lp").read_text())
    return session / "developed"


def make_relief_stack(scratch: Path, size: int) -> Path:
    """``bench_encode_speed``'s relief at ``size``², with its lights in ``lights.lp``."""
    folder = scratch / f"relief-{size}"
    folder.mkdir()
    code = ("import sys; from pathlib import Path; sys.path[:0] = [sys.argv[1], sys.argv[1] + '/benchmarks'];"
            "import bench_encode_speed as b; from formats.lp import write_lp;"
            "f = Path(sys.argv[2]); paths = b.write_stack(f, int(sys.argv[3]));"
            "write_lp(f / 'lights.lp', [p.name for p in paths], b.dome(len(paths)))")
    subprocess.run([sys.executable, "-c", code, str(ROOT), str(folder), str(size)], check=True)
    return folder


def measure(stack: Path, trees: dict[str, Path], scratch: Path, repeats: int) -> dict:
    """Best (by wall) of ``repeats`` encode and evaluate runs per tree; the rounds alternate."""
    best: dict[tuple[str, str], dict] = {}
    for _ in range(repeats):
        for label, tree in trees.items():
            bundle, report = scratch / f"bundle-{label}", scratch / f"report-{label}"
            encode = run_command(tree, ["encode", str(stack), "-o", str(bundle), "--holdout", "8",
                                        "--overwrite"], scratch)
            evaluate = run_command(tree, ["evaluate", str(bundle), str(stack), "-o", str(report)], scratch)
            for step, result in (("encode", encode), ("evaluate", evaluate)):
                if (label, step) not in best or result["wall"] < best[label, step]["wall"]:
                    best[label, step] = result
    ssim = {label: json.loads((scratch / f"report-{label}" / "quality.json").read_text())["in_sample"]["ssim_mean"]
            for label in trees}
    return {"best": best, "ssim": ssim}


def table(rows: list[tuple[str, dict]], trees: dict[str, Path]) -> list[str]:
    lines = ["| stack | code | encode wall s | encode CPU s | evaluate wall s | evaluate CPU s | "
             "evaluate / encode (wall) | evaluate / encode (CPU) | load avg (encode, evaluate) | mean SSIM |",
             "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: |"]
    for name, result in rows:
        for label in trees:
            enc, ev = result["best"][label, "encode"], result["best"][label, "evaluate"]
            lines.append(f"| {name} | {label} | {enc['wall']:.2f} | {enc['cpu']:.2f} | {ev['wall']:.2f} | "
                         f"{ev['cpu']:.2f} | {ev['wall'] / enc['wall']:.2f} | {ev['cpu'] / enc['cpu']:.2f} | "
                         f"{enc['load']:.2f}, {ev['load']:.2f} | {result['ssim'][label]:.6f} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", type=Path, metavar="TREE",
                        help="also run the commands from this source tree (labelled 'before')")
    parser.add_argument("--demo-size", default="640x480", help="frame size of the demo stack")
    parser.add_argument("--relief-size", type=int, default=1024, help="side of the relief stack (a multiple of 512)")
    parser.add_argument("--repeats", type=int, default=3, help="runs of each command; the fastest is kept")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "evaluate_speed.md")
    args = parser.parse_args(argv)
    trees = {"before": args.before.resolve()} if args.before else {}
    trees["after"] = ROOT
    with tempfile.TemporaryDirectory(prefix="rtiflow-evaluate-") as name:
        scratch = Path(name)
        stacks = [(f"demo {args.demo_size} (16-bit PNG)", make_demo_stack(scratch, args.demo_size)),
                  (f"relief {args.relief_size}² (JPEG)", make_relief_stack(scratch, args.relief_size))]
        rows = []
        for label, stack in stacks:
            rows.append((label, measure(stack, trees, scratch, args.repeats)))
            print("\n".join(table(rows[-1:], trees)[2:]), flush=True)
    lines = table(rows, trees)
    header = (f"`python benchmarks/bench_evaluate_speed.py{' --before TREE' if args.before else ''} "
              f"--repeats {args.repeats}` on {platform.node()} ({os.cpu_count()} CPUs), "
              f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; 48 lights, `--holdout 8`, "
              "best of the repeats by wall time, load average (1 min) read before that run.")
    print("\n".join(lines))
    if args.out:
        args.out.write_text("\n".join([header, "", *lines, ""]))
        print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
