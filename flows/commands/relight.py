"""``rtiflow relight``: render a bundle under one light to an 8-bit sRGB PNG.

The light is a direction: any three finite numbers not all zero, normalised (``0 0 5`` is
straight down the camera axis, and so is ``0 0 1e300``). A dome lights the object from above
its plane, and no bundle holds a light from below: PTM and HSH extrapolate there, the
octahedral map of BILINEAR folds the lower hemisphere onto the upper. So a light up to
:data:`HORIZON_TOLERANCE_DEG` below the horizon (a grazing light given with a little noise, or
copied from a calibration) renders with one warning line, and one further below is refused.

The PNG never goes inside the bundle folder: there it would overwrite one of the bundle's own
files (``-o BUNDLE/plane_0.jpg``, ``-o BUNDLE/materials.png``) or be published with it.

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser(prog="rtiflow")
>>> _ = register(parser.add_subparsers(dest="command"))
>>> args = parser.parse_args(["relight", "b", "--light", "0", "0", "1", "-o", "x.png"])
>>> args.light, args.kernel
([0.0, 0.0, 1.0], 'sigma')
>>> check_light([0.0, 0.0, -1.0])
Traceback (most recent call last):
...
flows.errors.OptionError: --light: points 90.0° below the horizon (z < 0): a dome light is above the object, give z >= 0
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

from flows.commands import HelpFormatter, defaults
from flows.errors import FlowsError, OptionError

__all__ = ["register", "run", "check_light", "check_output", "HORIZON_TOLERANCE_DEG"]

#: How far below the horizon (degrees) a light may point and still render, with a warning.
#: Five degrees covers the noise of a calibrated grazing LED; beyond it the light is not one a
#: dome has, and the render would be the bundle's extrapolation, not the object.
HORIZON_TOLERANCE_DEG = 5.0


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``relight`` parser."""
    parser = subparsers.add_parser(
        "relight",
        help="render a bundle under one light to a PNG",
        description="Render a relight bundle under a light direction with the CPU reference "
        "renderer and write an 8-bit sRGB PNG.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("bundle", type=Path, metavar="BUNDLE_DIR", help="bundle folder (info.json + plane_N.jpg)")
    parser.add_argument("--light", nargs=3, type=float, required=True, metavar=("X", "Y", "Z"),
                        help="light direction: x image right, y image top, z toward the camera "
                        f"(normalised; z >= 0, or at most {HORIZON_TOLERANCE_DEG:g}° below the horizon)")
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="PNG",
                        help="PNG file to write (outside the bundle folder)")
    parser.add_argument("--kernel", choices=defaults.RBF_KERNELS, default="sigma", metavar="KERNEL",
                        help="RBF interpolation: sigma (relight's Gaussian with the bundle's sigma) or "
                        "adaptive (OpenLIME's)")
    parser.set_defaults(func=run)
    return parser


def check_light(light):
    """Return ``--light`` as a unit vector (an ndarray) and a warning (or None); refuse what no dome has.

    Raises
    ------
    OptionError
        Naming ``--light``: a non-finite number, the zero vector, or a light more than
        :data:`HORIZON_TOLERANCE_DEG` below the horizon.

    Examples
    --------
    >>> unit, warning = check_light([3.0, 0.0, 4.0])
    >>> unit.tolist(), warning
    ([0.6, 0.0, 0.8], None)
    >>> check_light([1.0, 0.0, -0.05])[1]
    '--light: points 2.9° below the horizon (z < 0); the bundle has no light there, the render extrapolates'
    """
    from encode.render import normalise_light

    shown = " ".join(map(str, light))
    if not all(math.isfinite(v) for v in light):
        raise OptionError("--light", f"needs a non-zero finite direction, got {shown}")
    try:
        unit = normalise_light(light)
    except ValueError:
        raise OptionError("--light", f"needs a non-zero finite direction, got {shown}") from None
    below = math.degrees(math.asin(min(1.0, max(0.0, -float(unit[2])))))
    if below > HORIZON_TOLERANCE_DEG:
        raise OptionError("--light", f"points {below:.1f}° below the horizon (z < 0): a dome light is above "
                                     "the object, give z >= 0")
    if unit[2] < 0:
        return unit, (f"--light: points {below:.1f}° below the horizon (z < 0); the bundle has no light "
                      "there, the render extrapolates")
    return unit, None


def check_output(output: Path, bundle: Path) -> None:
    """Refuse an ``-o`` that is not a ``.png`` file outside the bundle folder.

    Symbolic links are resolved first, so a link into the bundle is the bundle.

    Raises
    ------
    OptionError
        Naming ``-o``.
    """
    from formats.info_json import bundle_folder

    folder = bundle_folder(bundle)
    real_out = Path(os.path.realpath(output))
    real_folder = Path(os.path.realpath(folder))
    if real_out == real_folder or real_out.is_relative_to(real_folder):
        if real_out == real_folder:
            what = "is the bundle folder"
        elif os.path.lexists(output):
            what = "is one of the bundle's own files"
        else:
            what = "is inside the bundle folder"
        raise OptionError("-o", f"{output} {what} ({folder}): write the render outside the bundle")
    if output.suffix.lower() != ".png":
        raise OptionError("-o", f"the output must be a .png file, got {output}")


def write_png(path: Path, rgb) -> Path:
    """Write an RGB uint8 image (ndarray of shape (H, W, 3)) as PNG, atomically and durably
    (:mod:`formats.durable`); return it.

    Raises
    ------
    OSError
        The file cannot be written (nothing is left behind then).
    """
    import cv2
    import numpy as np

    from formats.durable import write_bytes

    ok, data = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
    if not ok:  # pragma: no cover - OpenCV always encodes an 8-bit RGB image
        raise FlowsError(f"{path}: PNG encoding failed")
    return write_bytes(path, data.tobytes())


def run(args) -> int:
    """Render ``args.bundle`` at ``args.light`` into ``args.output``."""
    import numpy as np

    from encode.bundle import read_bundle
    from encode.render import render, to_uint8
    from flows.outputs import check_output_folder, output_folder
    from formats.colour import srgb_encode

    light, warning = check_light(args.light)
    check_output(args.output, args.bundle)
    bundle = read_bundle(args.bundle)
    check_output_folder(args.output.parent)
    if warning:
        print(f"rtiflow relight: warning: {warning}", file=sys.stderr)
    image = render(bundle, light, rbf_kernel=args.kernel)
    if bundle.info.colorprofile == "RGB":  # linear planes: encode for display
        image = srgb_encode(np.clip(image, 0, 255) / np.float32(255)) * np.float32(255)
    output_folder(args.output.parent)
    write_png(args.output, to_uint8(image))
    info = bundle.info
    print(f"{args.output}: {info.type}/{info.colorspace} {info.width}x{info.height} at light "
          f"({', '.join(f'{v:.3f}' for v in light)})")
    return 0
