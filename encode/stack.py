"""A disk-backed stack of N images, read back pixel-major one band of rows at a time.

The encoder decodes every input image once, writes it into a temporary file here and later
projects the pixels band by band. The file is laid out in row bands; inside a band the N images
follow each other, each as three channel planes, so writing one image is one contiguous write per
band and reading a band is one contiguous read of an (N, 3, pixels) block: every pixel's 3N
samples form one column, which a matrix product takes as it is, with no transpose. The file is
accessed with ``pread``/``pwrite``, never memory-mapped, so the stack's pages live in the OS page
cache and do not count toward the process's resident memory. The file's blocks are reserved
when it is created (``posix_fallocate``), so a full disk is an :class:`EncodeError` before any
work and filling the file costs the kernel far less than filling a sparse one. Images above the
pixel limit (:func:`formats.images.check_pixels`) are refused before the file is made.

Examples
--------
>>> import numpy as np, tempfile
>>> images = np.arange(2 * 3 * 4 * 3, dtype=np.uint8).reshape(2, 3, 4, 3)
>>> with PixelStack(tempfile.mkdtemp(), count=2, height=3, width=4, band_rows=2) as stack:
...     for i, image in enumerate(images):
...         stack.write_image(i, image)
...     band = stack.read_band(1)
>>> stack.bands, band.shape, band[:, :, 0].tolist() == [images[0, 2, 0].tolist(), images[1, 2, 0].tolist()]
([(0, 2), (2, 3)], (2, 3, 4), True)
"""

from __future__ import annotations

import errno
import os
import shutil
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np

from encode.errors import EncodeError
from formats.images import check_pixels

__all__ = ["PixelStack", "band_rows_for", "run_parallel"]


def band_rows_for(width: int, count: int, *, band_bytes: int = 16 << 20) -> int:
    """Return how many rows make a band of about ``band_bytes`` uint8 samples (at least one row).

    Examples
    --------
    >>> band_rows_for(4096, 48, band_bytes=4 << 20)
    7
    """
    return max(1, band_bytes // max(1, width * count * 3))


def run_parallel(task, count: int, workers: int, tick=None) -> None:
    """Run ``task(i)`` for i < count on ``workers`` threads, ``tick()`` after each; cancel on the first error.

    Examples
    --------
    >>> done = []
    >>> run_parallel(done.append, 4, 2)
    >>> sorted(done)
    [0, 1, 2, 3]
    """
    tick = tick or (lambda: None)
    if workers == 1:
        for i in range(count):
            task(i)
            tick()
        return
    pool = ThreadPoolExecutor(workers)
    try:
        for future in [pool.submit(task, i) for i in range(count)]:
            future.result()
            tick()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


class PixelStack:
    """N uint8 RGB images of one size in a temporary file, removed on :meth:`close`.

    Parameters
    ----------
    folder : path-like or None
        Where to create the temporary folder (default: the system's temporary folder).
    count : int
        Number of images N.
    height, width : int
        Image size.
    band_rows : int
        Rows per band.
    """

    def __init__(self, folder, *, count: int, height: int, width: int, band_rows: int) -> None:
        if min(count, height, width, band_rows) < 1:
            raise ValueError("count, height, width and band_rows must be positive")
        # The images' headers were checked already; this guards any other caller, before the
        # file is reserved (formats.images.check_pixels).
        check_pixels(width, height, "pixel stack", error=EncodeError, what="images of")
        self.count, self.height, self.width = int(count), int(height), int(width)
        self.bands = [(r0, min(r0 + band_rows, height)) for r0 in range(0, height, band_rows)]
        self._dir = Path(tempfile.mkdtemp(prefix="rtiflow-stack-", dir=folder))
        self.path = self._dir / "stack.u8"
        self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o600)
        size = self.count * self.height * self.width * 3
        try:
            try:
                # Reserve the blocks up front: on ext4, filling a sparse file costs 3-10x more
                # kernel time (block allocation on every write) than filling a reserved one,
                # and a full disk fails here, before any work.
                os.posix_fallocate(self._fd, 0, size)
            except (AttributeError, OSError) as exc:
                if isinstance(exc, OSError) and exc.errno == errno.ENOSPC:
                    raise EncodeError(
                        f"{self._dir}: no room for the {size >> 20} MB pixel stack (pass tmp_dir elsewhere)"
                    ) from None
                os.ftruncate(self._fd, size)  # no fallocate here: a sparse file
        except (OSError, EncodeError):
            self.close()
            raise

    @classmethod
    def attach(cls, spec) -> PixelStack:
        """Open the stack file another process made (an :class:`encode.remote.StackFile`); it is not deleted on close."""
        self = cls.__new__(cls)
        self.count, self.height, self.width = spec.count, spec.height, spec.width
        self.bands = [tuple(b) for b in spec.bands]
        self._dir = None
        self.path = Path(spec.path)
        self._fd = os.open(self.path, os.O_RDWR)
        return self

    def _offset(self, band: int) -> int:
        return self.bands[band][0] * self.width * 3 * self.count

    def write_image(self, index: int, image: np.ndarray, *, bgr: bool = False) -> None:
        """Store image ``index`` (uint8, shape (height, width, 3)); safe to call from several threads.

        ``bgr``: the image's channels are in B, G, R order (they are stored R, G, B).
        """
        if image.shape != (self.height, self.width, 3) or image.dtype != np.uint8:
            expected = (self.height, self.width, 3)
            raise ValueError(f"image must be uint8 of shape {expected}, got {image.dtype} {image.shape}")
        if not 0 <= index < self.count:
            raise ValueError(f"index must be in [0, {self.count}), got {index}")
        image = np.ascontiguousarray(image)
        for b, (r0, r1) in enumerate(self.bands):
            # Split band by band: three small planes that stay in the cache (splitting the whole
            # image at once costs 3-5x more, most of it faulting in fresh pages).
            self.write_image_band(index, b, image[r0:r1], bgr=bgr)

    def write_image_band(self, index: int, band: int, rows: np.ndarray, *, bgr: bool = False) -> None:
        """Store band ``band`` of image ``index`` (uint8, shape (band rows, width, 3)); thread-safe.

        An image decoded band by band (:func:`encode.images.read_bands_uint8`) is stored this way.
        """
        r0, r1 = self.bands[band]
        if rows.shape != (r1 - r0, self.width, 3) or rows.dtype != np.uint8:
            raise ValueError(f"band {band} must be uint8 of shape {(r1 - r0, self.width, 3)}, got {rows.dtype} {rows.shape}")
        if not 0 <= index < self.count:
            raise ValueError(f"index must be in [0, {self.count}), got {index}")
        channels = cv2.split(np.ascontiguousarray(rows))
        pieces = [memoryview(c.reshape(-1)) for c in (channels[::-1] if bgr else channels)]
        size = 3 * pieces[0].nbytes
        offset = self._offset(band) + index * size
        written = os.pwritev(self._fd, pieces, offset)
        if written < size:  # a short write: finish it piece by piece
            rest = memoryview(b"".join(bytes(p) for p in pieces))
            while written < size:
                written += os.pwrite(self._fd, rest[written:], offset + written)

    def read_band(self, band: int, out: np.ndarray | None = None) -> np.ndarray:
        """Return band ``band`` as uint8 of shape (N, 3, rows·width), pixels in row order.

        ``out``, a uint8 buffer of at least that many values, is filled and reused if given.
        """
        r0, r1 = self.bands[band]
        npix = (r1 - r0) * self.width
        size = self.count * 3 * npix
        if out is None or out.size < size:
            out = np.empty(size, np.uint8)
        buffer = out.reshape(-1)[:size]
        view = memoryview(buffer)
        done = 0
        while done < size:
            got = os.preadv(self._fd, [view[done:]], self._offset(band) + done)
            if got == 0:
                raise OSError(f"{self.path}: short read")
            done += got
        return buffer.reshape(self.count, 3, npix)

    def write_band(self, band: int, data: np.ndarray) -> None:
        """Replace band ``band`` with ``data``, uint8 of shape (N, 3, rows·width) as :meth:`read_band` gives it."""
        r0, r1 = self.bands[band]
        expected = (self.count, 3, (r1 - r0) * self.width)
        if data.shape != expected or data.dtype != np.uint8:
            raise ValueError(f"band data must be uint8 of shape {expected}, got {data.dtype} {data.shape}")
        view = memoryview(np.ascontiguousarray(data).reshape(-1))
        done = 0
        while done < view.nbytes:
            done += os.pwrite(self._fd, view[done:], self._offset(band) + done)

    def close(self) -> None:
        """Delete the temporary file and folder (idempotent)."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1
        if self._dir is not None:  # an attached stack belongs to its maker
            shutil.rmtree(self._dir, ignore_errors=True)

    def __enter__(self) -> PixelStack:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
