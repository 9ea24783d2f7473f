"""Benchmark: ``rtiflow demo`` with Prefect against the same library steps without it.

Runs, each in a fresh working folder (so the first Prefect run also pays for creating its
database, as on a fresh machine):

1. ``rtiflow demo --no-prefect``  — the library steps alone, in order;
2. ``rtiflow demo``               — the capture_session flow on the ephemeral local API;
3. ``rtiflow demo`` again in the same folder (``--warm``) — Prefect's database already there;

and prints a table: wall time per step, the run (the flow call, or the steps in order), the time
spent inside the library calls during the flow (measured in each task around its step), hence
Prefect's overhead on the run, Prefect's start-up and the total. The overhead is measured
inside the same run because the machine's load drifts between runs: compare the library-only
column for scale, not for the overhead.

Usage::

    python benchmarks/bench_demo.py [--leds 48] [--size 1024x768] [--method rbf] [--no-warm]

The commands run as subprocesses (benchmarks do not import ``flows``).
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

MAIN = "import sys; from flows.cli import main; sys.exit(main())"
STEPS = ("capture", "develop", "lights", "encode", "evaluate", "publish")


def run_demo(folder: Path, name: str, options: list[str], *, prefect: bool) -> dict:
    out = folder / f"{name}.json"
    command = [sys.executable, "-c", MAIN, "demo", *options, "--session-id", name, "--json", str(out)]
    if not prefect:
        command.append("--no-prefect")
    started = time.perf_counter()
    result = subprocess.run(command, cwd=folder, capture_output=True, text=True)
    wall = time.perf_counter() - started
    if result.returncode != 0:
        raise SystemExit(f"{' '.join(command[3:])} failed ({result.returncode}):\n{result.stderr[-3000:]}")
    document = json.loads(out.read_text())
    document["wall_s"] = wall
    return document


def table(rows: list[tuple[str, dict]]) -> str:
    header = f"{'':<34}" + "".join(f"{label:>18}" for label, _ in rows)
    lines = [header, "-" * len(header)]

    def line(name: str, values: list) -> None:
        lines.append(f"{name:<34}" + "".join(f"{v:>18}" for v in values))

    def seconds(value) -> str:
        return "-" if value is None else f"{value:.2f} s"

    for step in STEPS:
        line(f"{step} (wall)", [seconds(doc["summary"]["timings"].get(step)) for _, doc in rows])
    line("run: flow call / steps in order", [seconds(doc["run_s"]) for _, doc in rows])
    inside = [sum(doc["summary"].get("library_s", {}).values()) if doc["mode"] == "prefect"
              else doc["run_s"] for _, doc in rows]
    line("  of which inside library calls", [seconds(v) for v in inside])
    overhead = [doc["run_s"] - v for (_, doc), v in zip(rows, inside)]
    line("  Prefect overhead in the run", ["-" if doc["mode"] != "prefect" else seconds(o)
                                           for (_, doc), o in zip(rows, overhead)])
    line("  overhead / library time", ["-" if doc["mode"] != "prefect" else f"{100 * o / v:.1f} %"
                                       for (_, doc), o, v in zip(rows, overhead, inside)])
    line("Prefect start-up", [seconds(doc["prefect_startup_s"]) for _, doc in rows])
    line("total (command, in process)", [seconds(doc["total_s"]) for _, doc in rows])
    line("wall (with interpreter start)", [seconds(doc["wall_s"]) for _, doc in rows])
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--leds", type=int, default=48)
    parser.add_argument("--size", default="1024x768")
    parser.add_argument("--method", default="rbf")
    parser.add_argument("--no-warm", action="store_true", help="skip the second Prefect run")
    args = parser.parse_args(argv)
    options = ["--leds", str(args.leds), "--size", args.size, "--method", args.method]
    with tempfile.TemporaryDirectory(prefix="rtiflow-bench-") as tmp:
        root = Path(tmp)
        (root / "lib").mkdir()
        (root / "flow").mkdir()
        rows = [("library only", run_demo(root / "lib", "lib", options, prefect=False))]
        rows.append(("Prefect (fresh)", run_demo(root / "flow", "fresh", options, prefect=True)))
        if not args.no_warm:
            rows.append(("Prefect (warm DB)", run_demo(root / "flow", "warm", options, prefect=True)))
    print(f"rtiflow demo, {args.leds} LEDs at {args.size}, {args.method}; "
          f"{platform.node()} ({platform.machine()}, {platform.processor() or 'cpu'}), "
          f"Python {platform.python_version()}")
    print(table(rows))
    summary = rows[-1][1]["summary"]
    error = summary.get("calibration_error") or {}
    quality = (summary.get("quality") or {}).get("in_sample") or {}
    print(f"\ncalibration error {error.get('mean_deg', float('nan')):.2f} deg mean; "
          f"PSNR {quality.get('psnr_mean', float('nan')):.2f} dB; bundle {summary['bundle']['bytes']} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
