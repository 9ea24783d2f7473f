"""kill -9 at random steps, then ``--resume``: count frames, reshoots of kept LEDs, missing LEDs.

    python benchmarks/bench_dome_resume.py --rounds 10 --leds 16
    python benchmarks/bench_dome_resume.py --rounds 5 --leds 8 --dialect rti-v1
"""

from __future__ import annotations

import argparse
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dome.session import read_journal, session_progress  # noqa: E402
from dome.testing import check_simulated_session  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--leds", type=int, default=16)
    parser.add_argument("--faults", default="drop-reply,missed-shot,duplicate")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--dialect", default="rtidome", help="dome dialect of the simulator")
    args = parser.parse_args(argv)
    rng = random.Random(args.seed)
    bad = 0
    with tempfile.TemporaryDirectory() as tmp:
        for n in range(args.rounds):
            # journal lines an LED takes: fewer in a dialect without keepalives or replies
            per_led = {"rtipy": 5, "usbio24": 6}.get(args.dialect, 12)
            kill_at = rng.randint(5, per_led * args.leds)
            child = subprocess.Popen(
                [sys.executable, "-m", "flows", "capture", "--simulate", "--leds", str(args.leds),
                 "--size", "160x120", "--dark", "--seed", str(n), "--faults", args.faults,
                 "--dialect", args.dialect, "--out", tmp], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
            folder = Path(child.stdout.readline().decode().strip())
            while child.poll() is None:
                lines = (folder / "journal.jsonl").read_bytes().count(b"\n") if (folder / "journal.jsonl").exists() else 0
                if lines >= kill_at:
                    break
                time.sleep(0.005)
            if child.poll() is None:
                os.kill(child.pid, signal.SIGKILL)
            else:
                print(f"round {n}: the run ended (exit {child.returncode}) before journal line "
                      f"{kill_at}: resumed all the same")
            child.wait()
            child.stdout.close()
            for e in read_journal(folder):
                if e["event"] == "run-start":
                    shutil.rmtree(Path(e["port"]).parent, ignore_errors=True)
            before = session_progress(folder)
            code = subprocess.call([sys.executable, "-m", "flows", "capture", "--simulate",
                                    "--resume", str(folder)], cwd=ROOT, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL)
            events = read_journal(folder)
            kept = [e["led"] for e in events if e["event"] == "frame"]
            second = max(i for i, e in enumerate(events) if e["event"] == "run-start")
            again = {e["led"] for e in events[second:] if e["event"] == "shot" and e.get("led")}
            twice = sorted(again & set(before.done))
            dead = sorted(set(before.dead) | {e["led"] for e in events if e["event"] == "dead-led"})
            missing = sorted(set(range(1, args.leds + 1)) - set(kept) - set(dead))
            wrong = [c.led for c in check_simulated_session(folder) if c.identified != c.led]
            dup = len(kept) - len(set(kept))
            ok = code == 0 and not twice and not missing and not wrong and not dup
            bad += not ok
            print(f"round {n}: killed at journal line {kill_at:>4}: {len(before.done):>2} frames kept, "
                  f"resume shot {len(set(kept) - set(before.done)):>2} more -> {len(set(kept))} frames, "
                  f"{len(dead)} dead, kept LEDs shot again {len(twice)}, frames kept twice {dup}, "
                  f"missing {len(missing)}, wrong {len(wrong)} {'OK' if ok else 'FAIL'}", flush=True)
    print(f"{args.rounds - bad}/{args.rounds} rounds correct")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
