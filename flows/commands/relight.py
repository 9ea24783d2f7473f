"""``rtiflow relight``: render a bundle under one light to an 8-bit sRGB PNG.

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser(prog="rtiflow")
>>> _ = register(parser.add_subparsers(dest="command"))
>>> args = parser.parse_args(["relight", "b", "--light", "0", "0", "1", "-o", "x.png"])
>>> args.light, args.kernel
([0.0, 0.0, 1.0], 'sigma')
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import cv2
import numpy as np

from encode.bundle import read_bundle
from encode.render import RBF_KERNELS, render, to_uint8
from flows.commands import HelpFormatter
from flows.errors import FlowsError, OptionError
from flows.outputs import check_output_folder, output_folder
from formats.colour import srgb_encode
from formats.durable import write_bytes


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``relight`` parser."""
    parser = subparsers.add_parser(
        "relight",
        help="render a bundle under one light to a PNG",
        description="Render a relight bundle under a light direction with the CPU reference "
        "renderer and write an 8-bit sRGB PNG.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("bundle", type=Path, help="bundle folder (info.json + plane_N.jpg)")
    parser.add_argument("--light", nargs=3, type=float, required=True, metavar=("X", "Y", "Z"),
                        help="light direction: x image right, y image top, z toward the camera (normalised)")
    parser.add_argument("-o", "--output", type=Path, required=True, help="PNG file to write")
    parser.add_argument("--kernel", choices=RBF_KERNELS, default="sigma",
                        help="RBF interpolation: relight's Gaussian with the bundle's sigma, or OpenLIME's adaptive one")
    parser.set_defaults(func=run)
    return parser


def write_png(path: Path, rgb: np.ndarray) -> Path:
    """Write an RGB uint8 image as PNG, atomically and durably (:mod:`formats.durable`); return it.

    Raises
    ------
    OSError
        The file cannot be written (nothing is left behind then).
    """
    ok, data = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
    if not ok:  # pragma: no cover - OpenCV always encodes an 8-bit RGB image
        raise FlowsError(f"{path}: PNG encoding failed")
    return write_bytes(path, data.tobytes())


def run(args) -> int:
    """Render ``args.bundle`` at ``args.light`` into ``args.output``."""
    light = np.asarray(args.light, dtype=np.float64)
    if not all(math.isfinite(v) for v in light) or np.linalg.norm(light) < 1e-9:
        raise OptionError("--light", f"needs a non-zero finite direction, got {' '.join(map(str, args.light))}")
    if args.output.suffix.lower() != ".png":
        raise OptionError("-o", f"the output must be a .png file, got {args.output}")
    bundle = read_bundle(args.bundle)
    check_output_folder(args.output.parent)
    image = render(bundle, light, rbf_kernel=args.kernel)
    if bundle.info.colorprofile == "RGB":  # linear planes: encode for display
        image = srgb_encode(np.clip(image, 0, 255) / np.float32(255)) * np.float32(255)
    output_folder(args.output.parent)
    write_png(args.output, to_uint8(image))
    info = bundle.info
    print(f"{args.output}: {info.type}/{info.colorspace} {info.width}x{info.height} at light "
          f"({', '.join(f'{v:.3f}' for v in light / np.linalg.norm(light))})")
    return 0
