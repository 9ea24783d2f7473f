"""Development speed (workers 1 vs 2) and the photometric check against rawpy's defaults.

    python benchmarks/bench_dome_develop.py               # 24 frames of 1024x768
    python benchmarks/bench_dome_develop.py --frames 48 --size 2048x1536
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dome.camera import SimulatedCamera, simulated_leds  # noqa: E402
from dome.develop import develop_frame, develop_session  # noqa: E402
from dome.dng import encode_dng  # noqa: E402
from dome.session import new_session  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument("--size", default="1024x768")
    args = parser.parse_args(argv)
    size = tuple(int(v) for v in args.size.split("x"))
    leds = simulated_leds(args.frames)
    with tempfile.TemporaryDirectory() as tmp:
        cam = SimulatedCamera(Path(tmp, "hot"), leds=leds, size=size, exposure=1.2)
        folder = new_session(tmp, leds=list(leds), dark=True, session_id="bench")
        start = time.monotonic()
        for led in leds:
            data = encode_dng(cam.render_raw({led: 254}, shot=led), black=cam.black, white=cam.white,
                              neutral=cam.neutral)
            (folder / "raw" / f"led-{led:03d}.dng").write_bytes(data)
        (folder / "raw" / "dark.dng").write_bytes(encode_dng(cam.render_raw({}), black=cam.black,
                                                             white=cam.white, neutral=cam.neutral))
        print(f"rendered {args.frames} DNGs of {args.size} in {time.monotonic() - start:.1f} s")
        for workers in (1, 2):
            start = time.monotonic()
            develop_session(folder, workers=workers)
            took = time.monotonic() - start
            print(f"develop, workers={workers}: {took:.2f} s ({args.frames / took:.1f} frames/s)")
        led = min(3, args.frames)
        dim, bright_path = Path(tmp, "dim.dng"), folder / "raw" / f"led-{led:03d}.dng"
        dim.write_bytes(encode_dng(cam.render_raw({led: 127}, shot=999), black=cam.black,
                                   white=cam.white, neutral=cam.neutral))
        dark = folder / "raw" / "dark.dng"
        wb = [1 / cam.neutral[0], 1.0, 1 / cam.neutral[2], 1.0]
        a = develop_frame(bright_path, wb=wb, dark_path=dark)[0].astype(float)
        b = develop_frame(dim, wb=wb, dark_path=dark)[0].astype(float)
        mask = (b > 0.02 * 65535) & (a < 0.98 * 65535)
        import rawpy

        out = []
        for path in (bright_path, dim):
            with rawpy.imread(str(path)) as raw:
                out.append(raw.postprocess(gamma=(1, 1), no_auto_bright=True, output_bps=16).astype(float))
        m2 = (out[1] > 0.02 * 65535) & (out[0] < 0.98 * 65535)
        with rawpy.imread(str(bright_path)) as raw:
            peak = (int(raw.raw_image_visible.max()) - cam.black) / (cam.white - cam.black)
        print(f"2x light (LED {led}, bright frame peak at {peak:.2f} of white) -> developed ratio: "
              f"rtiflow recipe {a[mask].sum() / b[mask].sum():.5f}, rawpy README linear recipe "
              f"{out[0][m2].sum() / out[1][m2].sum():.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
