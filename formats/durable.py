"""Durable, atomic writes of files and folders: a reader sees the old version or the new, never half.

The fsync policy, the same for every file rtiflow writes:

1. The bytes go to a hidden temporary name in the target's own folder (``.NAME.XXXXXXXX.tmp``),
   so the final rename never crosses a file system.
2. The temporary file is flushed and ``fsync``-ed *before* it is renamed, so after a crash the
   name points at complete data, never at an empty or half-written file.
3. ``os.replace`` (rename(2)) swaps it in: atomic on POSIX.
4. The folder holding the name is ``fsync``-ed *after* the rename, so the new name itself
   survives a power cut.
5. On any error, the temporary file is removed and the old file is left as it was.

A folder (a bundle, a developed stack) is built under a hidden temporary name beside its target,
every file and folder in it is fsync-ed, and it is renamed into place (:func:`staged_folder`).
:func:`write_new` never replaces anything: captured data is written through it.

Examples
--------
>>> import tempfile
>>> from pathlib import Path
>>> folder = Path(tempfile.mkdtemp())
>>> _ = write_bytes(folder / "a.txt", b"one")
>>> write_json(folder / "b.json", {"x": 1}).read_text()
'{\\n  "x": 1\\n}\\n'
>>> write_new(folder / "a.txt", b"two")  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
FileExistsError: ...a.txt already exists: it is never overwritten
>>> sorted(p.name for p in folder.iterdir())  # no temporary file left behind
['a.txt', 'b.json']
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import secrets
import shutil
from collections.abc import Iterable, Iterator
from pathlib import Path

__all__ = [
    "fsync_path",
    "fsync_tree",
    "temporary_name",
    "write_bytes",
    "write_text",
    "write_json",
    "write_files",
    "write_new",
    "staged_folder",
]


def fsync_path(path) -> None:
    """Flush a file or a folder to disk (a folder's fsync makes its entries durable).

    File systems that cannot fsync a folder (some network mounts) are tolerated.
    """
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    except OSError:
        if not os.path.isdir(path):
            raise
    finally:
        os.close(fd)


def fsync_tree(root) -> None:
    """Flush every file and folder below ``root``, and ``root`` itself."""
    for dirpath, _dirnames, filenames in os.walk(root):
        for name in filenames:
            fsync_path(os.path.join(dirpath, name))
        fsync_path(dirpath)


def temporary_name(path) -> Path:
    """Return a fresh hidden name beside ``path``: ``.NAME.XXXXXXXX.tmp``."""
    path = Path(path)
    return path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")


def _stage(path: Path, data: bytes) -> Path:
    """Write ``data`` to a new temporary file beside ``path``, fsync it, and return its name."""
    temp = temporary_name(path)
    try:
        with open(temp, "xb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
    except BaseException:
        temp.unlink(missing_ok=True)
        raise
    return temp


def write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically and durably (the policy above); return ``path``."""
    return write_files([(path, data)])[0]


def write_text(path, text: str) -> Path:
    """Write ``text`` as UTF-8 with ``\\n`` line ends, atomically and durably; return ``path``."""
    return write_bytes(path, text.encode("utf-8"))


def write_json(path, document, *, indent: int = 2) -> Path:
    """Write a JSON document (UTF-8, NaN refused, a final newline) atomically; return ``path``."""
    return write_text(path, json.dumps(document, indent=indent, allow_nan=False) + "\n")


def write_files(outputs: Iterable[tuple[os.PathLike | str, bytes]]) -> list[Path]:
    """Write several files so that none is replaced unless all were staged.

    Every file is first staged and fsync-ed under its temporary name; only then are they renamed
    into place, one after the other, and their folders fsync-ed. A failure while staging leaves
    every target as it was. Returns the target paths.
    """
    staged: list[tuple[Path, Path]] = []
    try:
        for path, data in outputs:
            path = Path(path)
            staged.append((_stage(path, data), path))
        for temp, path in staged:
            os.replace(temp, path)
    finally:
        for temp, _ in staged:
            temp.unlink(missing_ok=True)
    for folder in dict.fromkeys(path.parent for _, path in staged):
        fsync_path(folder)
    return [path for _, path in staged]


def write_new(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` durably, never replacing an existing file; return ``path``.

    The bytes are staged and fsync-ed, then hard-linked to the final name, which fails if the
    name exists; so a crash leaves either nothing or the whole file.

    Raises
    ------
    FileExistsError
        ``path`` already exists (it is left untouched).
    """
    path = Path(path)
    temp = _stage(path, data)
    try:
        os.link(temp, path)
    except FileExistsError:
        raise FileExistsError(f"{path} already exists: it is never overwritten") from None
    finally:
        temp.unlink(missing_ok=True)
    fsync_path(path.parent)
    return path


@contextlib.contextmanager
def staged_folder(target, *, overwrite: bool = False) -> Iterator[Path]:
    """Build a folder under a temporary name and swap it in as ``target`` when the block ends.

    The block writes into the yielded folder (hidden, beside ``target``). When it ends without
    an error, every file is fsync-ed and the folder renamed to ``target``; an existing ``target``
    is replaced only with ``overwrite`` (it is moved aside first and restored if the swap fails).
    When the block raises, the temporary folder is removed and ``target`` is left as it was.

    Raises
    ------
    FileExistsError
        ``target`` exists and ``overwrite`` is false (checked before and after the block).
    NotADirectoryError
        ``target`` is a file (or a link): a folder never replaces one.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> target = Path(tempfile.mkdtemp()) / "bundle"
    >>> with staged_folder(target) as work:
    ...     _ = (work / "info.json").write_text("{}")
    >>> [p.name for p in target.iterdir()]
    ['info.json']
    """
    target = Path(target)
    if target.exists() and not overwrite:
        raise FileExistsError(f"{target} already exists")
    if (target.exists() or target.is_symlink()) and not target.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, "is a file, not a folder: it is not replaced", str(target))
    temp = temporary_name(target)
    temp.mkdir()
    try:
        yield temp
        fsync_tree(temp)
        if target.exists() or target.is_symlink():
            if not overwrite:
                raise FileExistsError(f"{target} already exists")
            old = temporary_name(target)
            os.rename(target, old)
            try:
                os.rename(temp, target)
            except BaseException:
                os.rename(old, target)
                raise
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(temp, target)
        fsync_path(target.parent)
    finally:
        shutil.rmtree(temp, ignore_errors=True)
