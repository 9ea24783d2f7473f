"""Outputs that would destroy inputs: the one rule every command checks before it writes.

No command may replace or delete a folder that holds one of its own inputs, or that lies inside
one (``rtiflow encode IN -o IN --overwrite``, ``-o`` set to IN's parent, a site inside the
bundle it publishes), and no command may write an output file over one of its inputs. The paths
are compared after resolving symbolic links, so a link to the input is the input.

:func:`check_outside_inputs` is called by the commands before any work and again by the library
functions that replace folders (the encoder's bundle writer, the developer), so a caller that
skips the first check still cannot lose data.

Examples
--------
>>> import tempfile
>>> root = Path(tempfile.mkdtemp())
>>> (root / "shots").mkdir()
>>> check_outside_inputs(root / "bundle", [root / "shots"], replacing=True)
>>> check_outside_inputs(root, [root / "shots"], replacing=True)  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
formats.errors.OverlapError: ...: the output folder holds the input .../shots: choose an output outside it
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from formats.errors import OverlapError

__all__ = ["OverlapError", "check_outside_inputs", "same_path"]


def _real(path) -> Path:
    return Path(os.path.realpath(os.fspath(path)))


def same_path(a, b) -> bool:
    """Whether ``a`` and ``b`` name the same place once symbolic links are resolved.

    >>> same_path("/tmp/x/..", "/tmp")
    True
    """
    return _real(a) == _real(b)


def check_outside_inputs(target, inputs: Iterable, *, replacing: bool = False, what: str = "output folder") -> None:
    """Refuse ``target`` when writing it could destroy one of ``inputs``.

    Parameters
    ----------
    target : path-like
        The folder (or file) the command writes or replaces.
    inputs : iterable of path-like
        The files and folders the command reads.
    replacing : bool
        Whether an existing ``target`` is replaced (``--overwrite``, or a step that rebuilds its
        folder). A folder that lies inside an input folder may be created there, but not replaced.
    what : str
        How the message names ``target`` ("output folder", "output file", "site").

    Raises
    ------
    OverlapError
        ``target`` is an input, holds an input, or (when ``replacing``) lies inside an input
        folder. The message names both paths.
    """
    out = _real(target)
    for given in inputs:
        source = _real(given)
        if out == source:
            raise OverlapError(f"{target}: the {what} is the input {given}: choose another")
        if source.is_relative_to(out):
            raise OverlapError(f"{target}: the {what} holds the input {given}: choose an output outside it")
        if replacing and out.is_relative_to(source) and os.path.lexists(out):
            raise OverlapError(f"{target}: the {what} lies inside the input {given}, "
                               "so it is not replaced: choose an output outside it")
