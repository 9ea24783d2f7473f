"""One module per ``rtiflow`` subcommand; each exposes ``register(subparsers)``.

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser(prog="x", formatter_class=HelpFormatter)
>>> _ = parser.add_argument("--quality", type=int, default=90, help="JPEG quality")
>>> _ = parser.add_argument("--name", help="a name (default: the folder's)")
>>> _ = parser.add_argument("--dry-run", action="store_true", help="only say what would happen")
>>> _ = parser.add_argument("--faults", default="", help="simulated faults")
>>> help_text = parser.format_help()
>>> "(default: 90)" in help_text, help_text.count("default")
(True, 2)
"""

import argparse
import re


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows an option's default where it says something: not for flags (False), options
    without a default (None, empty strings and lists), or help texts that already name their
    default. A default is shown as its value (a path as the path, not ``PosixPath('...')``)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text or action.default in (None, False, "", [], ()) or action.default is argparse.SUPPRESS:
            return text
        return f"{text} (default: {action.default})" if text else f"default: {action.default}"


def integer(text: str) -> int:
    """An integer option's value: at most 18 digits, else one short argparse error (not the whole text).

    Examples
    --------
    >>> integer("42"), integer("-1")
    (42, -1)
    >>> integer("9" * 5000)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: not an integer of at most 18 digits: '9999999999…' (5000 characters)
    """
    if not re.fullmatch(r"[+-]?[0-9]{1,18}", text.strip()):
        shown = repr(text) if len(text) <= 20 else f"{text[:10]!r}… ({len(text)} characters)"
        shown = shown.replace("'…", "…'") if len(text) > 20 else shown
        raise argparse.ArgumentTypeError(f"not an integer of at most 18 digits: {shown}")
    return int(text)
