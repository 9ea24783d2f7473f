"""Reading a bundle's files without ever following a symbolic link, each checked for its kind.

A bundle is published from regular files inside its folder, and only from the files the bundle
format names (``info.json``, ``plane_N.jpg``, ``plane_N.dzi`` with ``plane_N_files/L/C_R.jpg``,
``normals.*``, ``materials.bin``). :func:`open_file` opens one of them component by component
with ``O_NOFOLLOW`` (the bundle folder itself may be a link the operator typed; nothing below
it may be), so a symlink planted in a bundle — to ``/etc/passwd``, a private key, another
folder — is refused by name instead of being copied into a public site. It refuses FIFOs,
devices and folders too, without blocking on them. :func:`check_kind` tells a JPEG, a PNG, a
DeepZoom descriptor or a JSON file by its first bytes, so a file is what its name says.

Examples
--------
>>> import os, tempfile
>>> from pathlib import Path
>>> folder = Path(tempfile.mkdtemp())
>>> _ = (folder / "info.json").write_text("{}")
>>> os.symlink("/etc/hostname", folder / "plane_0.jpg")
>>> read_file(folder, "info.json", what="info.json")
b'{}'
>>> read_file(folder, "plane_0.jpg", what="plane image")  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
publish.errors.BundleCheckError: .../plane_0.jpg: is a symbolic link; a bundle is published from regular files only
"""

from __future__ import annotations

import contextlib
import errno
import io
import os
import stat
from collections.abc import Iterable
from pathlib import Path

from publish.errors import BundleCheckError

__all__ = ["open_file", "read_file", "copy_file", "check_kind", "shown", "unnamed_files", "MAGIC"]

#: The first bytes of each kind of file a bundle holds, by suffix.
MAGIC = {
    ".jpg": (b"\xff\xd8\xff",),
    ".jpeg": (b"\xff\xd8\xff",),
    ".png": (b"\x89PNG\r\n\x1a\n",),
}
#: Formats identified by bytes past the start: (offset, bytes) pairs that must all match.
MAGIC_AT = {
    ".webp": ((0, b"RIFF"), (8, b"WEBP")),
    ".avif": ((4, b"ftyp"), (8, b"avif")),
}
_KIND = {".jpg": "a JPEG", ".jpeg": "a JPEG", ".png": "a PNG", ".webp": "a WebP image", ".avif": "an AVIF image",
         ".dzi": "a DeepZoom descriptor (XML)", ".json": "a JSON document"}
_CHUNK = 1 << 20
_FLAGS = os.O_RDONLY | getattr(os, "O_CLOEXEC", 0)


def shown(name: str, limit: int = 80) -> str:
    """Return ``name`` fit for one line of a message: printable as is, else as its ``repr``, cut.

    Examples
    --------
    >>> shown("plane_0.jpg"), shown("a\\nb"), shown("x" * 100, 10)
    ('plane_0.jpg', "'a\\\\nb'", 'xxxxxxxxx…')
    """
    text = name if name.isprintable() else repr(name)
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _refuse(path: Path, what: str, dir_fd: int, name: str, exc: OSError) -> BundleCheckError:
    """The error for a component that could not be opened: missing, a link, or something else."""
    try:
        mode = os.lstat(name, dir_fd=dir_fd).st_mode
    except FileNotFoundError:
        return BundleCheckError(f"{path}: missing {what}")
    except OSError:
        mode = None
    if mode is not None and stat.S_ISLNK(mode):
        return BundleCheckError(f"{path}: is a symbolic link; a bundle is published from regular files only")
    if exc.errno == errno.ENOTDIR:
        return BundleCheckError(f"{path}: is not a folder")
    return BundleCheckError(f"{path}: cannot read the {what} ({exc.strerror or exc})")


def open_file(folder, rel: str, *, what: str) -> io.BufferedReader:
    """Open the regular file ``folder/rel`` for reading, following no link below ``folder``.

    Parameters
    ----------
    folder : str or Path
        The bundle folder (a link to it is followed: it is the operator's own argument).
    rel : str
        ``/``-separated path below it, e.g. ``"plane_0_files/2/1_0.jpg"``.
    what : str
        What the file is, for the messages (``"plane image"``).

    Returns
    -------
    binary file object (close it, or use it in a ``with`` block)

    Raises
    ------
    BundleCheckError
        ``"<path>: missing <what>"``, ``"…: is a symbolic link; …"`` (for the file or any folder
        between), ``"…: <what> is not a regular file"`` (a folder, FIFO, device, socket).
    """
    folder = Path(folder)
    path = folder.joinpath(*rel.split("/"))
    parts = rel.split("/")
    if not rel or any(p in ("", ".", "..") for p in parts):
        raise ValueError(f"rel must be a plain relative path, got {rel!r}")
    try:
        fd = os.open(folder, _FLAGS | os.O_DIRECTORY)
    except FileNotFoundError:
        raise BundleCheckError(f"{path}: missing {what}") from None
    except NotADirectoryError:
        raise BundleCheckError(f"{folder}: not a folder") from None
    except OSError as exc:
        raise BundleCheckError(f"{folder}: cannot open the bundle folder ({exc.strerror or exc})") from None
    try:
        for part in parts[:-1]:
            try:
                child = os.open(part, _FLAGS | os.O_DIRECTORY | os.O_NOFOLLOW, dir_fd=fd)
            except OSError as exc:
                raise _refuse(path, what, fd, part, exc) from None
            os.close(fd)
            fd = child
        try:
            # O_NONBLOCK: opening a FIFO must not wait for a writer (no effect on regular files).
            leaf = os.open(parts[-1], _FLAGS | os.O_NOFOLLOW | os.O_NONBLOCK, dir_fd=fd)
        except OSError as exc:
            raise _refuse(path, what, fd, parts[-1], exc) from None
    finally:
        os.close(fd)
    try:
        if not stat.S_ISREG(os.fstat(leaf).st_mode):
            raise BundleCheckError(f"{path}: {what} is not a regular file")
        return os.fdopen(leaf, "rb")
    except BaseException:
        os.close(leaf)
        raise


def read_file(folder, rel: str, *, what: str, limit: int | None = None) -> bytes:
    """Return the bytes of ``folder/rel`` (opened as :func:`open_file`), at most ``limit`` of them.

    Raises
    ------
    BundleCheckError
        As :func:`open_file`, or ``"<path>: <what> is larger than <limit> bytes"``.
    """
    path = Path(folder).joinpath(*rel.split("/"))
    with open_file(folder, rel, what=what) as handle:
        try:
            data = handle.read() if limit is None else handle.read(limit + 1)
        except OSError as exc:
            raise BundleCheckError(f"{path}: cannot read the {what} ({exc.strerror or exc})") from None
    if limit is not None and len(data) > limit:
        raise BundleCheckError(f"{path}: {what} is larger than {limit} bytes")
    return data


def check_kind(path, head: bytes, *, what: str) -> None:
    """Raise unless ``head`` (the first bytes of ``path``) is the kind of file its suffix names.

    ``.jpg``/``.jpeg`` must start as a JPEG, ``.png`` as a PNG, ``.webp`` as a RIFF WebP file,
    ``.avif`` as an ISO media file of brand ``avif``, ``.dzi`` (XML) and ``.json`` with ``<`` or
    ``{`` after an optional byte-order mark and white space.

    Examples
    --------
    >>> check_kind("plane_0.jpg", b"\\xff\\xd8\\xff\\xe0", what="plane image")
    >>> check_kind("plane_0.jpg", b"\\x89PNG\\r\\n\\x1a\\n", what="plane image")
    Traceback (most recent call last):
    ...
    publish.errors.BundleCheckError: plane_0.jpg: plane image is not a JPEG (wrong first bytes)
    """
    suffix = Path(str(path)).suffix.lower()
    if suffix in MAGIC:
        ok = any(head.startswith(m) for m in MAGIC[suffix])
    elif suffix in MAGIC_AT:
        ok = all(head[at : at + len(m)] == m for at, m in MAGIC_AT[suffix])
    elif suffix in (".dzi", ".json"):
        body = head[3:] if head.startswith(b"\xef\xbb\xbf") else head
        ok = body.lstrip(b" \t\r\n")[:1] == (b"<" if suffix == ".dzi" else b"{")
    else:
        raise BundleCheckError(f"{path}: {what} has a suffix the bundle format does not name")
    if not ok:
        raise BundleCheckError(f"{path}: {what} is not {_KIND[suffix]} (wrong first bytes)")


def copy_file(folder, rel: str, target, *, what: str) -> None:
    """Copy the bundle file ``folder/rel`` (opened as :func:`open_file`, kind checked) to ``target``.

    ``target`` must not exist (it is created exclusively); its folder must.
    """
    path = Path(folder).joinpath(*rel.split("/"))
    with open_file(folder, rel, what=what) as source:
        head = source.read(64)
        check_kind(path, head, what=what)
        with open(target, "xb") as out:
            out.write(head)
            while block := source.read(_CHUNK):
                out.write(block)


def unnamed_files(folder, named: Iterable[str]) -> list[str]:
    """Return the entries below ``folder`` that are not in ``named`` (files, links, others), sorted.

    Folders are walked without following links; a link (to a file or a folder) is one entry.
    Folders themselves are not listed.

    Examples
    --------
    >>> import tempfile
    >>> folder = Path(tempfile.mkdtemp())
    >>> for name in ("info.json", "notes.txt"):
    ...     _ = (folder / name).write_text("x")
    >>> unnamed_files(folder, {"info.json"})
    ['notes.txt']
    """
    folder = Path(folder)
    named = set(named)
    out = []
    for dirpath, dirnames, filenames in os.walk(folder, followlinks=False):
        base = Path(dirpath).relative_to(folder)
        for name in list(dirnames):
            if os.path.islink(os.path.join(dirpath, name)):
                out.append((base / name).as_posix())
        for name in filenames:
            rel = (base / name).as_posix()
            if rel not in named:
                out.append(rel)
    with contextlib.suppress(ValueError):
        out.remove(".")
    return sorted(out)
