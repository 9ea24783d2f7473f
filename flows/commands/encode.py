"""``rtiflow encode``: a folder of images plus an ``.lp`` light file to a relight bundle.

``INPUT_DIR`` holds the images (JPEG, PNG, TIFF; 8 or 16 bit) and one ``.lp`` file (or name it
with ``--lp``). Lines of the ``.lp`` are matched to files by name; only when no name resolves are
the images taken in sorted order, and a note says so. The bundle is built in a temporary folder
and renamed to ``OUT_DIR`` at the end, so a failure leaves nothing behind; an existing
``OUT_DIR`` is replaced only with ``--overwrite``.

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser(prog="rtiflow")
>>> _ = register(parser.add_subparsers(dest="command"))
>>> args = parser.parse_args(["encode", "in", "-o", "out", "--method", "ycc", "--ycc-planes", "6,6"])
>>> args.method, parse_ycc_planes(args.ycc_planes)
('ycc', (6, 6))
>>> options_from(args).planes, options_from(args).quality  # the defaults are EncodeOptions'
(18, None)
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from formats.lp import horizon_warning, read_lp
from formats.overlap import check_outside_inputs
from encode.bundle import read_info
from encode.encoder import encode_folder_to
from encode.errors import InputError, OptionError
from encode.images import match_images
from encode.options import COLORPROFILES, DEFAULT_PLANES, METHODS, SPACES, EncodeOptions, format_sample_budget
from flows.commands import HelpFormatter
from flows.inputs import find_lp
from flows.progress import progress_bar

#: :class:`EncodeOptions` fields and the flags that set them, for error messages.
FLAGS = {
    "method": "--method",
    "planes": "--planes",
    "ycc_planes": "--ycc-planes",
    "quality": "--quality",
    "target_kb": "--target-kb",
    "target_psnr": "--target-psnr",
    "sigma": "--sigma",
    "regularisation": "--regularisation",
    "resolution": "--resolution",
    "holdout": "--holdout",
    "space": "--input-space",
    "colorprofile": "--colorprofile",
    "sample_budget": "--sample-budget",
    "workers": "--workers",
}


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``encode`` parser."""
    parser = subparsers.add_parser(
        "encode",
        help="encode an image folder + .lp into a relight bundle",
        description="Fit PTM, LPTM, HSH, RBF, BILINEAR or YCC to a folder of images lit from the "
        "directions of its .lp file and write a relight web bundle (info.json + plane_N.jpg).",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("input", type=Path, metavar="INPUT_DIR", help="folder of images plus one .lp file")
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="OUT_DIR", help="bundle folder to create")
    parser.add_argument("--method", default=EncodeOptions.method, choices=METHODS,
                        help="encoding (default: the one that measures best per byte)")
    parser.add_argument("--planes", type=int, metavar="N", help=f"coefficient planes (defaults: {DEFAULT_PLANES})")
    parser.add_argument("--ycc-planes", metavar="NY,NC", help="ycc: luma and chroma planes (default N/3,N/3)")
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--quality", type=int, default=EncodeOptions.quality, metavar="Q",
                      help="JPEG quality of every plane image, 1-100 (default: one quality per plane image, "
                           "chosen so that the JPEGs cost at most 0.1 dB)")
    size.add_argument("--target-kb", type=float, metavar="KB",
                      help="bundle size in kilobytes: the best rendering that fits")
    size.add_argument("--target-psnr", type=float, metavar="DB",
                      help="held-out PSNR (as cross-validation predicts it) with the fewest bytes")
    parser.add_argument("--sigma", type=float, metavar="S",
                        help="rbf kernel width; for bilinear, relight's Gaussian prior of this width instead of "
                             "the default, a kriging prior cross-validated on the lights")
    parser.add_argument("--regularisation", type=float, metavar="K",
                        help="bilinear Tikhonov weight, or ptm/lptm/hsh ridge weight (0: plain least "
                        "squares); default: cross-validated")
    parser.add_argument("--resolution", type=int, default=EncodeOptions.resolution, metavar="R",
                        help="bilinear grid side")
    parser.add_argument("--holdout", type=int, metavar="K", help="leave every K-th light out of the fit")
    parser.add_argument("--sample-budget", default=format_sample_budget(EncodeOptions.sample_budget), metavar="MB",
                        help="pixel sample for the fit: megabytes, or pixels with a 'px' suffix")
    parser.add_argument("--workers", type=int, default=EncodeOptions.workers, metavar="N",
                        help="threads for decoding and projecting")
    parser.add_argument("--lp", type=Path, metavar="FILE", help="the light file (default: the one .lp in INPUT_DIR)")
    parser.add_argument("--input-space", choices=SPACES, default=EncodeOptions.space,
                        help="how the images are encoded (auto: 8-bit sRGB, 16-bit/float linear)")
    parser.add_argument("--colorprofile", choices=COLORPROFILES, default=EncodeOptions.colorprofile,
                        help="space of the planes: sRGB display values or linear RGB")
    parser.add_argument("--overwrite", action="store_true", help="replace OUT_DIR if it exists")
    parser.set_defaults(func=run)
    return parser


def parse_ycc_planes(text: str | None) -> tuple[int, int] | None:
    """Parse ``NY,NC``; raise :class:`OptionError` naming ``ycc_planes`` on anything else.

    Examples
    --------
    >>> parse_ycc_planes("10, 4"), parse_ycc_planes(None)
    ((10, 4), None)
    """
    if text is None:
        return None
    match = re.fullmatch(r"\s*(\d+)\s*,\s*(\d+)\s*", text)
    if match is None:
        raise OptionError("ycc_planes", f"ycc_planes: expected NY,NC (two integers), got {text!r}")
    return int(match.group(1)), int(match.group(2))


def options_from(args: argparse.Namespace) -> EncodeOptions:
    """The :class:`EncodeOptions` the parsed ``args`` ask for (OptionError when one is wrong)."""
    return EncodeOptions(
        method=args.method,
        planes=args.planes,
        ycc_planes=parse_ycc_planes(args.ycc_planes),
        quality=args.quality,
        target_kb=args.target_kb,
        target_psnr=args.target_psnr,
        sigma=args.sigma,
        regularisation=args.regularisation,
        resolution=args.resolution,
        holdout=args.holdout,
        space=args.input_space,
        colorprofile=args.colorprofile,
        sample_budget=args.sample_budget,
        workers=args.workers,
    )


def run(args) -> int:
    """Encode ``args.input`` into ``args.output``; return the exit code."""
    say = lambda kind, text: print(f"rtiflow encode: {kind}: {text}", file=sys.stderr)  # noqa: E731
    try:
        options = options_from(args)
    except OptionError as exc:
        say("error", exc.renamed(FLAGS[exc.option]) if exc.option in FLAGS else str(exc))
        return 2
    out = args.output
    if out.exists() and not args.overwrite:
        raise InputError(f"{out}: output folder already exists (use --overwrite to replace it)")
    lp_path = args.lp if args.lp is not None else find_lp(args.input)
    if not args.input.is_dir():
        raise InputError(f"{args.input}: input folder not found")
    if not lp_path.is_file():
        raise InputError(f"{lp_path}: light file not found")
    light_file = read_lp(lp_path)
    below = horizon_warning(light_file, source=str(lp_path))
    matched = match_images(args.input, light_file.names, light_file.vectors, source=lp_path.name)
    check_outside_inputs(out, [args.input, lp_path, *matched.paths], replacing=args.overwrite)
    if matched.note:
        say("note", matched.note)
    for warning in [*([below] if below else []), *options.warnings]:
        say("warning", warning)
    with progress_bar(f"encoding {args.method}") as report:
        written = encode_folder_to(out, matched.paths, matched.lights, options, overwrite=args.overwrite,
                                   progress=report)
    info = read_info(written)
    held = (info.extra.get("holdout") or {}).get("indices", [])
    extra = f", {len(held)} held out" if held else ""
    sigma = f", sigma {info.sigma:g}" if info.sigma else ""
    print(
        f"{written}: {info.type}/{info.colorspace}, {info.nplanes} planes, {info.width}x{info.height}, "
        f"{len(info.lights)} lights{extra}{sigma}"
    )
    print(f"  {rate_summary(written, info)}")
    return 0


def rate_summary(folder: Path, info) -> str:
    """One line on the plane images: their qualities, how they were chosen, size and prediction."""
    rate = info.extra.get("rate") or {}
    qualities = rate.get("plane_quality") or [info.quality]
    kb = sum(p.stat().st_size for p in Path(folder).iterdir() if p.is_file()) / 1024
    how = {"quality": "as given", "auto": "chosen to cost at most 0.1 dB", "target_kb": "for --target-kb",
           "target_psnr": "for --target-psnr"}.get(rate.get("mode"), "as given")
    predicted = (rate.get("predicted") or {}).get("held_out_psnr")
    guess = f"; predicted held-out PSNR {predicted:.2f} dB" if predicted is not None else ""
    figures = rate.get("predicted") or {}
    if "smallest_kb" in figures:
        guess += (f"; the target is out of reach: {figures['smallest_kb']:.0f} KB is the smallest at "
                  f"{info.nplanes} planes (fewer --planes go lower)")
    if "best_psnr" in figures:
        guess += "; the target is out of reach: this is the best the fit predicts (more --planes, or another --method)"
    return f"JPEG qualities {','.join(map(str, qualities))} ({how}); {kb:.0f} KB{guess}"
