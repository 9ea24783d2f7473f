"""Input folders of the command line: a folder of images plus one ``.lp`` light file."""

from __future__ import annotations

from pathlib import Path

from encode.errors import InputError


def find_lp(folder: Path) -> Path:
    """Return the one ``.lp`` file of ``folder``; raise InputError naming the folder otherwise.

    Examples
    --------
    >>> import tempfile
    >>> folder = Path(tempfile.mkdtemp())
    >>> _ = (folder / "dirs.lp").write_text("1\\na.jpg 0 0 1\\n")
    >>> find_lp(folder).name
    'dirs.lp'
    """
    if not folder.is_dir():
        raise InputError(f"{folder}: input folder not found")
    found = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".lp" and p.is_file())
    if not found:
        raise InputError(f"{folder}: no .lp light file in the input folder")
    if len(found) > 1:
        names = ", ".join(p.name for p in found)
        raise InputError(f"{folder}: {len(found)} .lp files ({names}); pass --lp to choose one")
    return found[0]
