"""``rtiflow --help``, ``--version`` and argument errors load no heavy library.

A deterministic check, not a timing one: each case runs in a fresh interpreter and lists what
it imported. Building the parser imports every command module, so every command module must
be light at its top level (numpy, Prefect, OpenCV, rawpy and SciPy are imported in ``run()``).
The values the parser shows instead of importing the libraries (:mod:`flows.commands.defaults`)
are checked against their sources here.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

from flows.cli import COMMAND_MODULES

HEAVY = ("numpy", "prefect", "cv2", "rawpy", "scipy")


def imported_after(code: str) -> tuple[list[str], str]:
    """Run ``code`` in a fresh interpreter; return the heavy modules it loaded, and its stderr."""
    body = textwrap.indent(textwrap.dedent(code).strip(), "    ")
    probe = (f"import json, sys\ntry:\n{body}\nexcept SystemExit:\n    pass\n"
             f"print(json.dumps(sorted(n for n in {HEAVY!r} if n in sys.modules)), file=sys.__stdout__)\n")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1]), done.stderr


@pytest.mark.parametrize(
    "argv",
    [["--help"], ["--version"], ["encode"], ["encode", "--help"], ["demo", "--leds"], ["evaluate", "--help"]],
    ids=lambda argv: " ".join(argv),
)
def test_help_version_and_argument_errors_import_no_library(argv):
    code = f"""
        import contextlib, io
        from flows.cli import main
        with contextlib.redirect_stdout(io.StringIO()):
            main({argv!r})
    """
    heavy, _ = imported_after(code)
    assert heavy == [], f"rtiflow {' '.join(argv)} imported {heavy}"


@pytest.mark.parametrize("argv", [["demo"], ["demo", "--size", "10x10"]], ids=" ".join)
def test_the_demo_checks_its_options_without_the_image_libraries(argv):
    """What ``rtiflow demo`` does before Prefect's server starts (its option checks: pydantic,
    numpy) loads neither OpenCV, SciPy, rawpy nor Prefect: every second there delays the
    server's start."""
    code = f"""
        from flows.cli import build_parser
        from flows.commands import demo
        from flows.errors import OptionError
        try:
            demo._inputs(build_parser().parse_args({argv!r}))
        except OptionError as exc:
            print(exc, file=sys.stderr)
    """
    heavy, stderr = imported_after(code)
    assert [name for name in heavy if name != "numpy"] == []
    assert ("--size" in stderr) == ("10x10" in argv)


@pytest.mark.parametrize("name", COMMAND_MODULES)
def test_each_command_module_is_light_at_import(name):
    """Names the command module that makes ``--help`` heavy."""
    code = f"""
        import argparse, importlib
        parser = argparse.ArgumentParser(prog="rtiflow")
        importlib.import_module("flows.commands.{name}").register(parser.add_subparsers())
    """
    heavy, _ = imported_after(code)
    assert heavy == [], f"flows/commands/{name}.py imports {heavy} at its top level"


def test_version_prints_the_installed_version():
    done = subprocess.run([sys.executable, "-m", "flows", "--version"], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0
    assert done.stdout.startswith("rtiflow ") and done.stdout.split()[1][0].isdigit(), done.stdout


def test_parser_values_match_the_libraries():
    """:mod:`flows.commands.defaults` repeats the libraries' values; here they must agree."""
    from encode.options import COLORPROFILES, DEFAULT_PLANES, METHODS, SPACES, EncodeOptions, format_sample_budget
    from calib.cues import TONES
    from encode.render import RBF_KERNELS
    from flows.commands import defaults
    from formats.bundle import CODECS
    from publish.metadata import MAX_TITLE_CHARS
    from publish.site import MAX_KEEP

    assert defaults.METHODS == METHODS and defaults.METHOD == EncodeOptions.method
    assert defaults.DEFAULT_PLANES == DEFAULT_PLANES
    assert defaults.SPACES == SPACES and defaults.SPACE == EncodeOptions.space
    assert defaults.COLORPROFILES == COLORPROFILES and defaults.COLORPROFILE == EncodeOptions.colorprofile
    assert defaults.RESOLUTION == EncodeOptions.resolution
    assert defaults.SAMPLE_BUDGET == format_sample_budget(EncodeOptions.sample_budget)
    assert defaults.ENCODE_WORKERS == EncodeOptions.workers
    assert defaults.RBF_KERNELS == RBF_KERNELS
    assert defaults.MAX_TITLE_CHARS == MAX_TITLE_CHARS and defaults.MAX_KEEP == MAX_KEEP
    assert defaults.CODECS == tuple(CODECS) and defaults.CODEC == EncodeOptions.codec
    assert defaults.TONES == TONES and defaults.TONE == "linear"


def test_options_that_several_commands_have_share_one_default():
    """``--method``, ``--planes``, ``--quality``, ``--size``: one default in every command."""
    from flows.cli import build_parser

    parser = build_parser()
    commands = parser._subparsers._group_actions[0].choices
    seen: dict[str, dict[str, object]] = {}
    for name, sub in commands.items():
        for action in sub._actions:
            for flag in ("--method", "--planes", "--quality", "--size"):
                if flag in action.option_strings:
                    seen.setdefault(flag, {})[name] = action.default
    for flag, by_command in seen.items():
        assert len(set(map(str, by_command.values()))) == 1, f"{flag} defaults differ: {by_command}"


def test_metavars_are_uppercase():
    from flows.cli import build_parser

    parser = build_parser()
    commands = parser._subparsers._group_actions[0].choices
    lower = []
    for name, sub in commands.items():
        for action in sub._actions:
            if action.help == "==SUPPRESS==" or not (action.metavar or not action.option_strings):
                continue
            metavars = action.metavar if isinstance(action.metavar, tuple) else (action.metavar or action.dest,)
            lower += [f"{name} {m}" for m in metavars if m and m.split(".")[0] != m.split(".")[0].upper()
                      and m != "WxH" and not m.startswith("tcp://")]
    assert not lower, lower
