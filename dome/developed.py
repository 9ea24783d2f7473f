"""The ``developed/`` folder of a session: which files are develop's own, and how it is replaced.

:func:`dome.develop.develop_session` writes ``led-NNN.png`` (or ``.tiff``) and
``previews/led-NNN.jpg`` (:func:`is_own`). Other files may live there too — ``lights.lp``,
``calib.json`` and ``calib-contact.png`` when the calibration is run on the folder, an
operator's notes — and a new development must not lose them. So :func:`replacing` builds the new
folder aside under a hidden name (``.developed.<pid>-<hex>.tmp``), hard-links every file that
is not develop's own into it from the current folder (a copy where a link is refused), and
swaps the two folders in one ``renameat2(RENAME_EXCHANGE)`` on Linux (two renames elsewhere).
A crash before the swap leaves the old folder whole (the hidden one is removed by the next run
once its process is gone); after it, the new one is complete.

Examples
--------
>>> import tempfile
>>> session = Path(tempfile.mkdtemp())
>>> (session / "developed").mkdir()
>>> _ = (session / "developed" / "led-001.png").write_bytes(b"old frame")
>>> _ = (session / "developed" / "lights.lp").write_text("1\\nled-001.png 0 0 1\\n")
>>> with replacing(session / "developed") as work:
...     _ = (work / "led-001.png").write_bytes(b"new frame")
>>> sorted(p.name for p in (session / "developed").iterdir())
['led-001.png', 'lights.lp']
>>> (session / "developed" / "led-001.png").read_bytes(), [p.name for p in session.iterdir()]
(b'new frame', ['developed'])
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import re
import secrets
import shutil
from collections.abc import Iterator
from pathlib import Path

from dome.errors import DevelopError
from formats.durable import fsync_path, fsync_tree

__all__ = ["check_target", "is_own", "replacing"]

_OWN = (re.compile(r"led-\d+\.(png|tiff?)"), re.compile(r"previews/led-\d+\.jpg"))
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def is_own(relative: str) -> bool:
    """Return True for a path (relative to ``developed/``, ``/``-separated) that develop writes.

    Examples
    --------
    >>> is_own("led-017.png"), is_own("previews/led-017.jpg"), is_own("lights.lp")
    (True, True, False)
    """
    return any(pattern.fullmatch(relative) for pattern in _OWN)


def check_target(target) -> None:
    """Refuse a ``developed`` that is there but is not a plain folder (a file, a link).

    Raises
    ------
    DevelopError
        Naming the path; nothing is changed.
    """
    target = Path(target)
    if target.is_symlink():
        raise DevelopError(f"{target} is a symbolic link: develop builds the folder beside it "
                           f"and swaps it in, which would replace the link; make it a folder")
    if target.exists() and not target.is_dir():
        raise DevelopError(f"{target} is a file, not a folder: move it away to develop here")


def _staging_name(target: Path, tag: str = "") -> Path:
    return target.with_name(f".{target.name}.{tag}{os.getpid()}-{secrets.token_hex(4)}.tmp")


def _remove_stale(target: Path) -> None:
    """Remove hidden folders of develop runs whose process has died (kill -9 mid-develop)."""
    pattern = re.compile(rf"\.{re.escape(target.name)}\.(old-)?(\d+)-[0-9a-f]{{8}}\.tmp")
    for path in target.parent.glob(f".{target.name}.*.tmp"):
        match = pattern.fullmatch(path.name)
        if not match or not path.is_dir() or path.is_symlink():
            continue
        try:
            os.kill(int(match.group(2)), 0)
        except ProcessLookupError:
            shutil.rmtree(path, ignore_errors=True)
        except (OSError, OverflowError):  # alive, or not ours to judge
            continue


def _carry(source: Path, target: Path) -> None:
    """Link every entry of ``source`` that develop does not own, and ``target`` lacks, into it."""
    for dirpath, dirnames, filenames in os.walk(source):
        here = Path(dirpath)
        rel = here.relative_to(source)
        for name in list(dirnames):
            path = here / name
            if path.is_symlink():  # a link to a folder: kept as a link, not walked
                dirnames.remove(name)
                filenames.append(name)
            else:
                (target / rel / name).mkdir(exist_ok=True)
        for name in filenames:
            key = (rel / name).as_posix()
            path, dest = here / name, target / rel / name
            if is_own(key) or dest.exists() or dest.is_symlink():
                continue
            if path.is_symlink():
                os.symlink(os.readlink(path), dest)
                continue
            try:
                os.link(path, dest)
            except OSError:
                shutil.copy2(path, dest)


def _exchange(a: Path, b: Path) -> bool:
    """Swap the names of two folders in one step; False where the system cannot."""
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                          ctypes.c_uint]
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.EPERM):
        return False
    raise OSError(code, os.strerror(code), str(a), None, str(b))


@contextlib.contextmanager
def replacing(target) -> Iterator[Path]:
    """Build a new ``target`` folder in the yielded hidden one; keep the files develop doesn't own.

    When the block ends without an error, the files of the current ``target`` that are not
    develop's own (:func:`is_own`) are linked into the new folder, everything is fsync'd, and
    the folders are swapped. When the block raises, the hidden folder is removed and ``target``
    is left as it was.

    Raises
    ------
    DevelopError
        ``target`` is a file or a symbolic link (:func:`check_target`), before the block runs.
    """
    target = Path(target)
    check_target(target)
    _remove_stale(target)
    work = _staging_name(target)
    work.mkdir()
    try:
        yield work
        if target.is_dir():
            _carry(target, work)
        fsync_tree(work)
        if not target.exists():
            os.rename(work, target)
        elif _exchange(work, target):
            _carry(work, target)  # a file another step wrote in the meantime
        else:
            old = _staging_name(target, "old-")
            os.rename(target, old)
            try:
                os.rename(work, target)
            except BaseException:
                os.rename(old, target)
                raise
            _carry(old, target)
            shutil.rmtree(old, ignore_errors=True)
        fsync_path(target.parent)
    finally:
        shutil.rmtree(work, ignore_errors=True)
