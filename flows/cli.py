"""The ``rtiflow`` command line.

Each subcommand lives in its own module under :mod:`flows.commands` and exposes
``register(subparsers)``, which adds an ``argparse`` parser whose ``func`` default is called with
the parsed arguments and returns the exit code. This module only dispatches and turns every
expected failure — the packages' base errors, :class:`flows.errors.FlowsError` and
:class:`OSError` — into one line on stderr with exit code 2 (:func:`error_line`).

Nothing here, nor in the command modules, imports Prefect: the commands that need it (``demo``,
``batch``, ``recalibrate``) prepare it in their ``run()`` (:func:`flows.launch.begin_prefect`)
before they look up a flow; the others never start a Prefect API.

Examples
--------
>>> build_parser().prog
'rtiflow'
>>> error_line(OptionError("--holdout", "must be an integer >= 2, got 1"))
'--holdout: must be an integer >= 2, got 1'
>>> error_line(NotADirectoryError(20, "Not a directory", "afile/x.png"))
'afile/x.png: Not a directory'
"""

from __future__ import annotations

import argparse
import importlib
import sys

from calib.errors import CalibrationError
from dome.errors import DomeError
from encode.errors import EncodeError
from flows.errors import FlowsError, OptionError
from formats.errors import FormatError
from publish.errors import PublishError

__all__ = ["COMMAND_MODULES", "EXPECTED_ERRORS", "build_parser", "error_line", "main"]

#: Subcommand modules, in the order ``rtiflow --help`` lists them. A module that is not there yet
#: is skipped, so each part of the product can land on its own.
COMMAND_MODULES = (
    "demo",
    "capture",
    "dome",
    "develop",
    "calibrate",
    "encode",
    "relight",
    "evaluate",
    "publish",
    "serve",
    "batch",
    "recalibrate",
)

#: Errors that mean "bad input, a device problem or a file that cannot be written": reported as
#: one line, exit code 2.
EXPECTED_ERRORS = (DomeError, CalibrationError, EncodeError, PublishError, FormatError, FlowsError, OSError)


def build_parser() -> argparse.ArgumentParser:
    """Return the top-level parser with every available subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="rtiflow",
        description="From the light dome to the web: capture, calibrate, encode and publish RTI.",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(f"flows.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"flows.commands.{name}":
                raise
            continue
        module.register(subparsers)
    return parser


def error_line(exc: BaseException) -> str:
    """The one line that says what went wrong (without the ``rtiflow CMD: error:`` prefix).

    An :class:`~flows.errors.OptionError` names its option; an :class:`OSError` with a file
    name names the file and the system's reason; anything else is its message, its lines joined
    with ``"; "``.
    """
    if isinstance(exc, OptionError):
        text = f"{exc.option}: {exc.problem}"
    elif isinstance(exc, OSError) and exc.filename is not None:
        where = str(exc.filename) if exc.filename2 is None else f"{exc.filename} -> {exc.filename2}"
        text = f"{where}: {exc.strerror or exc}"
    else:
        text = str(exc) or type(exc).__name__
    return "; ".join(line.strip() for line in text.splitlines() if line.strip())


def main(argv: list[str] | None = None) -> int:
    """Run ``rtiflow`` with ``argv`` (default: ``sys.argv[1:]``) and return the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 1
    try:
        return int(args.func(args) or 0)
    except EXPECTED_ERRORS as exc:
        print(f"rtiflow {args.command}: error: {error_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"rtiflow {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
