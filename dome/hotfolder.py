"""Watching a hot folder: the folder where tethering software or a card reader drops frames.

:class:`HotFolder` reports each new camera file once it has stopped changing (size and mtime
the same for ``settle_s``), so a file still being copied is never taken. A file that changes
after it was reported (a copy that stalled, then finished) is reported again. Files there
before :meth:`HotFolder.snapshot` are ignored. Subfolders are watched too (``DCIM/100CANON``).

Examples
--------
>>> import tempfile, pathlib
>>> with tempfile.TemporaryDirectory() as tmp:
...     _ = pathlib.Path(tmp, "old.jpg").write_bytes(b"x")
...     hot = HotFolder(tmp, settle_s=0.0)
...     _ = hot.snapshot()
...     _ = pathlib.Path(tmp, "IMG_0001.DNG").write_bytes(b"data")
...     [p.name for p in hot.wait(timeout=1.0)], hot.wait(timeout=0.05)
(['IMG_0001.DNG'], [])
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable
from pathlib import Path

from dome.frames import FRAME_SUFFIXES

__all__ = ["HotFolder"]


class HotFolder:
    """New, complete camera files in a folder.

    Parameters
    ----------
    folder : path
        The hot folder (must exist).
    suffixes : iterable of str
        File types to watch (lower case, with the dot); default every RAW and image type.
    settle_s : float
        How long a file's size and mtime must stay the same before it is reported.
    poll_s : float
        Polling period.
    """

    def __init__(self, folder, *, suffixes: Iterable[str] = FRAME_SUFFIXES, settle_s: float = 0.15,
                 poll_s: float = 0.03) -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise FileNotFoundError(f"hot folder {self.folder} does not exist")
        if settle_s < 0 or poll_s <= 0:
            raise ValueError(f"settle_s must be >= 0 and poll_s > 0, got {settle_s}, {poll_s}")
        self.suffixes = frozenset(s.lower() for s in suffixes)
        self.settle_s, self.poll_s = float(settle_s), float(poll_s)
        self._seen: dict[Path, tuple[int, int]] = {}
        self._candidates: dict[Path, tuple[tuple[int, int], float]] = {}

    def _scan(self) -> dict[Path, tuple[int, int]]:
        found = {}
        for root, dirs, files in os.walk(self.folder):
            dirs[:] = [d for d in dirs if not d.startswith(".")]
            for name in files:
                if name.startswith((".", "~")) or Path(name).suffix.lower() not in self.suffixes:
                    continue
                path = Path(root, name)
                try:
                    st = path.stat()
                except FileNotFoundError:
                    continue
                if st.st_size > 0:
                    found[path] = (st.st_size, st.st_mtime_ns)
        return found

    def snapshot(self) -> int:
        """Mark every file now in the folder as already seen; return how many there are."""
        self._seen = self._scan()
        self._candidates.clear()
        return len(self._seen)

    def poll(self) -> list[Path]:
        """Return the files that became new and complete since the last call (oldest first)."""
        now = time.monotonic()
        ready = []
        for path, key in self._scan().items():
            if self._seen.get(path) == key:
                continue
            previous = self._candidates.get(path)
            if previous is None or previous[0] != key:
                self._candidates[path] = (key, now)
                if self.settle_s > 0:
                    continue
            elif now - previous[1] < self.settle_s:
                continue
            self._seen[path] = key
            self._candidates.pop(path, None)
            ready.append((key[1], path.name, path))
        return [p for _, _, p in sorted(ready)]

    def pending(self) -> int:
        """Return how many new files are there but still changing (not reported yet)."""
        return len(self._candidates)

    def wait(self, *, timeout: float, tick: Callable[[], None] | None = None,
             tick_every: float = 1.0) -> list[Path]:
        """Wait up to ``timeout`` s for new complete files; call ``tick()`` every ``tick_every`` s.

        ``tick`` keeps the dome's watchdog fed while the camera is busy.
        """
        deadline = time.monotonic() + timeout
        next_tick = time.monotonic() + tick_every
        while True:
            files = self.poll()
            now = time.monotonic()
            if files or now >= deadline:
                return files
            if tick is not None and now >= next_tick:
                tick()
                next_tick = time.monotonic() + tick_every
            time.sleep(min(self.poll_s, max(0.0, deadline - now)))
