"""Input folders of the command line: a folder of images plus one ``.lp`` light file."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from flows.errors import InputFolderError

__all__ = ["find_lp", "LitStack", "lit_stack"]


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


@dataclass(frozen=True)
class LitStack:
    """An image folder matched to the lights of its ``.lp`` (:func:`lit_stack`).

    Attributes
    ----------
    lp_path : Path
    light_file : formats.lp.LightFile
        The vectors as written (directions, or LED positions).
    matched : encode.images.MatchedImages
        The images in ``.lp`` order, their unit light directions and a note on the matching.
    below : str or None
        The warning for lights below the horizon, if any.
    """

    lp_path: Path
    light_file: object
    matched: object
    below: str | None


def lit_stack(folder, lp=None) -> LitStack:
    """Match the images of ``folder`` to the lights of its one ``.lp`` file (or of ``lp``).

    Every problem is one error naming the file: no folder, no or several ``.lp`` files, a
    malformed ``.lp`` (:class:`formats.errors.LpFormatError`), names that match no image.
    """
    from encode.images import match_images
    from formats.lp import horizon_warning, read_lp

    folder = Path(folder)
    lp_path = Path(lp) if lp is not None else find_lp(folder)
    if not folder.is_dir():
        raise InputFolderError(f"{folder}: input folder not found")
    if not lp_path.is_file():
        raise InputFolderError(f"{lp_path}: light file not found")
    light_file = read_lp(lp_path)
    below = horizon_warning(light_file, source=str(lp_path))
    matched = match_images(folder, light_file.names, light_file.vectors, source=lp_path.name)
    return LitStack(lp_path, light_file, matched, below)
