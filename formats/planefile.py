"""A bundle's coefficient planes on disk: an (H, W, C) uint8 array read and written by rows.

The encoder projects the pixel stack band by band; at 8192² a bundle of 18 planes is 1.2 GB of
plane bytes, more than the rest of the encoder's memory together. :class:`PlaneFile` keeps them
in a temporary file instead, written with ``pwrite`` as each band is projected and read back
with ``pread`` by the plane writers, strip by strip or tile by tile: the pages live in the OS
page cache and never count toward the process's resident memory (a memory map would).

It takes the part of an ndarray that the bundle's readers use: ``shape``, ``dtype``, ``ndim``,
basic slicing (``planes[r0:r1, c0:c1, k0:k1]``, which reads rows ``r0:r1`` only) and
``np.asarray(planes)`` for the whole array. A :class:`formats.bundle.Bundle` may hold one in
place of an ndarray.

Examples
--------
>>> import tempfile
>>> with PlaneFile(tempfile.mkdtemp(), height=4, width=3, channels=6) as planes:
...     planes.write_rows(0, np.arange(4 * 3 * 6, dtype=np.uint8).reshape(4, 3, 6))
...     part = planes[1:3, 1:, 4:]
...     whole = np.asarray(planes)
>>> part.shape, part[0, 0].tolist(), whole.shape, int(whole[3, 2, 5])
((2, 2, 2), [28, 29], (4, 3, 6), 71)
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["PlaneFile"]


class PlaneFile:
    """A disk-backed (height, width, channels) uint8 array; see the module docstring.

    Parameters
    ----------
    folder : path-like or None
        Where its temporary folder is made (None: the system's temporary folder).
    height, width, channels : int
        The array's shape.
    """

    dtype = np.dtype(np.uint8)
    ndim = 3

    def __init__(self, folder, *, height: int, width: int, channels: int) -> None:
        if min(height, width, channels) < 1:
            raise ValueError("height, width and channels must be positive")
        self.shape = (int(height), int(width), int(channels))
        self._row = self.shape[1] * self.shape[2]
        self._dir = Path(tempfile.mkdtemp(prefix="rtiflow-planes-", dir=folder))
        self.path = self._dir / "planes.u8"
        self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o600)
        os.ftruncate(self._fd, self.shape[0] * self._row)

    @classmethod
    def attach(cls, path, shape) -> PlaneFile:
        """Open the plane file another process made; it is not deleted on close."""
        self = cls.__new__(cls)
        self.shape = tuple(int(n) for n in shape)
        self._row = self.shape[1] * self.shape[2]
        self._dir = None
        self.path = Path(path)
        self._fd = os.open(self.path, os.O_RDWR)
        return self

    def write_rows(self, r0: int, rows: np.ndarray) -> None:
        """Store ``rows`` (uint8, shape (n, width, channels)) as rows ``r0 … r0 + n − 1``; thread-safe."""
        if rows.dtype != np.uint8 or rows.shape[1:] != self.shape[1:] or not 0 <= r0 <= self.shape[0] - len(rows):
            raise ValueError(f"rows must be uint8 of shape (n, {self.shape[1]}, {self.shape[2]}) inside the "
                             f"{self.shape[0]} rows, got {rows.dtype} {rows.shape} at row {r0}")
        view = memoryview(np.ascontiguousarray(rows).reshape(-1))
        done = 0
        while done < view.nbytes:
            done += os.pwrite(self._fd, view[done:], r0 * self._row + done)

    def read_rows(self, r0: int, r1: int) -> np.ndarray:
        """Return rows ``r0:r1`` (all columns and channels) as a new array."""
        r0, r1 = max(0, r0), min(self.shape[0], r1)
        out = np.empty((max(0, r1 - r0), *self.shape[1:]), np.uint8)
        view = memoryview(out.reshape(-1))
        done = 0
        while done < view.nbytes:
            got = os.preadv(self._fd, [view[done:]], r0 * self._row + done)
            if got == 0:
                raise OSError(f"{self.path}: short read")
            done += got
        return out

    def __getitem__(self, key) -> np.ndarray:
        key = key if isinstance(key, tuple) else (key,)
        if Ellipsis in key:
            at = key.index(Ellipsis)
            key = key[:at] + (slice(None),) * (3 - len(key) + 1) + key[at + 1:]
        key = key + (slice(None),) * (3 - len(key))
        if len(key) != 3 or not all(isinstance(k, slice) for k in key):
            raise TypeError("a PlaneFile takes slices only (planes[r0:r1, c0:c1, k0:k1])")
        r0, r1, step = key[0].indices(self.shape[0])
        if step != 1:
            raise TypeError("a PlaneFile reads rows with step 1 only")
        rows = self.read_rows(r0, r1)
        part = rows[:, key[1], key[2]]
        return part if part.size == rows.size else part.copy()  # a copy lets the rows read go

    def __array__(self, dtype=None, copy=None):
        whole = self.read_rows(0, self.shape[0])
        return whole if dtype is None else whole.astype(dtype)

    def __len__(self) -> int:
        return self.shape[0]

    def close(self) -> None:
        """Delete the temporary file and folder (idempotent)."""
        if getattr(self, "_fd", -1) >= 0:
            os.close(self._fd)
            self._fd = -1
        if getattr(self, "_dir", None) is not None:  # an attached file belongs to its maker
            shutil.rmtree(self._dir, ignore_errors=True)

    def __enter__(self) -> PlaneFile:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # a bundle dropped without close() still frees its disk
        try:
            self.close()
        except Exception:
            pass
