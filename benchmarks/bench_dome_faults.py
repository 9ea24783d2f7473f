"""The capture fault matrix: sessions with mixed faults, on a quiet machine and beside CPU hogs.

Each session is one ``rtiflow capture --simulate`` run (a child process, as an operator runs it)
with every fault of ``--faults`` mixed at their default rates and its own seed; half the
sessions run on a quiet machine, half beside two CPU-burning processes (``--hogs``). Each
session is then checked from the image content (the sphere highlights against the LED geometry
in simulator.json): a frame is *wrong* when it does not show its LED, *missing* when an LED has
no frame and is not a dead LED named as such. The table gives, per session, the exit code, the
state, frames, wrong, missing, reshoots, link recoveries, faults injected and the wall time, and
the totals per load; it is written to ``benchmarks/results/dome_faults[-DIALECT].md``.

    python benchmarks/bench_dome_faults.py                       # 50 sessions, 16 LEDs, 160x120
    python benchmarks/bench_dome_faults.py --sessions 10 --size 480x360 --first-seed 7
    python benchmarks/bench_dome_faults.py --dialect rti-v1      # another dome dialect
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dome.testing import check_simulated_session  # noqa: E402

#: The faults of issue 15's failing command.
FAULTS = "drop-reply,garbage,reset,unplug,missed-shot,duplicate,late-file"
HOG = "while True: pass"


def run_session(command: list[str], seed: int, leds: int, **zeros) -> tuple[dict, Path | None, dict | None, str]:
    """Run one ``rtiflow capture`` child; return its starting row, session folder, session.json
    and stderr.

    The row has the seed, exit code, seconds, the error's last line, and the counts that every
    matrix fills in (nothing captured yet: all ``leds`` missing), plus ``zeros`` (this matrix's
    own counts, 0). Folder and document are None when the child made no session.
    """
    start = time.monotonic()
    child = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
    row = {"seed": seed, "rc": child.returncode, "seconds": time.monotonic() - start, "state": "-",
           "frames": 0, "wrong": 0, "missing": leds, "reshoots": 0, "injected": 0, "error": "", **zeros}
    lines = child.stdout.strip().splitlines()
    if child.returncode != 0:
        row["error"] = (child.stderr.strip().splitlines() or ["?"])[-1][:160]
    if not lines or not Path(lines[0], "session.json").exists():
        return row, None, None, child.stderr
    folder = Path(lines[0])
    return row, folder, json.loads((folder / "session.json").read_text()), child.stderr


def injected_faults(stderr: str) -> int:
    """The faults a simulated session says it injected (its ``fault:KIND=N`` lines)."""
    return sum(int(n) for n in re.findall(r"fault:[a-z-]+=(\d+)", stderr))


def one(out: Path, seed: int, args) -> dict:
    """Run one simulated session in a child process; return its row."""
    command = [sys.executable, "-m", "flows", "capture", "--simulate", "--leds", str(args.leds),
               "--size", args.size, "--faults", args.faults, "--seed", str(seed),
               "--out", str(out)]
    if args.dialect:
        command += ["--dialect", args.dialect]
    row, folder, data, stderr = run_session(command, seed, args.leds, dead=0, recoveries=0)
    if folder is None:
        return row
    summary = data.get("summary") or {}
    counts = summary.get("counts", {})
    checks = check_simulated_session(folder)
    truth = json.loads((folder / "simulator.json").read_text())
    dead = sorted(truth.get("dead_leds", []))
    kept = sorted(c.led for c in checks)
    row.update(state=data["state"], frames=len(kept), dead=len(data.get("dead_leds", [])),
               wrong=sum(c.identified != c.led or c.error_px > 1.5 for c in checks),
               missing=len([i for i in data["leds"] if i not in kept and i not in dead]),
               reshoots=counts.get("reshoots", 0), recoveries=counts.get("recoveries", 0))
    row["injected"] = injected_faults(stderr)
    if sorted(data.get("dead_leds", [])) != dead:  # a live LED called dead is a missing frame
        row["missing"] += len(set(data.get("dead_leds", [])) ^ set(dead))
    return row


def describe(row: dict) -> str:
    """One progress line for a session of this matrix."""
    return (f"frames {row['frames']:>3} dead {row['dead']} wrong {row['wrong']} missing "
            f"{row['missing']} reshoots {row['reshoots']:>2} recoveries {row['recoveries']:>2}")


def run_block(label: str, seeds: list[int], args, tmp: Path, rows: list[dict], *, session=None,
              line=describe) -> None:
    """Run ``session(tmp, seed, args)`` (default :func:`one`) per seed, beside ``args.hogs`` CPU
    hogs when ``label`` is "loaded"; append each row and print ``line(row)``."""
    session = session or one
    hogs = []
    if label == "loaded":
        hogs = [subprocess.Popen([sys.executable, "-c", HOG]) for _ in range(args.hogs)]
    try:
        for seed in seeds:
            row = session(tmp, seed, args)
            row["load"] = label
            rows.append(row)
            print(f"{label:>6} seed {seed:>3}: rc {row['rc']} {row['state']:<10} {line(row)} | "
                  f"{row['seconds']:.1f} s {row['error']}", flush=True)
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()


def failed(row: dict) -> bool:
    return bool(row["rc"] or row["wrong"] or row["missing"] or row["state"] != "complete")


def matrix_tables(rows: list[dict], sums: list[tuple[str, str]], columns: list[str]) -> list[str]:
    """The two tables of a session matrix, as Markdown lines.

    The summary has a row per load (quiet, loaded): sessions, failed, complete, the sum of each
    ``sums`` key (``(title, key)``), the faults injected and the median and longest time. Then
    every session: load, seed, exit, state, each of ``columns``, the faults, seconds, the error.
    """
    lines = ["| load | sessions | failed | complete | " + " | ".join(title for title, _ in sums) +
             " | faults injected | time s (median / max) |",
             "| --- | ---: | ---: | ---: |" + " ---: |" * len(sums) + " ---: | ---: |"]
    for load in ("quiet", "loaded"):
        block = [r for r in rows if r["load"] == load]
        if not block:
            continue
        times = sorted(r["seconds"] for r in block)
        counts = [len(block), sum(map(failed, block)), sum(r["state"] == "complete" for r in block),
                  *(sum(r[key] for r in block) for _, key in sums), sum(r["injected"] for r in block)]
        lines.append(f"| {load} | " + " | ".join(str(c) for c in counts) +
                     f" | {times[len(times) // 2]:.1f} / {times[-1]:.1f} |")
    lines += ["", "Per session:", "",
              "| load | seed | exit | state | " + " | ".join(columns) + " | faults | s | error |",
              "| --- | ---: | ---: | --- |" + " ---: |" * len(columns) + " ---: | ---: | --- |"]
    for r in rows:
        lines.append(f"| {r['load']} | {r['seed']} | {r['rc']} | {r['state']} | " +
                     " | ".join(str(r[key]) for key in columns) +
                     f" | {r['injected']} | {r['seconds']:.1f} | {r['error'].replace('|', '/')} |")
    return lines


def table(rows: list[dict], args, started: str) -> str:
    dialect = args.dialect or "rtidome"
    lines = [f"# Capture fault matrix ({dialect})", "",
             f"{len(rows)} sessions of `rtiflow capture --simulate --leds {args.leds} --size "
             f"{args.size} --faults {args.faults}` (dialect {dialect}), one seed each, half on a "
             f"quiet machine and half beside {args.hogs} CPU-burning processes. Machine: "
             f"{os.cpu_count()} CPUs, shared with other jobs. Frames checked from the image "
             f"(sphere highlights against the LED geometry). Generated by "
             f"`benchmarks/bench_dome_faults.py` on {started}.", ""]
    lines += matrix_tables(rows, [("frames", "frames"), ("dead named", "dead"), ("wrong", "wrong"),
                                  ("missing", "missing"), ("reshoots", "reshoots"), ("recoveries", "recoveries")],
                           ["frames", "wrong", "missing", "reshoots", "recoveries"])
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", type=int, default=50, help="in all, half of them loaded")
    parser.add_argument("--leds", type=int, default=16)
    parser.add_argument("--size", default="160x120")
    parser.add_argument("--faults", default=FAULTS)
    parser.add_argument("--dialect", default="", help="dome dialect (default rtidome)")
    parser.add_argument("--first-seed", type=int, default=1)
    parser.add_argument("--hogs", type=int, default=2, help="CPU hogs beside the loaded half")
    parser.add_argument("--load", choices=("both", "quiet", "loaded"), default="both")
    parser.add_argument("--out", type=Path, help="markdown file (default benchmarks/results/)")
    args = parser.parse_args(argv)
    started = datetime.date.today().isoformat()
    rows = run_matrix(args)
    out = args.out or ROOT / "benchmarks" / "results" / (
        "dome_faults.md" if not args.dialect else f"dome_faults-{args.dialect}.md")
    return write_matrix(rows, table(rows, args, started), out)


def run_matrix(args, **block) -> list[dict]:
    """Run ``args.sessions`` seeds, the first half quiet and the rest loaded (``args.load``
    picks one half only); ``block`` goes to :func:`run_block`. Return the rows."""
    seeds = list(range(args.first_seed, args.first_seed + args.sessions))
    half = len(seeds) // 2 if args.load == "both" else (0 if args.load == "loaded" else len(seeds))
    rows: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp:
        if half:
            run_block("quiet", seeds[:half], args, Path(tmp), rows, **block)
        if half < len(seeds):
            run_block("loaded", seeds[half:], args, Path(tmp), rows, **block)
    return rows


def write_matrix(rows: list[dict], text: str, out: Path) -> int:
    """Write the results file, say how the sessions went; 1 when any failed."""
    out.write_text(text)
    bad = [r for r in rows if failed(r)]
    print(f"\n{len(rows)} sessions, {len(bad)} failed, {sum(r['wrong'] for r in rows)} wrong, "
          f"{sum(r['missing'] for r in rows)} missing frames; written to {out}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
