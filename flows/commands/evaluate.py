"""``rtiflow evaluate``: PSNR/SSIM of a bundle against the captured images, per light.

``INPUT_DIR`` is a folder of images plus one ``.lp`` light file. Held-out lights come from the
bundle's own record (``info.json`` → ``rtiflow`` → ``holdout``, written by ``rtiflow encode
--holdout``); without one, ``--holdout K`` takes every K-th light (indices K−1, 2K−1, ...).
Writes ``quality.json`` and ``quality.png`` into ``-o REPORT_DIR`` and prints a short table.

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser(prog="rtiflow")
>>> _ = register(parser.add_subparsers(dest="command"))
>>> args = parser.parse_args(["evaluate", "b", "in", "--holdout", "5"])
>>> args.holdout, str(args.output)
(5, '.')
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from flows.commands import HelpFormatter, defaults
from flows.errors import OptionError

__all__ = ["register", "run"]


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``evaluate`` parser."""
    parser = subparsers.add_parser(
        "evaluate",
        help="PSNR/SSIM of a bundle against its input images",
        description="Render a bundle at every light of INPUT_DIR's .lp file, compare with the "
        "images (PSNR, SSIM; in-sample and held-out lights apart) and write quality.json and "
        "quality.png.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("bundle", type=Path, metavar="BUNDLE_DIR", help="bundle folder (info.json + plane_N.jpg)")
    parser.add_argument("input_dir", type=Path, metavar="INPUT_DIR", help="folder of images plus one .lp file")
    parser.add_argument("--holdout", type=int, default=None, metavar="K",
                        help="every K-th light was held out of the fit (used when the bundle records none)")
    parser.add_argument("-o", "--output", type=Path, default=Path("."), metavar="REPORT_DIR",
                        help="folder for quality.json and quality.png")
    parser.add_argument("--lp", type=Path, metavar="FILE",
                        help="the light file (default: the one .lp in INPUT_DIR)")
    parser.add_argument("--kernel", choices=defaults.RBF_KERNELS, default="sigma", metavar="KERNEL",
                        help="RBF interpolation: sigma (relight's Gaussian with the bundle's sigma) or "
                        "adaptive (OpenLIME's)")
    parser.set_defaults(func=run)
    return parser


def _check_report_folder(out: Path, args, lp_path: Path, paths) -> None:
    """Refuse a report folder that is an input folder, or reports that would overwrite an input.

    quality.png in the image folder would become a frame without a light for the next command;
    quality.json in the bundle would be published with it.
    """
    from formats.overlap import OverlapError, check_outside_inputs, same_path

    for folder in (args.input_dir, args.bundle):
        if same_path(out, folder):
            raise OverlapError(f"{out}: the report folder is the input {folder}: choose another (-o)")
    inputs = [lp_path, *paths, *(p for p in Path(args.bundle).iterdir())]
    for name in ("quality.json", "quality.png"):
        check_outside_inputs(out / name, inputs, what="report file")


def run(args) -> int:
    """Evaluate ``args.bundle`` against ``args.input_dir``; write the report into ``args.output``."""
    if args.holdout is not None and args.holdout < 2:
        raise OptionError("--holdout", f"must be an integer >= 2, got {args.holdout}")
    from encode.bundle import read_bundle
    from encode.evaluation import choose_holdout, evaluate_folder, worst_error_map
    from encode.images import check_images
    from encode.report import quality_table, write_quality_json, write_report
    from flows.inputs import lit_stack
    from flows.outputs import check_output_folder
    from flows.progress import progress_bar

    bundle = read_bundle(args.bundle)
    lit = lit_stack(args.input_dir, args.lp)  # the stack as `rtiflow encode` reads it
    lp_path, matched = lit.lp_path, lit.matched
    if lit.below:
        print(f"warning: {lit.below}", file=sys.stderr)
    if matched.note:
        print(f"note: {matched.note}", file=sys.stderr)
    check_images(matched.paths)  # one size, depth and kind, from the headers, before any decoding
    held = choose_holdout(bundle, len(matched.paths), every=args.holdout, bundle_name=str(args.bundle),
                          lights_name=str(lp_path))
    if held.note:
        print(f"note: {held.note}", file=sys.stderr)
    out = check_output_folder(args.output)  # made when the report is written
    _check_report_folder(out, args, lp_path, matched.paths)
    with progress_bar("evaluating") as report:
        result = evaluate_folder(bundle, matched.paths, matched.lights, holdout=held.indices,
                                 rbf_kernel=args.kernel, progress=report)
    result["bundle"]["path"] = str(args.bundle)
    result["input"] = {"folder": str(args.input_dir), "lights": str(lp_path)}
    error = worst_error_map(bundle, matched.paths, matched.lights, result, rbf_kernel=args.kernel)
    json_path = write_quality_json(out / "quality.json", result)
    info = bundle.info
    png_path = write_report(out / "quality.png", result, worst_error=error,
                            title=f"rtiflow quality: {args.bundle.name} ({info.type}/{info.colorspace}, "
                                  f"{info.nplanes} planes, {info.width}x{info.height})")
    print(quality_table(result, limit=5))
    print(f"\nwrote {json_path} and {png_path}")
    return 0
