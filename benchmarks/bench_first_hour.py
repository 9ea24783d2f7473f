"""Benchmark: what a new user waits for, as they see it on a terminal.

For each source tree (``--tree LABEL=PATH``, repeatable; default this tree), run as
``python -c "from flows.cli import main; ..."`` with ``PYTHONPATH=PATH`` so that an old copy of the
repository and this one start alike:

- ``rtiflow --help``, ``rtiflow --version`` and two argument errors (``demo --leds abc``,
  ``encode`` with no arguments), ``--repeats`` times each: the median wall seconds (a tree without
  ``--version`` shows "–");
- ``rtiflow demo`` with the tree's own default options, once, in a fresh folder (so the first
  run also creates Prefect's database, as on a fresh machine), on a pseudo-terminal so that the
  spinner and the progress bars draw as they do for a person: seconds from the start to its
  first output, to the line saying Prefect's API answers, to the first progress bar
  (``capture``), to the summary's last line, and to the exit (the prompt); ``--demo-options``
  replaces the defaults (e.g. ``"--leds 16 --size 160x120"``).

Usage::

    python benchmarks/bench_first_hour.py --tree before=/tmp/rtiflow-before --tree after=. \\
        [--repeats 5] [--out benchmarks/results/first_hour.md]

The trees run alternately, each command's repeats back to back; the 1-minute load average is
read before each demo. Benchmarks do not import ``flows``: everything runs as a subprocess.
"""

from __future__ import annotations

import argparse
import os
import platform
import pty
import re
import select
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_demo import ANSWERS, MAIN

ROOT = Path(__file__).resolve().parents[1]
QUICK = {
    "`rtiflow --help`": ["--help"],
    "`rtiflow --version`": ["--version"],
    "argument error: `demo --leds abc`": ["demo", "--leds", "abc"],
    "argument error: `encode` (no arguments)": ["encode"],
}
#: Escape sequences of the terminal (colours, cursor moves), dropped before matching.
ESCAPES = re.compile(rb"\x1b\[[0-9;?]*[A-Za-z]|\x1b\][^\x07]*\x07")
FIRST_BAR = re.compile(r"capture\s+\S*\s*\d+/\d+")
SUMMARY_END = re.compile(r"view it\s+rtiflow serve")


def environment(tree: Path, folder: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PREFECT_")}
    env.update(PYTHONPATH=str(tree), HOME=str(folder), COLUMNS="120", LINES="40", TERM="xterm-256color")
    return env


def quick(tree: Path, args: list[str], repeats: int, folder: Path) -> float | None:
    """Median wall seconds of ``rtiflow ARGS`` (None when the tree does not know it)."""
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        result = subprocess.run([sys.executable, "-c", MAIN, *args], cwd=folder, env=environment(tree, folder),
                                capture_output=True, text=True)
        times.append(time.perf_counter() - started)
        if args == ["--version"] and result.returncode != 0:
            return None
    return statistics.median(times)


def demo_on_terminal(tree: Path, folder: Path, options: list[str]) -> dict:
    """Run ``rtiflow demo OPTIONS`` on a pseudo-terminal; when its milestones came."""
    master, slave = pty.openpty()
    started = time.perf_counter()
    process = subprocess.Popen([sys.executable, "-c", MAIN, "demo", *options], cwd=folder,
                               env=environment(tree, folder), stdin=subprocess.DEVNULL, stdout=slave,
                               stderr=slave, close_fds=True)
    os.close(slave)
    marks: dict[str, float] = {}
    text = b""
    while True:
        ready, _, _ = select.select([master], [], [], 1.0)
        if not ready:
            if process.poll() is not None:
                break
            continue
        try:
            chunk = os.read(master, 65536)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        now = time.perf_counter() - started
        marks.setdefault("first output", now)
        text += chunk
        plain = ESCAPES.sub(b"", text).decode(errors="replace")
        for name, pattern in (("API answers", ANSWERS), ("first progress bar", FIRST_BAR),
                              ("summary", SUMMARY_END)):
            if name not in marks and pattern.search(plain):
                marks[name] = now
    status = process.wait()
    marks["exit (prompt back)"] = time.perf_counter() - started
    os.close(master)
    plain = ESCAPES.sub(b"", text).decode(errors="replace")
    marks["steps"] = next((line.strip() for line in plain.splitlines() if line.startswith("time per step")), "")
    if status != 0:
        tail = ESCAPES.sub(b"", text).decode(errors="replace")[-3000:]
        raise SystemExit(f"rtiflow demo {' '.join(options)} failed ({status}):\n{tail}")
    return marks


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tree", action="append", metavar="LABEL=PATH", help="a source tree to run")
    parser.add_argument("--repeats", type=int, default=5, help="runs of each quick command (median)")
    parser.add_argument("--demo-options", default=None, help="options of the demo instead of its defaults")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "first_hour.md")
    args = parser.parse_args(argv)
    trees = {label: Path(path).resolve() for label, path in
             (item.split("=", 1) for item in (args.tree or [f"this tree={ROOT}"]))}
    options = args.demo_options.split() if args.demo_options else []
    rows: dict[str, dict[str, str]] = {}
    with tempfile.TemporaryDirectory(prefix="rtiflow-first-hour-") as tmp:
        for name, command in QUICK.items():
            for label, tree in trees.items():
                seconds = quick(tree, command, args.repeats, Path(tmp))
                rows.setdefault(name, {})[label] = "–" if seconds is None else f"{seconds:.2f}"
                print(f"{label:>10}: {name} {rows[name][label]} s", flush=True)
        for label, tree in trees.items():
            folder = Path(tmp) / f"demo-{label}"
            folder.mkdir()
            load = os.getloadavg()[0]
            marks = demo_on_terminal(tree, folder, options)
            rows.setdefault("load average before the demo", {})[label] = f"{load:.2f}"
            steps = marks.pop("steps")
            for name, seconds in marks.items():
                rows.setdefault(f"demo: {name}", {})[label] = f"{seconds:.1f}"
            rows.setdefault("demo: its summary's time per step", {})[label] = steps.removeprefix("time per step").strip()
            print(f"{label:>10}: demo {marks}", flush=True)
    labels = list(trees)
    lines = [f"`python benchmarks/bench_first_hour.py {' '.join(f'--tree {k}=…' for k in labels)} "
             f"--repeats {args.repeats}{' --demo-options ' + repr(args.demo_options) if options else ''}` "
             f"on {platform.node()} ({os.cpu_count()} CPUs), Python {platform.python_version()}, "
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. Seconds; quick commands: median of "
             f"{args.repeats}; the demo: one run in a fresh folder on a pseudo-terminal, "
             f"{'`' + args.demo_options + '`' if options else 'each tree with its default options'}.",
             "", "| measure | " + " | ".join(labels) + " |", "| --- |" + " ---: |" * len(labels)]
    order = [*QUICK, "load average before the demo", "demo: first output", "demo: API answers",
             "demo: first progress bar", "demo: summary", "demo: exit (prompt back)",
             "demo: its summary's time per step"]
    for name in order:
        if name in rows:
            lines.append(f"| {name} | " + " | ".join(rows[name].get(label, "–") for label in labels) + " |")
    print("\n".join(lines))
    if args.out:
        args.out.write_text("\n".join(lines) + "\n")
        print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
