"""The ``rtiflow`` command line.

Each subcommand lives in its own module under :mod:`flows.commands` and exposes
``register(subparsers)``, which adds an ``argparse`` parser whose ``func`` default is called with
the parsed arguments and returns the exit code. This module only dispatches and turns the
packages' errors into one line on stderr with exit code 2.

Examples
--------
>>> from flows.cli import build_parser
>>> build_parser().prog
'rtiflow'
"""

from __future__ import annotations

import argparse
import importlib
import sys

from calib.errors import CalibrationError
from dome.errors import DomeError
from encode.errors import EncodeError
from publish.errors import PublishError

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

#: Errors that mean "bad input or a device problem": reported as one line, exit code 2.
USER_ERRORS = (DomeError, CalibrationError, EncodeError, PublishError)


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


def main(argv: list[str] | None = None) -> int:
    """Run ``rtiflow`` with ``argv`` (default: ``sys.argv[1:]``) and return the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 1
    try:
        return int(args.func(args) or 0)
    except USER_ERRORS as exc:
        print(f"rtiflow {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"rtiflow {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
