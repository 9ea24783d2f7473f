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

``--startup`` measures Prefect's start-up as a user sees it instead: ``rtiflow demo`` at a small
size (``--size 160x120 --leds 16`` unless given), in a fresh folder (the first start creates
Prefect's database) and again in the same folder (warm), ``--repeats`` rounds; for each run the
seconds from the command's start to the line that says Prefect's local API answers (the first
line after the wait) and to the end of the command, with the 1-minute load average read
before it. ``--tree LABEL=PATH`` (repeatable) runs the commands from other source trees in the
same rounds (``PYTHONPATH``), e.g. a copy of the repository before a change::

    python benchmarks/bench_demo.py --startup --tree before=/tmp/rtiflow-before --tree after=.

``--phases`` times one start of the local server inside the command's own process: how long
importing Prefect's client and the demo's flow modules takes, and how much of the server's boot
is left to wait after them (all figures of a run share one load, unlike two separate runs).

The commands run as subprocesses (benchmarks do not import ``flows``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

MAIN = "import sys; from flows.cli import main; sys.exit(main())"
ROOT = Path(__file__).resolve().parents[1]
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


#: The line :func:`flows.launch.start_prefect` writes once the API answers.
ANSWERS = re.compile(r"Prefect's (local )?API answers")


def timed_demo(tree: Path, folder: Path, name: str, options: list[str]) -> dict:
    """Run ``rtiflow demo`` from the source tree ``tree``; when its lines came, and the end."""
    command = [sys.executable, "-c", MAIN, "demo", *options, "--out", "out", "--session-id", name]
    env = {**os.environ, "PYTHONPATH": str(tree)}
    load = os.getloadavg()[0]
    started = time.perf_counter()
    process = subprocess.Popen(command, cwd=folder, env=env, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT)
    answered, text = None, []
    for line in process.stdout:  # a pipe: the spinner writes plain lines
        text.append(line.decode(errors="replace"))
        if answered is None and ANSWERS.search(text[-1]):
            answered = time.perf_counter() - started
    status = process.wait()
    total = time.perf_counter() - started
    if status != 0 or answered is None:
        raise SystemExit(f"{' '.join(command[3:])} failed ({status}):\n{''.join(text)[-3000:]}")
    return {"answers_s": answered, "total_s": total, "load": load}


#: One start of rtiflow's local server, timed inside the command's own process (``--phases``).
PHASES = """
import json, sys, time
began = time.perf_counter()
from flows import launch, runtime
rt = runtime.configure(home=sys.argv[1], start_server=True)
spawned = time.perf_counter()
marks = {}

def prepare():
    marks["client_imported"] = time.perf_counter()
    launch.preload("demo")
    marks["preloaded"] = time.perf_counter()

runtime.start_api(prepare=prepare)
answered = time.perf_counter()
runtime.shutdown()
print(json.dumps({"client_import_s": marks["client_imported"] - spawned,
                  "preload_s": marks["preloaded"] - marks["client_imported"],
                  "wait_after_prepare_s": answered - marks["preloaded"],
                  "server_answers_s": answered - spawned, "migrated": runtime.is_migrated(sys.argv[1])}))
"""


def phases(args) -> int:
    """``--phases``: where the client's part of the start-up goes, against the server's boot.

    Each run starts the local server in a home (fresh, then warm), imports Prefect's client and
    preloads the demo's flow modules while it boots (as ``rtiflow demo`` does), then waits for
    it. Before the preload existed these imports came after the wait; they are hidden when
    there is still a wait after them. All figures of a run share its load.
    """
    print("| run | database | load avg | import Prefect's client (s) | preload demo's flows (s) | "
          "wait left after them (s) | server answers (s) |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: |")
    env = {k: v for k, v in os.environ.items() if not k.startswith("PREFECT_")}
    env["PYTHONPATH"] = str(ROOT)
    with tempfile.TemporaryDirectory(prefix="rtiflow-phases-") as tmp:
        for round_ in range(args.repeats):
            home = Path(tmp) / f"home-{round_}"
            for kind in ("fresh", "warm"):
                load = os.getloadavg()[0]
                out = subprocess.run([sys.executable, "-c", PHASES, str(home)], cwd=tmp, env=env,
                                     capture_output=True, text=True, check=True).stdout
                r = json.loads(out.strip().splitlines()[-1])
                print(f"| {round_ + 1} | {kind} | {load:.1f} | {r['client_import_s']:.1f} | {r['preload_s']:.1f} | "
                      f"{r['wait_after_prepare_s']:.1f} | {r['server_answers_s']:.1f} |", flush=True)
    return 0


def startup(args) -> int:
    """The ``--startup`` measurement (see the module's docstring); print a Markdown table."""
    trees = dict(item.split("=", 1) for item in args.tree) if args.tree else {"this tree": str(ROOT)}
    options = ["--leds", str(args.leds or 16), "--size", args.size or "160x120"]
    runs: dict[tuple[str, str], list[dict]] = {}
    with tempfile.TemporaryDirectory(prefix="rtiflow-startup-") as tmp:
        for round_ in range(args.repeats):
            for label, tree in trees.items():
                folder = Path(tmp) / f"{label}-{round_}"
                folder.mkdir()
                for kind in ("fresh", "warm"):  # the first run in a folder creates the database
                    result = timed_demo(Path(tree).resolve(), folder, kind, options)
                    runs.setdefault((label, kind), []).append(result)
                    print(f"{label:>10} {kind:>5}: API answers at {result['answers_s']:5.1f} s, "
                          f"demo done at {result['total_s']:5.1f} s (load {result['load']:.2f})", flush=True)
    print(f"\n`rtiflow demo {' '.join(options)}`, {args.repeats} rounds; {platform.node()} "
          f"({os.cpu_count()} CPUs), Python {platform.python_version()}\n")
    print("| code | database | API answers (s), each round | best | whole demo (s), each round | best | "
          "load avg before each run |")
    print("| --- | --- | --- | ---: | --- | ---: | --- |")
    for (label, kind), results in runs.items():
        answers = sorted(r["answers_s"] for r in results)
        totals = sorted(r["total_s"] for r in results)
        each = {key: ", ".join(f"{r[key]:.1f}" for r in results) for key in ("answers_s", "total_s", "load")}
        print(f"| {label} | {kind} | {each['answers_s']} | {answers[0]:.1f} | "
              f"{each['total_s']} | {totals[0]:.1f} | {each['load']} |")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--leds", type=int, default=None, help="LEDs (default 48; 16 with --startup)")
    parser.add_argument("--size", default=None, help="frame size (default 1024x768; 160x120 with --startup)")
    parser.add_argument("--method", default="rbf")
    parser.add_argument("--no-warm", action="store_true", help="skip the second Prefect run")
    parser.add_argument("--startup", action="store_true", help="measure Prefect's start-up as the user sees it")
    parser.add_argument("--tree", action="append", metavar="LABEL=PATH", help="with --startup: a source tree to run")
    parser.add_argument("--phases", action="store_true",
                        help="time the client's start-up against the local server's boot, in one process")
    parser.add_argument("--repeats", type=int, default=3, help="with --startup or --phases: rounds")
    args = parser.parse_args(argv)
    if args.phases:
        return phases(args)
    if args.startup:
        return startup(args)
    args.leds, args.size = args.leds or 48, args.size or "1024x768"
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
