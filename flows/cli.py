"""The ``rtiflow`` command line.

Each subcommand lives in its own module under :mod:`flows.commands` and exposes
``register(subparsers)``, which adds an ``argparse`` parser whose ``func`` default is called with
the parsed arguments and returns the exit code. This module only dispatches and turns every
expected failure — the packages' base errors, :class:`flows.errors.FlowsError` and
:class:`OSError` — into one line on stderr with exit code 2 (:func:`error_line`).

Nothing here, nor at the top of a command module, imports Prefect or a library package: the
parser is built from :mod:`flows.commands.defaults`, so ``rtiflow --help``, ``--version`` and an
argument error answer at once (``tests/flows/test_cli_light.py``). A command imports what it
needs in its ``run()``; the ones that need Prefect (``demo``, ``batch``, ``recalibrate``) prepare
it there (:func:`flows.launch.begin_prefect`) before they look up a flow.

Examples
--------
>>> build_parser().prog
'rtiflow'
>>> FlowsError in expected_errors(), OSError in expected_errors()  # and the loaded packages' errors
(True, True)
>>> error_line(OptionError("--holdout", "must be an integer >= 2, got 1"))
'--holdout: must be an integer >= 2, got 1'
>>> error_line(NotADirectoryError(20, "Not a directory", "afile/x.png"))
'afile/x.png: Not a directory'
"""

from __future__ import annotations

import argparse
import importlib
import sys

from flows.errors import FlowsError, OptionError  # noqa: F401 - FlowsError: always expected

__all__ = ["COMMAND_MODULES", "EXPECTED_ERRORS", "build_parser", "error_line", "expected_errors", "main"]

#: Subcommand modules, in the order ``rtiflow --help`` lists them. A module that is not there yet
#: is skipped, so each part of the product can land on its own.
COMMAND_MODULES = (
    "demo",
    "capture",
    "dome",
    "develop",
    "calibrate",
    "encode",
    "normals",
    "relight",
    "evaluate",
    "publish",
    "serve",
    "batch",
    "recalibrate",
)

#: Errors that mean "bad input, a device problem or a file that cannot be written", as
#: ``(module, class)``: reported as one line, exit code 2 (with :class:`OSError`).
EXPECTED_ERRORS = (
    ("dome.errors", "DomeError"),
    ("calib.errors", "CalibrationError"),
    ("encode.errors", "EncodeError"),
    ("publish.errors", "PublishError"),
    ("formats.errors", "FormatError"),
    ("flows.errors", "FlowsError"),
)


def expected_errors() -> tuple[type[BaseException], ...]:
    """The classes of :data:`EXPECTED_ERRORS` whose packages are loaded, and :class:`OSError`.

    A package that was never imported cannot have raised, so looking its errors up here keeps
    the dispatcher from loading every library.
    """
    found = [getattr(sys.modules[module], name) for module, name in EXPECTED_ERRORS if module in sys.modules]
    return (*found, OSError)


class _VersionAction(argparse.Action):
    """``--version``: print the installed version and exit (looked up only when asked)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"rtiflow {version()}")
        parser.exit()


def version() -> str:
    """The version of the installed ``rtiflow`` distribution ("unknown" when not installed)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as installed

    try:
        return installed("rtiflow")
    except PackageNotFoundError:
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    """Return the top-level parser with every available subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="rtiflow",
        description="From the light dome to the web: capture, calibrate, encode and publish RTI.",
    )
    parser.add_argument("--version", action=_VersionAction, help="print the version and exit")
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
    except Exception as exc:
        if not isinstance(exc, expected_errors()):
            raise
        print(f"rtiflow {args.command}: error: {error_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"rtiflow {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
