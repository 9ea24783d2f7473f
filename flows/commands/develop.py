"""``rtiflow develop``: a session's RAW frames to linear 16-bit images in ``developed/``.

::

    rtiflow develop captures/20260101-101500 --workers 2
    rtiflow develop SESSION --flat captures/white-target --wb 2.0,1,1.4,1

One white balance for the whole stack (the first frame's camera white balance unless
``--wb``), dark-frame subtraction when the session has ``raw/dark.*``, an optional flat field
from a white-target session, sRGB previews in ``developed/previews/``; clipped samples per frame
are reported and recorded in session.json.

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser(prog="rtiflow")
>>> _ = register(parser.add_subparsers(dest="command"))
>>> parse_wb(parser.parse_args(["develop", "s", "--wb", "2,1,1.5,1"]).wb)
[2.0, 1.0, 1.5, 1.0]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from flows.commands import HelpFormatter
from flows.errors import OptionError


def parse_wb(text: str | None) -> list[float] | None:
    """Return four white-balance multipliers from ``R,G,B,G2`` (or ``R,G,B``).

    Raises
    ------
    OptionError
        Naming ``--wb``, when the text is not 3 or 4 finite numbers in (0, 64].

    Examples
    --------
    >>> parse_wb("nan,1,1")
    Traceback (most recent call last):
    ...
    flows.errors.OptionError: --wb: must be 3 or 4 finite numbers in (0, 64], got 'nan,1,1'
    """
    if text is None:
        return None
    from dome.develop import MAX_WB

    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise OptionError("--wb", f"must be numbers R,G,B[,G2], got {text[:40]!r}") from None
    if len(values) == 3:
        values.append(values[1])
    if len(values) != 4 or not all(math.isfinite(v) and 0 < v <= MAX_WB for v in values):
        raise OptionError("--wb", f"must be 3 or 4 finite numbers in (0, {MAX_WB:g}], got {text[:40]!r}")
    return values


#: Most frames developed at once.
MAX_WORKERS = 64


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``develop`` parser."""
    parser = subparsers.add_parser(
        "develop", help="develop a session's RAW frames (linear, stack-consistent)",
        description="Develop raw/led-NNN.* into developed/led-NNN.png: linear 16-bit, one white "
        "balance for the stack, dark frame subtracted, optional flat field.",
        formatter_class=HelpFormatter)
    parser.add_argument("session", type=Path, metavar="SESSION_DIR", help="session folder with raw/")
    parser.add_argument("--workers", type=int, default=2, metavar="N", help="frames developed at once")
    parser.add_argument("--wb", metavar="R,G,B[,G2]", help="white balance (default: first frame's)")
    parser.add_argument("--flat", type=Path, metavar="WHITE_SESSION", help="white-target session")
    parser.add_argument("--no-dark", action="store_true", help="do not subtract raw/dark.*")
    parser.add_argument("--format", choices=("png", "tiff"), default="png", metavar="FORMAT",
                        help="file format of the developed frames: png or tiff (both 16-bit linear)")
    parser.add_argument("--color", choices=("raw", "srgb"), default="raw", metavar="COLOR",
                        help="raw (linear camera colours) or srgb (linear sRGB primaries)")
    parser.add_argument("--no-previews", action="store_true", help="skip developed/previews/")
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Run ``rtiflow develop``."""
    from dome.develop import develop_session
    from flows.progress import progress_bar

    if not 1 <= args.workers <= MAX_WORKERS:
        raise OptionError("--workers", f"must be in 1..{MAX_WORKERS}, got {args.workers}")
    wb = parse_wb(args.wb)
    for option, path in (("SESSION_DIR", args.session), ("--flat", args.flat)):
        if path is not None and path.exists() and not path.is_dir():
            raise OptionError(option, f"{path} is not a folder")
    with progress_bar(f"develop {args.session.name}") as report:
        result = develop_session(args.session, workers=args.workers, wb=wb,
                                 flat=args.flat, dark=not args.no_dark, output_color=args.color,
                                 fmt=args.format, previews=not args.no_previews, progress=report)
    clipped = {led: n for led, n in result.clipped.items() if n}
    print(args.session / "developed")
    note = (f"clipped samples in {len(clipped)} frames: "
            + ", ".join(f"LED {k}: {v}" for k, v in sorted(clipped.items())[:12])) if clipped else "no clipped samples"
    print(f"developed {len(result.files)} frames; dark frame {'subtracted' if result.dark else 'none'}; "
          f"{note}", file=sys.stderr)
    return 0
