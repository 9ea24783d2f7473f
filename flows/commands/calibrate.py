"""``rtiflow calibrate``: light directions from the reflective spheres in a folder of images.

Writes the ``.lp`` (the frames with a light, in natural name order, 2 before 10; names
relative to the ``.lp``'s folder when the images are below it, else absolute), ``calib.json``
and ``calib-contact.png`` beside it (in its ``calib/`` subfolder when the ``.lp`` goes into the
image folder, or into ``--report-dir``: never among the images), and optionally a relight
``.dome`` and a new version of a dome profile. ``--sphere X,Y,R`` takes image pixels with x to
the right and y down from the top-left corner, as image viewers show them, and calib.json gives
its points the same way (``center_xy``, ``highlight_xy``). With two spheres it says whether they
agree, and what to do when they do not.

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser(prog="rtiflow")
>>> register(parser.add_subparsers(dest="command"))
>>> args = parser.parse_args(["calibrate", "shots", "-o", "lights.lp", "--sphere", "120,80,40"])
>>> args.spheres, args.output
([(80.0, 120.0, 40.0)], 'lights.lp')
"""

from __future__ import annotations

import argparse
from pathlib import Path

from flows.commands import HelpFormatter, defaults
from flows.errors import OptionError

# The libraries (numpy, OpenCV, calib) are imported by the functions that run the command, so
# that building the parser for ``rtiflow --help`` loads none of them.


def parse_sphere(text: str) -> tuple[float, float, float]:
    """``X,Y,R`` in image pixels (x right, y down) to ``(row, col, radius)``.

    Examples
    --------
    >>> parse_sphere("812,640,95")
    (640.0, 812.0, 95.0)
    """
    try:
        x, y, r = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y,R in pixels (e.g. 812,640,95), not {text!r}") from None
    if r <= 2:
        raise argparse.ArgumentTypeError(f"the radius must be larger than 2 pixels, not {r}")
    return (y, x, r)


def _box(text: str):
    try:
        x, y, w, h = (int(float(v)) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y,W,H in pixels, not {text!r}") from None
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError("the patch width and height must be positive")
    return (y, x, y + h, x + w)


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, not {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive, not {value}")
    return value


def register(subparsers) -> None:
    """Add the ``calibrate`` subcommand."""
    parser = subparsers.add_parser(
        "calibrate",
        help="estimate light directions from chrome or black glossy spheres",
        description="Estimate each image's light direction from the reflective spheres it shows.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("input", metavar="INPUT_DIR", help="folder of images (PNG, JPEG, TIFF, TGA), one per light")
    parser.add_argument("-o", "--output", metavar="LIGHTS.lp", required=True, help="the .lp file to write")
    parser.add_argument("--report-dir", metavar="DIR", type=Path,
                        help="folder for calib.json and calib-contact.png (default: beside the .lp, "
                             "or its calib/ subfolder when the .lp goes into INPUT_DIR)")
    parser.add_argument("--sphere", dest="spheres", metavar="X,Y,R", type=parse_sphere, action="append",
                        help="a sphere's centre and radius in image pixels (repeatable); found automatically if absent")
    parser.add_argument("--focal-mm", type=_positive, help="lens focal length, for the perspective model")
    parser.add_argument("--sensor-width-mm", type=_positive, help="sensor width, for the perspective model")
    parser.add_argument("--no-exif", action="store_true", help="do not read the lens from the images' EXIF")
    parser.add_argument("--image-width-mm", type=_positive, help="width of the imaged area, so positions are in mm")
    parser.add_argument("--dome-diameter-mm", type=_positive, help="dome diameter, recorded in the profile and .dome")
    parser.add_argument("--white-patch", type=_box, metavar="X,Y,W,H", help="a flat white area giving per-light gains")
    parser.add_argument("--exclude", metavar="GLOB", action="append", default=[], help="skip matching file names")
    parser.add_argument("--min-lights", type=int, default=3, help="fewer usable frames is an error")
    parser.add_argument("--no-refine", action="store_true", help="use --sphere circles as given, without fitting")
    parser.add_argument("--tone", choices=defaults.TONES, default=defaults.TONE,
                        help="the images' tone curve: linear (developed RAW) or srgb (camera JPEGs); "
                             "undone for the glossy-lobe and shading fits")
    parser.add_argument("--profile-out", metavar="PROFILE.json", help="add the result as a new dome-profile version")
    parser.add_argument("--dome-out", metavar="FILE.dome", help="also write a relight .dome file")
    parser.set_defaults(func=run)


def _camera(args, first: Path, width: int):
    """The camera model (:class:`calib.direction.Camera`) and where it came from."""
    from calib.direction import Camera
    from calib.io import read_lens

    if (args.focal_mm is None) != (args.sensor_width_mm is None):
        given = "--focal-mm" if args.focal_mm is not None else "--sensor-width-mm"
        raise OptionError(given, "give both --focal-mm and --sensor-width-mm for the perspective model, or neither")
    if args.focal_mm is not None:
        return Camera.from_lens(args.focal_mm, args.sensor_width_mm, width), "command line"
    lens = None if args.no_exif else read_lens(first)
    if lens is not None:
        return Camera.from_lens(lens[0], lens[1], width), f"EXIF of {first.name}"
    return Camera(), "orthographic (no focal length)"


def report_folder(args, lp_path: Path) -> Path:
    """Where ``calib.json`` and the contact sheet go: never into the image folder itself.

    The contact sheet is a PNG without a light: in the image folder it would be taken for a
    frame by the next command (``encode`` refuses a folder whose images the ``.lp`` does not
    all name; a second ``calibrate`` would calibrate it).
    """
    from formats.overlap import same_path

    images = Path(args.input)
    if args.report_dir is not None:
        if same_path(args.report_dir, images):
            raise OptionError("--report-dir", f"{args.report_dir} is the image folder: choose another")
        return args.report_dir
    folder = lp_path.parent
    return folder / "calib" if same_path(folder, images) else folder


def run(args) -> int:
    """Run the calibration and write its files; return the exit code."""
    import numpy as np

    from calib.calibrate import calibrate
    from calib.io import ImageStack, led_indices, list_images, read_image
    from calib.outputs import CONTACT_SHEET, DOCUMENT, dome_file, lp_names, write_calibration
    from calib.profile import add_profile_version, profile_from_calibration, profile_versions
    from calib.report import spread_verdict
    from flows.progress import progress_bar
    from formats.overlap import check_outside_inputs

    lp_path = Path(args.output)
    if lp_path.suffix.lower() != ".lp":
        raise OptionError("-o", f"the output must be an .lp file, got {lp_path}")
    if args.min_lights < 1:
        raise OptionError("--min-lights", f"must be at least 1, got {args.min_lights}")
    if args.profile_out and Path(args.profile_out).exists():
        profile_versions(args.profile_out)  # a broken profile fails here, before any work
    reports = report_folder(args, lp_path)
    paths = list_images(args.input, exclude=args.exclude)
    outputs = [lp_path, reports / DOCUMENT, reports / CONTACT_SHEET] + ([Path(args.dome_out)] if args.dome_out else [])
    for output in outputs:
        check_outside_inputs(output, paths, what="output file")
    stack = ImageStack(paths)
    stack.check_headers()  # a mismatched or oversized stack is refused before any decoding
    first = read_image(paths[0])
    height, width = first.shape[:2]
    camera, camera_source = _camera(args, paths[0], width)
    pixel_size = args.image_width_mm / width if args.image_width_mm else None
    with progress_bar(f"calibrating {len(paths)} images") as report:
        cal = calibrate(
            stack, names=stack.names, spheres=args.spheres, camera=camera, pixel_size_mm=pixel_size,
            refine=not args.no_refine, min_lights=args.min_lights, white_patch=args.white_patch,
            dome_radius_mm=args.dome_diameter_mm / 2 if args.dome_diameter_mm and pixel_size else None,
            tone=args.tone, progress=report,
        )
    dome = None
    if args.dome_out:
        dome = (args.dome_out, dome_file(cal, dome_diameter_mm=args.dome_diameter_mm,
                                         image_width_mm=args.image_width_mm, label=lp_path.stem,
                                         notes=f"rtiflow calibrate {Path(args.input)}"))
    written = write_calibration(lp_path, cal, lp_names(paths, lp_path), source=str(Path(args.input)),
                                camera_source=camera_source, dome=dome, report_dir=reports)
    if args.profile_out:
        gains = None if cal.gains is None else np.where(np.isfinite(cal.gains), cal.gains, 1.0)
        profile = profile_from_calibration(
            cal, led_indices(stack.names), dome_diameter_mm=args.dome_diameter_mm, gains=gains,
            source=str(Path(args.input).resolve()),
        )
        added = add_profile_version(args.profile_out, profile)
        print(f"added version {added.version} to {args.profile_out}")
    summary = written.document["summary"]
    print(f"calibrated {summary['valid']} of {summary['frames']} images from {summary['spheres']} sphere(s)")
    verdict = spread_verdict(summary, cal.direction_sources)
    if verdict:
        print(f"  {verdict}")
    for name, reason in cal.rejected.items():
        print(f"  rejected {name}: {reason}")
    for warning in cal.warnings:
        print(f"  warning: {warning}")
    print(f"wrote {lp_path}; {DOCUMENT} and {CONTACT_SHEET} in {reports}")
    return 0
