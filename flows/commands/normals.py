"""``rtiflow normals``: a folder of images plus an ``.lp`` light file to normal, albedo, mean and median maps.

``INPUT_DIR`` holds the images and one ``.lp`` file (or name it with ``--lp``), matched as
``rtiflow encode`` matches them. ``OUT_DIR`` gets ``normals.png`` (16-bit RGB, ``(n + 1)/2`` in
the ``.lp`` frame: x right, y up, z toward the camera), ``albedo.png``, ``mean.png`` and
``median.png`` (:mod:`encode.normals`); other files there are left alone. Files of those names
are replaced only with ``--overwrite``. ``--mask`` names an image of the stack's size whose
non-zero pixels are the ones fitted.

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser(prog="rtiflow")
>>> _ = register(parser.add_subparsers(dest="command"))
>>> args = parser.parse_args(["normals", "in", "-o", "out", "--fit", "lsq"])
>>> args.fit, args.mask, str(args.output)
('lsq', None, 'out')
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from flows.commands import HelpFormatter, integer

#: The choices of ``--fit``: plain least squares, or the robust fit (trimming + reweighting).
METHODS = ("robust", "lsq")


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``normals`` parser."""
    parser = subparsers.add_parser(
        "normals",
        help="photometric stereo: normals, albedo, mean and median images of an image folder + .lp",
        description="Fit surface normals and albedo by photometric stereo to a folder of images lit from "
        "the directions of its .lp file; write normals.png (16-bit, (n+1)/2, x right, y up, z toward the "
        "camera), albedo.png, mean.png and median.png into OUT_DIR.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("input", type=Path, metavar="INPUT_DIR", help="folder of images plus one .lp file")
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="OUT_DIR",
                        help="folder for the four images (created if needed)")
    parser.add_argument("--lp", type=Path, metavar="FILE", help="the light file (default: the one .lp in INPUT_DIR)")
    parser.add_argument("--mask", type=Path, metavar="M",
                        help="an image of the stack's size: its non-zero pixels are fitted, the others get (0, 0, 1)")
    parser.add_argument("--fit", default="robust", choices=METHODS, metavar="FIT",
                        help="robust (trimmed, then reweighted least squares: shadows and highlights left "
                        "out) or lsq (plain least squares on every sample)")
    parser.add_argument("--workers", type=integer, default=2, metavar="N", help="threads for decoding and fitting")
    parser.add_argument("--overwrite", action="store_true", help="replace normals.png etc. in OUT_DIR if they exist")
    parser.set_defaults(func=run)
    return parser


def read_mask(path: Path):
    """The mask image at ``path`` as a bool array (H, W): True where any channel is non-zero."""
    from encode.errors import InputError
    from formats.images import read_image

    if not path.is_file():
        raise InputError(f"{path}: mask not found")
    image = read_image(path, channels="stored", error=InputError)
    return (image != 0) if image.ndim == 2 else (image != 0).any(axis=2)


def run(args) -> int:
    """Write the normal maps of ``args.input`` into ``args.output``; return the exit code."""
    from encode.errors import InputError
    from encode.normals import FILES, compute_normals, write_normal_maps
    from flows.inputs import lit_stack
    from flows.progress import progress_bar
    from formats.overlap import check_outside_inputs, same_path

    say = lambda kind, text: print(f"rtiflow normals: {kind}: {text}", file=sys.stderr)  # noqa: E731
    if args.workers < 1:
        say("error", f"--workers: at least 1, got {args.workers}")
        return 2
    out = args.output
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: not a folder")
    targets = [out / name for name in FILES]
    existing = [t.name for t in targets if t.exists()]
    if existing and not args.overwrite:
        raise InputError(f"{out / existing[0]}: already exists (use --overwrite to replace the normal maps)")
    lit = lit_stack(args.input, args.lp)
    lp_path, matched, below = lit.lp_path, lit.matched, lit.below
    inputs = [args.input, lp_path, *matched.paths, *([args.mask] if args.mask is not None else [])]
    if same_path(out, args.input):  # the maps would join the stack as images
        raise InputError(f"{out}: the output folder is the input folder: choose another")
    for target in targets:
        check_outside_inputs(target, inputs, what="output file")
    mask = read_mask(args.mask) if args.mask is not None else None
    if matched.note:
        say("note", matched.note)
    if below:
        say("warning", below)
    with progress_bar(f"normals ({args.fit})") as report:
        maps = compute_normals(matched.paths, matched.lights, method=args.fit, mask=mask,
                               workers=args.workers, progress=report)
    written = write_normal_maps(maps, out)
    height, width = maps.valid.shape
    fitted = maps.valid.mean() * 100
    print(f"{out}: {', '.join(p.name for p in written)}; {width}x{height}, {len(matched.paths)} lights, "
          f"fit {args.fit} ({maps.method}), {fitted:.1f}% of the pixels fitted")
    return 0
