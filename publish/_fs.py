"""The site lock of atomic publication (durable writes: :mod:`formats.durable`)."""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path

from publish.errors import SiteError


@contextlib.contextmanager
def locked(path: Path) -> Iterator[None]:
    """Hold an exclusive ``flock`` on ``path`` (created if needed) while the block runs.

    The kernel drops the lock when the holder dies, even by ``kill -9``. A link in the lock's
    place is not followed (``O_NOFOLLOW``): publish never creates or opens a file outside the site.
    """
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0), 0o644)
    except OSError as exc:
        raise SiteError(f"{path}: cannot create the lock file: {exc}") from exc
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)
