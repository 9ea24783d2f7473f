"""Input folders of the command line: a folder of images plus one ``.lp`` light file."""

from __future__ import annotations

from pathlib import Path

from flows.errors import InputFolderError

__all__ = ["find_lp"]


def find_lp(folder: Path) -> Path:
    """Return the one ``.lp`` file of ``folder``.

    Raises
    ------
    InputFolderError
        ``folder`` is not a folder, or holds no ``.lp`` file, or several (the message names the
        folder and says to pass ``--lp``).

    Examples
    --------
    >>> import tempfile
    >>> folder = Path(tempfile.mkdtemp())
    >>> _ = (folder / "dirs.lp").write_text("1\\na.jpg 0 0 1\\n")
    >>> find_lp(folder).name
    'dirs.lp'
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputFolderError(f"{folder}: input folder not found")
    found = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".lp" and p.is_file())
    if not found:
        raise InputFolderError(f"{folder}: no .lp light file in the input folder")
    if len(found) > 1:
        names = ", ".join(p.name for p in found)
        raise InputFolderError(f"{folder}: {len(found)} .lp files ({names}); pass --lp to choose one")
    return found[0]
