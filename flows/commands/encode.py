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

from flows.commands import HelpFormatter, defaults

#: :class:`EncodeOptions` fields and the flags that set them, for error messages.
FLAGS = {
    "method": "--method",
    "planes": "--planes",
    "ycc_planes": "--ycc-planes",
    "quality": "--quality",
    "target_kb": "--target-kb",
    "target_psnr": "--target-psnr",
    "codec": "--codec",
    "normals": "--normals",
    "light_model": "--light-model",
    "pixel_size_mm": "--pixel-size-mm",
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
    parser.add_argument("--method", default=defaults.METHOD, choices=defaults.METHODS, metavar="METHOD",
                        help=f"encoding: {', '.join(defaults.METHODS)} (default: {defaults.METHOD}, the one "
                        "that measures best per byte)")
    parser.add_argument("--planes", type=int, metavar="N",
                        help=f"coefficient planes (default: {defaults.plane_defaults()})")
    parser.add_argument("--ycc-planes", metavar="NY,NC", help="ycc: luma and chroma planes (default: N/3,N/3)")
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--quality", type=int, metavar="Q",
                      help="quality of every plane image, 1-100 on the codec's scale (default: one per plane "
                           "image, chosen so that the plane images cost at most 0.1 dB)")
    size.add_argument("--target-kb", type=float, metavar="KB",
                      help="bundle size in kilobytes: the best rendering that fits")
    size.add_argument("--target-psnr", type=float, metavar="DB",
                      help="held-out PSNR (as cross-validation predicts it) with the fewest bytes")
    parser.add_argument("--codec", default=defaults.CODEC, choices=defaults.CODECS, metavar="CODEC",
                        help="plane images: jpeg (relight's layout, read by OpenLIME and relight), or avif / "
                        "webp, one greyscale image per plane for rtiflow's viewer only: avif needs a quarter "
                        "fewer bytes than jpeg for the same rendering but encodes about 10 times slower, webp "
                        "up to a fifth more (default: %(default)s)")
    parser.add_argument("--light-model", default="auto", choices=("auto", "directional", "near"), metavar="MODEL",
                        help="directional: one light direction per image; near: the .lp holds LED positions in "
                        "mm and each pixel is corrected for its own light directions and the 1/d² falloff "
                        "before the fit (needs --pixel-size-mm or --image-width-mm); auto: near when the .lp "
                        "holds positions and the pixel size is given (default: %(default)s)")
    size_of = parser.add_mutually_exclusive_group()
    size_of.add_argument("--pixel-size-mm", type=float, metavar="MM", help="size of one pixel on the object plane")
    size_of.add_argument("--image-width-mm", type=float, metavar="MM",
                         help="width of the imaged area on the object plane (the pixel size is this / image width)")
    parser.add_argument("--normals", action="store_true",
                        help="also compute surface normals by photometric stereo (robust to shadows and "
                        "highlights) and add them to the bundle as normals.png, for the viewer's normals, "
                        "specular and relief modes")
    parser.add_argument("--sigma", type=float, metavar="S",
                        help="rbf kernel width; for bilinear, relight's Gaussian prior of this width instead of "
                             "the default, a kriging prior cross-validated on the lights")
    parser.add_argument("--regularisation", type=float, metavar="K",
                        help="bilinear Tikhonov weight, or ptm/lptm/hsh ridge weight (0: plain least "
                        "squares); default: cross-validated")
    parser.add_argument("--resolution", type=int, default=defaults.RESOLUTION, metavar="R",
                        help="bilinear grid side")
    parser.add_argument("--holdout", type=int, metavar="K", help="leave every K-th light out of the fit")
    parser.add_argument("--sample-budget", default=defaults.SAMPLE_BUDGET, metavar="MB",
                        help="pixel sample for the fit: megabytes, or pixels with a 'px' suffix")
    parser.add_argument("--workers", type=int, default=defaults.ENCODE_WORKERS, metavar="N",
                        help="threads for decoding and projecting")
    parser.add_argument("--lp", type=Path, metavar="FILE", help="the light file (default: the one .lp in INPUT_DIR)")
    parser.add_argument("--input-space", choices=defaults.SPACES, default=defaults.SPACE, metavar="SPACE",
                        help=f"how the images are encoded: {', '.join(defaults.SPACES)} (auto: 8-bit sRGB, "
                        "16-bit/float linear)")
    parser.add_argument("--colorprofile", choices=defaults.COLORPROFILES, default=defaults.COLORPROFILE,
                        metavar="PROFILE",
                        help="space of the planes: sRGB display values or linear RGB (RGB)")
    parser.add_argument("--tiles", action="store_true",
                        help="write the planes as DeepZoom pyramids (plane_N.dzi + tiles), straight from the "
                        "planes: for captures larger than one WebGL texture (JPEG planes only)")
    parser.add_argument("--tile-size", type=int, default=256, metavar="T", help="tile side with --tiles")
    cluster = parser.add_argument_group("one capture across a Dask cluster (decode and projection as tasks; "
                                        "the same bytes as one process)")
    cluster.add_argument("--dask-workers", type=int, metavar="N",
                         help="start a local Dask cluster of N single-threaded worker processes")
    cluster.add_argument("--dask-address", metavar="ADDR",
                         help="use a running Dask scheduler, tcp://HOST:PORT; its workers must see --tmp-dir")
    parser.add_argument("--tmp-dir", type=Path, metavar="DIR",
                        help="where the temporary pixel stack and planes go (default: the system's; "
                        "about lights x width x height x 3 bytes)")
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
        from encode.errors import OptionError

        raise OptionError("ycc_planes", f"ycc_planes: expected NY,NC (two integers), got {text!r}")
    return int(match.group(1)), int(match.group(2))


def options_from(args: argparse.Namespace):
    """The :class:`encode.options.EncodeOptions` the parsed ``args`` ask for (OptionError when one is wrong)."""
    from encode.options import EncodeOptions

    return EncodeOptions(
        method=args.method,
        planes=args.planes,
        ycc_planes=parse_ycc_planes(args.ycc_planes),
        quality=args.quality,
        target_kb=args.target_kb,
        target_psnr=args.target_psnr,
        codec=args.codec,
        normals=args.normals,
        pixel_size_mm=args.pixel_size_mm,
        sigma=args.sigma,
        regularisation=args.regularisation,
        resolution=args.resolution,
        holdout=args.holdout,
        space=args.input_space,
        colorprofile=args.colorprofile,
        sample_budget=args.sample_budget,
        workers=args.workers,
    )


def light_model(args, options, light_file, matched, lp_path):
    """The options with the light model decided, the lights to encode with, and a note (or None).

    ``auto`` is ``near`` when the ``.lp`` holds LED positions and the pixel size is known
    (``--pixel-size-mm``, or ``--image-width-mm`` over the image width); otherwise the lights
    are directions (positions then count as the directions from the image centre).
    """
    import dataclasses

    from encode.errors import OptionError
    from formats.images import read_header

    size = options.pixel_size_mm
    if args.image_width_mm is not None:
        if not args.image_width_mm > 0:
            raise OptionError("pixel_size_mm", f"pixel_size_mm: --image-width-mm must be a positive number of mm, "
                              f"got {args.image_width_mm}")
        header = read_header(matched.paths[0])
        size = args.image_width_mm / header.width
    positions = light_file.holds_positions
    model = args.light_model
    if model == "near" and not positions:
        raise OptionError("light_model", f"light_model near: {lp_path} holds unit directions, not LED positions in mm")
    if model == "auto":
        model = "near" if positions and size is not None else "directional"
    note = None
    if positions and model == "directional":
        note = (f"{lp_path.name} holds LED positions: encoded as the directions from the image centre"
                + ("" if args.light_model == "directional" else
                   "; give --image-width-mm or --pixel-size-mm to correct every pixel for near lights"))
    options = dataclasses.replace(options, light_model=model, pixel_size_mm=size)
    return options, (light_file.vectors if model == "near" else matched.lights), note


def run(args) -> int:
    """Encode ``args.input`` into ``args.output``; return the exit code."""
    from encode.bundle import read_info
    from encode.encoder import encode_folder_to
    from encode.errors import InputError, OptionError
    from flows.dask import encode_executor
    from flows.errors import OptionError as FlowsOptionError
    from flows.inputs import lit_stack
    from flows.launch import runner_choice
    from flows.progress import progress_bar
    from formats.overlap import check_outside_inputs

    say = lambda kind, text: print(f"rtiflow encode: {kind}: {text}", file=sys.stderr)  # noqa: E731
    try:
        choice = runner_choice(args)
    except FlowsOptionError as exc:
        say("error", str(exc))
        return 2
    if args.tiles and args.codec != "jpeg":
        say("error", f"--tiles: DeepZoom tiles hold JPEG planes, not --codec {args.codec}")
        return 2
    if not 16 <= args.tile_size <= 4096:
        say("error", f"--tile-size: must be in 16..4096, got {args.tile_size}")
        return 2
    if args.tmp_dir is not None and not args.tmp_dir.is_dir():
        say("error", f"--tmp-dir: {args.tmp_dir} is not a folder")
        return 2
    try:
        options = options_from(args)
    except OptionError as exc:
        if exc.option == "ycc_planes" and args.ycc_planes is None and args.planes is not None:
            say("error", f"--planes: {defaults.ycc_split_problem(args.planes)}")  # the split was ours
        else:
            say("error", exc.renamed(FLAGS[exc.option]) if exc.option in FLAGS else str(exc))
        return 2
    out = args.output
    if out.exists() and not args.overwrite:
        raise InputError(f"{out}: output folder already exists (use --overwrite to replace it)")
    lit = lit_stack(args.input, args.lp)
    lp_path, light_file, matched, below = lit.lp_path, lit.light_file, lit.matched, lit.below
    check_outside_inputs(out, [args.input, lp_path, *matched.paths], replacing=args.overwrite)
    if matched.note:
        say("note", matched.note)
    try:
        options, lights, note = light_model(args, options, light_file, matched, lp_path)
    except OptionError as exc:
        say("error", exc.renamed(FLAGS[exc.option]) if exc.option in FLAGS else str(exc))
        return 2
    if note:
        say("note", note)
    for warning in [*([below] if below else []), *options.warnings]:
        say("warning", warning)
    with encode_executor(choice) as executor, progress_bar(f"encoding {args.method}") as report:
        written = encode_folder_to(out, matched.paths, lights, options, overwrite=args.overwrite,
                                   progress=report, executor=executor, tmp_dir=args.tmp_dir,
                                   tile_size=args.tile_size if args.tiles else None)
    info = read_info(written)
    held = (info.extra.get("holdout") or {}).get("indices", [])
    extra = f", {len(held)} held out" if held else ""
    sigma = f", sigma {info.sigma:g}" if info.sigma else ""
    tiles = f", DeepZoom tiles of {args.tile_size}" if args.tiles else ""
    print(
        f"{written}: {info.type}/{info.colorspace}, {info.nplanes} planes, {info.width}x{info.height}, "
        f"{len(info.lights)} lights{extra}{sigma}{tiles}"
    )
    print(f"  {rate_summary(written, info)}")
    near = info.extra.get("light_model")
    if near:
        print(f"  near lights: every pixel corrected for its own light directions and the 1/d² falloff "
              f"({len(near['positions_mm'])} LED positions, {near['pixel_size_mm']:g} mm per pixel); "
              "the bundle holds the directions from the image centre")
    if info.extra.get("normals"):
        name = "normals.dzi" if args.tiles else info.extra["normals"]["file"]
        print(f"  normals: {name} ({info.extra['normals']['method']} photometric stereo)")
    return 0


def rate_summary(folder: Path, info) -> str:
    """One line on the plane images: their qualities, how they were chosen, size and prediction."""
    rate = info.extra.get("rate") or {}
    qualities = rate.get("plane_quality") or [info.quality]
    kb = sum(p.stat().st_size for p in Path(folder).rglob("*") if p.is_file()) / 1024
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
    codec = {"jpg": "JPEG", "webp": "WebP", "avif": "AVIF"}.get(info.format, info.format)
    return f"{codec} qualities {','.join(map(str, qualities))} ({how}); {kb:.0f} KB{guess}"
