"""The capture fault matrix at a larger size: every fault alone and all mixed, several seeds.

Each session is checked from the image content (sphere highlights against the LED geometry in
simulator.json) and the table reports, per run: LEDs, frames kept, dead LEDs, wrong frames,
missing frames, the faults injected and the sequencer's counts, and the wall time.

    python benchmarks/bench_dome_faults.py                 # 32 LEDs, 320x240, seeds 1-3
    python benchmarks/bench_dome_faults.py --leds 48 --size 640x480 --seeds 1 2 3 4 5
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dome.capture import ALL_FAULTS, simulate_capture  # noqa: E402
from dome.testing import check_simulated_session  # noqa: E402

RATES = {"drop-reply": 0.08, "garbage": 0.08, "slow-reply": 0.05, "reset": 0.02, "unplug": 0.01,
         "missed-shot": 0.1, "duplicate": 0.1, "late-file": 0.08, "truncated": 0.08}


def one(out: Path, faults: list[str], seed: int, leds: int, size: tuple[int, int]) -> dict:
    start = time.monotonic()
    result = simulate_capture(out, leds=leds, size=size, faults=faults, seed=seed, rates=RATES,
                              dark=True)
    checks = check_simulated_session(result.session_dir)
    wrong = [c.led for c in checks if c.identified != c.led or c.error_px > 1.5]
    injected = {k[6:]: v for k, v in result.counts.items() if k.startswith("fault:")}
    return {"faults": "+".join(faults) if len(faults) < 3 else "all", "seed": seed,
            "frames": len(result.frames), "dead": len(result.dead), "wrong": len(wrong),
            "missing": len(result.missing), "state": result.state,
            "injected": sum(injected.values()), "shots": result.counts["shots"],
            "reshoots": result.counts["reshoots"], "recoveries": result.counts["recoveries"],
            "max_err_px": max((c.error_px for c in checks), default=0.0),
            "seconds": time.monotonic() - start, "detail": injected}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--leds", type=int, default=32)
    parser.add_argument("--size", default="320x240")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--mixed-only", action="store_true")
    args = parser.parse_args(argv)
    size = tuple(int(v) for v in args.size.split("x"))
    cases = [] if args.mixed_only else [[f] for f in ALL_FAULTS]
    cases.append(list(ALL_FAULTS))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for faults in cases:
            for seed in args.seeds:
                row = one(Path(tmp), faults, seed, args.leds, size)
                rows.append(row)
                print(f"{row['faults']:>12} seed {seed}: {row['state']:<10} frames {row['frames']:>3} "
                      f"dead {row['dead']} wrong {row['wrong']} missing {row['missing']} | "
                      f"injected {row['injected']:>3} shots {row['shots']:>3} reshoots "
                      f"{row['reshoots']:>3} recoveries {row['recoveries']:>2} | max err "
                      f"{row['max_err_px']:.2f} px | {row['seconds']:.1f} s", flush=True)
    bad = [r for r in rows if r["wrong"] or r["missing"] or r["state"] != "complete"]
    total = sum(r["frames"] for r in rows)
    print(f"\n{len(rows)} sessions, {total} frames kept, {sum(r['dead'] for r in rows)} dead LEDs "
          f"named, {sum(r['injected'] for r in rows)} faults injected, "
          f"{sum(r['wrong'] for r in rows)} wrong frames, {sum(r['missing'] for r in rows)} missing")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
