"""Decoding a large image in bands of rows, top to bottom, in memory set by the band.

:func:`formats.images.read_image` decodes a whole image at once: 201 MB for an 8192² RGB
frame, 400 MB at 16 bits, on every worker. For images above :data:`WHOLE_DECODE_BYTES` (16 MiB:
a 2048² 8-bit frame is decoded whole, a 12-megapixel one in bands) the encoder reads them here instead, one band of rows at a time, with libvips (``pyvips``) in
sequential mode: its JPEG, PNG and TIFF loaders hand rows over as they decode them and keep
only a few strips, so a 100-megapixel frame costs the band and a few MB of decoder state.

The pixels are the same as :func:`formats.images.read_image`'s, bit for bit: libvips uses
libjpeg-turbo (islow IDCT, fancy upsampling: OpenCV's settings), libspng and libtiff; the
tests compare both readers on 4:2:0 and 4:4:4 JPEGs and 8/16-bit PNG and TIFF. An alpha channel
is dropped and grey is repeated to three channels, as there. EXIF orientation is ignored, as
there. The same header checks come first (the pixel limit; a JPEG without an end-of-image marker
is refused), and a decoding error is one :class:`formats.errors.ImageFileError` line naming the
file.

Examples
--------
>>> import tempfile, pathlib, cv2
>>> path = pathlib.Path(tempfile.mkdtemp()) / "a.png"
>>> _ = cv2.imwrite(str(path), np.arange(5 * 4 * 3, dtype=np.uint8).reshape(5, 4, 3))
>>> bands = list(read_bands(path, [(0, 2), (2, 5)], channels="bgr"))
>>> [b.shape for b in bands], bool((np.concatenate(bands) == cv2.imread(str(path))).all())
([(2, 4, 3), (3, 4, 3)], True)
"""

from __future__ import annotations

import os
import queue
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from formats.errors import ImageFileError
from formats.images import _PNG_SIGNATURE, CHANNELS, check_png_chunks, check_pixels, read_header

__all__ = ["WHOLE_DECODE_BYTES", "decodes_whole", "read_bands", "release_free_memory"]

#: Images whose decoded pixels take at most this many bytes are decoded whole
#: (:func:`formats.images.read_image`, the reader every other part uses); larger ones band by band.
WHOLE_DECODE_BYTES = 16 << 20

_DTYPES = {"uchar": np.uint8, "ushort": np.uint16, "float": np.float32}
_TAIL = 1 << 16  # bytes at the end of a JPEG searched for its end-of-image marker


def decodes_whole(width: int, height: int, bits: int) -> bool:
    """Whether an image of this size and depth is decoded whole (else by :func:`read_bands`).

    Examples
    --------
    >>> decodes_whole(2048, 2048, 8), decodes_whole(4000, 3000, 8), decodes_whole(2048, 2048, 16)
    (True, False, False)
    """
    sample = 1 if bits <= 8 else 2 if bits <= 16 else 4
    return width * height * 3 * sample <= WHOLE_DECODE_BYTES


def _vips():
    import pyvips  # imported on first use: the command line starts without libvips

    pyvips.cache_set_max(0)  # every file is read once: no operation cache
    _fixed_mmap_threshold()
    return pyvips


#: Allocations of at least this many bytes get their own memory map, returned on free.
MMAP_THRESHOLD = 1 << 20


def _fixed_mmap_threshold() -> None:
    """Fix glibc's mmap threshold (once per process; nothing elsewhere).

    glibc raises its threshold to the size of every large block freed, so the next bands
    (several MB each, allocated and freed for every band of every image) come from the heap,
    whose fragments are never given back: at 16384² the decode's memory tripled. A fixed
    threshold keeps every band-sized block in its own map, given back when freed.
    """
    global _THRESHOLD_SET
    if _THRESHOLD_SET:
        return
    _THRESHOLD_SET = True
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6")
        libc.mallopt(-3, MMAP_THRESHOLD)  # M_MMAP_THRESHOLD
    except (OSError, AttributeError):
        pass


_THRESHOLD_SET = False


def release_free_memory() -> None:
    """Give the heap's free memory back to the system (glibc's ``malloc_trim``; nothing elsewhere).

    Decoding in bands on several threads leaves each thread's heap arena with free fragments;
    the encoder calls this once the stack is decoded, before the fit allocates its own.
    """
    try:
        import ctypes

        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


def _check_jpeg_tail(fd: int, path, error) -> None:
    if os.pread(fd, 2, 0) != b"\xff\xd8":
        return
    size = os.fstat(fd).st_size
    tail = os.pread(fd, _TAIL, max(0, size - _TAIL))
    end = tail.rfind(b"\xff\xd9")
    if end < 0 or tail.rfind(b"\xff\xda") > end:
        raise error(f"{path}: truncated JPEG (no end-of-image marker after the last scan)")


def _source(fd: int):
    """A libvips source that reads ``fd`` with ``pread``: a file source would memory-map the
    whole file, and every page of it read would count in the process's resident memory."""
    pyvips = _vips()
    size, at = os.fstat(fd).st_size, [0]

    def read(length: int) -> bytes:
        data = os.pread(fd, length, at[0])
        at[0] += len(data)
        return data

    def seek(offset: int, whence: int) -> int:
        at[0] = {0: 0, 1: at[0], 2: size}[whence] + offset
        return at[0]

    source = pyvips.SourceCustom()
    source.on_read(read)
    source.on_seek(seek)
    return source


def _open(fd: int, path, error):
    pyvips = _vips()
    try:
        return pyvips.Image.new_from_source(_source(fd), "", access="sequential", fail_on="error")
    except pyvips.Error as exc:
        reason = str(exc).strip().splitlines()
        raise error(f"{path}: corrupt or unreadable image ({reason[0] if reason else 'libvips cannot open it'})") from None


def read_bands(path, bands: Sequence[tuple[int, int]], *, channels: str = "rgb", size=None,
               error: type[Exception] = ImageFileError) -> Iterator[np.ndarray]:
    """Yield the rows ``r0:r1`` of each band of an image file, in order.

    Parameters
    ----------
    path : path-like or binary file
        A JPEG, PNG or TIFF file, or one opened already (publish opens files without following
        links): its header is then not checked again here.
    bands : sequence of (r0, r1)
        Row ranges that follow each other from row 0 to the image's height.
    channels : {"rgb", "bgr"}, optional
        Channel order of the (rows, W, 3) arrays.
    size : (int, int), optional
        The (width, height) the image must decode to (a stack's size): else ``error``.
    error : exception class, optional
        What to raise (a library passes its own type); the message is the same.

    Yields
    ------
    ndarray of shape (r1 - r0, W, 3), uint8, uint16 or float32 as stored

    Raises
    ------
    error
        ``"<path>: <problem>"``: missing, over the pixel limit, truncated JPEG, undecodable, an
        unsupported channel count or sample type, or bands that do not tile the image.
    """
    if channels not in CHANNELS or channels == "stored":
        raise ValueError(f"channels must be 'rgb' or 'bgr', got {channels!r}")
    if hasattr(path, "fileno"):
        label = getattr(path, "name", None)
        handle, name = path, Path(label if isinstance(label, (str, os.PathLike)) else "<open file>")
    else:
        name = Path(path)
        if not name.is_file():
            raise error(f"{name}: image not found")
        header = read_header(name, error=error)
        if header is not None:
            check_pixels(header.width, header.height, name, error=error)
        handle = open(name, "rb")
    try:
        yield from _bands(handle.fileno(), name, bands, channels, size, error)
    finally:
        if handle is not path:
            handle.close()


def _bands(fd: int, path: Path, bands, channels: str, size, error):
    _check_jpeg_tail(fd, path, error)
    if os.pread(fd, 8, 0) == _PNG_SIGNATURE:
        check_png_chunks(lambda offset, length: os.pread(fd, length, offset), os.fstat(fd).st_size, path, error)
    image = _open(fd, path, error)
    dtype = _DTYPES.get(image.format)
    if dtype is None:
        raise error(f"{path}: unsupported sample type {image.format}")
    if image.bands not in (1, 2, 3, 4):
        raise error(f"{path}: {image.bands} channels, expected grey, RGB or RGBA")
    if size is not None and (image.width, image.height) != tuple(size):
        raise error(f"{path}: decodes to {image.width}x{image.height}, expected {size[0]}x{size[1]}")
    if [b for band in bands for b in band][:1] != [0] or bands[-1][1] != image.height or any(
        a[1] != b[0] for a, b in zip(bands, bands[1:])
    ):
        raise ValueError(f"bands must tile rows 0..{image.height} of {path} in order")
    width, count = image.width, image.bands
    row_bytes = width * count * np.dtype(dtype).itemsize
    stream = _RawRows(image, path, error)
    try:
        for r0, r1 in bands:
            rows = np.frombuffer(stream.take((r1 - r0) * row_bytes, r0), dtype=dtype).reshape(r1 - r0, width, count)
            if count <= 2:  # grey, grey + alpha
                rows = np.repeat(rows[..., :1], 3, axis=2)
            else:
                rows = rows[..., :3]
            yield np.ascontiguousarray(rows[..., ::-1] if channels == "bgr" else rows)
    finally:
        stream.close()


class _RawRows:
    """The decoded image's raw bytes, in order, as libvips writes them from its own thread.

    libvips' sequential sink (``rawsave_target``) decodes at the speed of OpenCV's whole-image
    reader; fetching regions one by one costs twice the CPU. The sink runs in a thread and hands
    its chunks over through a short queue, so it stays at most a few chunks ahead of the reader.
    """

    def __init__(self, image, path, error) -> None:
        pyvips = _vips()
        self.path, self.error = path, error
        self.queue: queue.Queue = queue.Queue(maxsize=16)
        self.stop = threading.Event()
        self.failure: list[str] = []
        self.pending = memoryview(b"")
        target = pyvips.TargetCustom()
        target.on_write(self._write)

        def run() -> None:
            try:
                image.rawsave_target(target)
            except pyvips.Error as exc:
                self.failure.append(str(exc).strip().splitlines()[0] if str(exc).strip() else "decoding failed")
            finally:
                self.queue.put(None)

        self.thread = threading.Thread(target=run, name="rtiflow-band-decoder", daemon=True)
        self.thread.start()

    def _write(self, chunk) -> int:
        if self.stop.is_set():
            return -1  # the reader stopped: libvips ends the save
        self.queue.put(bytes(chunk))
        return len(chunk)

    def take(self, size: int, row: int) -> bytearray:
        """The next ``size`` bytes (the rows from ``row`` on, for the error message)."""
        out = bytearray(size)
        done = 0
        while done < size:
            if not self.pending:
                chunk = self.queue.get()
                if chunk is None:
                    self.queue.put(None)  # stays ended for a later take
                    reason = self.failure[0] if self.failure else "the image data ends early"
                    raise self.error(f"{self.path}: corrupt image data near row {row} ({reason})")
                self.pending = memoryview(chunk)
            n = min(size - done, len(self.pending))
            out[done : done + n] = self.pending[:n]
            self.pending = self.pending[n:]
            done += n
        return out

    def close(self) -> None:
        """Stop the decoder thread (at the end, or when the reader gives up early) and wait for it."""
        self.stop.set()
        while self.queue.get() is not None:  # the thread always ends by putting None
            pass
        self.thread.join()
