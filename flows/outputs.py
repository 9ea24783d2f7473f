"""Output folders of the command line, checked before the work that fills them.

A command checks its output folder first (:func:`check_output_folder`), so a file in the way is
one error line before any work, and makes it only when it writes (:func:`output_folder`), so a
failed run leaves nothing behind.

Examples
--------
>>> import tempfile
>>> root = Path(tempfile.mkdtemp())
>>> check_output_folder(root / "report" / "day-1").exists()
False
>>> output_folder(root / "report" / "day-1").is_dir()
True
>>> (root / "afile").write_text("")
0
>>> check_output_folder(root / "afile" / "q")  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
NotADirectoryError: [Errno 20] is a file, so the folder .../afile/q cannot be made: '.../afile'
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

__all__ = ["check_output_folder", "output_folder"]


def check_output_folder(folder: os.PathLike | str) -> Path:
    """Return ``folder`` if it is a folder or can be made one; make nothing.

    Raises
    ------
    NotADirectoryError
        A file has the name of ``folder`` or of a folder above it; ``filename`` is that file.
    """
    folder = Path(folder)
    for place in (folder, *folder.parents):
        if place.is_dir():
            break
        if place.exists() or place.is_symlink():
            problem = ("is a file, not a folder" if place == folder
                       else f"is a file, so the folder {folder} cannot be made")
            raise NotADirectoryError(errno.ENOTDIR, problem, str(place))
    return folder


def output_folder(folder: os.PathLike | str) -> Path:
    """Make ``folder`` (and the folders above it) for a command's outputs; return it.

    Raises
    ------
    NotADirectoryError
        A file is in the way (see :func:`check_output_folder`).
    OSError
        The folder cannot be made (permissions, a full disk).
    """
    folder = check_output_folder(folder)
    folder.mkdir(parents=True, exist_ok=True)
    return folder
