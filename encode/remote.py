"""The encoder's two heavy stages as tasks: decode images into the stack, project bands into planes.

:func:`encode.encoder.encode_images` runs them on its own threads, or, given an ``executor``
(anything with ``submit(fn, *args)`` returning futures with ``result()``: a Dask
``distributed.Client``, a ``concurrent.futures.ProcessPoolExecutor``), as tasks on it. A task
carries file names and sizes, never pixels: it opens the disk-backed pixel stack and plane file
by path (:class:`StackFile`, :class:`PlanesFile`), so the executor's workers must see the
encoder's temporary folder (one machine, or ``tmp_dir`` on a shared file system). The fit is
done once, by the caller, and shared with every task (scattered once to a Dask cluster). A
process pool should start its workers with ``spawn`` or ``forkserver``, as Dask does: forking a
process that runs threads (libvips', OpenBLAS's) can deadlock the child.

Each band is projected by the same code with one BLAS thread wherever it runs, so the planes,
and the bundle, are byte-identical to a one-process encode.

Examples
--------
>>> import tempfile, numpy as np
>>> from encode.stack import PixelStack
>>> stack = PixelStack(tempfile.mkdtemp(), count=1, height=2, width=2, band_rows=1)
>>> spec = StackFile.of(stack)
>>> spec.count, spec.bands
(1, ((0, 1), (1, 2)))
>>> stack.close()
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from encode.images import read_bands_uint8, read_image_uint8
from encode.errors import InputError

__all__ = ["StackFile", "PlanesFile", "decode_image", "project_bands", "band_groups", "run_tasks"]


@dataclass(frozen=True)
class StackFile:
    """Where a :class:`encode.stack.PixelStack` lies and its layout: what a task needs to open it."""

    path: str
    count: int
    height: int
    width: int
    bands: tuple[tuple[int, int], ...]

    @classmethod
    def of(cls, stack) -> StackFile:
        return cls(str(stack.path), stack.count, stack.height, stack.width, tuple(stack.bands))


@dataclass(frozen=True)
class PlanesFile:
    """Where a :class:`formats.planefile.PlaneFile` lies and its shape."""

    path: str
    shape: tuple[int, int, int]

    @classmethod
    def of(cls, planes) -> PlanesFile:
        return cls(str(planes.path), tuple(planes.shape))


def _decode_chunks(bands, rows: int) -> list[list[int]]:
    """Group consecutive stack bands into chunks of at least ``rows`` rows."""
    chunks, current = [], []
    for b, (r0, r1) in enumerate(bands):
        current.append(b)
        if r1 - bands[current[0]][0] >= rows:
            chunks.append(current)
            current = []
    return chunks + ([current] if current else [])


#: Images decoded band by band are read in chunks of at least this many rows (whole stack bands).
DECODE_ROWS = 64


def decode_image(stack, slot: int, path, space: str, profile: str, whole: bool, pick: np.ndarray) -> np.ndarray:
    """Decode image ``slot`` into the stack; return its pixels ``pick`` (sorted flat indices) as (S, 3) RGB.

    ``stack`` is a :class:`encode.stack.PixelStack` or a :class:`StackFile` (opened here, for a
    task). ``whole``: decode the image at once (:func:`encode.images.read_image_uint8`), else
    band by band (:func:`encode.images.read_bands_uint8`), in memory set by the band.
    """
    from encode.stack import PixelStack

    if isinstance(stack, StackFile):
        with PixelStack.attach(stack) as opened:
            return decode_image(opened, slot, path, space, profile, whole, pick)
    path = Path(path)
    width, height = stack.width, stack.height
    if whole:
        image = read_image_uint8(path, space=space, profile=profile, bgr=True)
        if image.shape[:2] != (height, width):
            raise InputError(f"{path}: decodes to {image.shape[1]}x{image.shape[0]}, expected {width}x{height}")
        stack.write_image(slot, image, bgr=True)
        return image.reshape(-1, 3)[pick][:, ::-1]
    out = np.empty((pick.size, 3), np.uint8)
    bands = stack.bands
    chunks = _decode_chunks(bands, DECODE_ROWS)
    ranges = [(bands[c[0]][0], bands[c[-1]][1]) for c in chunks]
    decoded = read_bands_uint8(path, ranges, space=space, profile=profile, bgr=True, size=(width, height))
    for chunk, (c0, _), rows in zip(chunks, ranges, decoded):
        for b in chunk:
            r0, r1 = bands[b]
            stack.write_image_band(slot, b, rows[r0 - c0 : r1 - c0], bgr=True)
        lo, hi = np.searchsorted(pick, [c0 * width, (c0 + len(rows)) * width])
        if hi > lo:
            out[lo:hi] = rows.reshape(-1, 3)[pick[lo:hi] - c0 * width][:, ::-1]
    return out


def project_bands(stack, band_list, fitted, nplanes: int, planes, rate_pick: np.ndarray, buffer=None):
    """Project and quantise stack bands ``band_list`` into ``planes``; return the planes of ``rate_pick``.

    ``stack`` and ``planes`` are the open files or their :class:`StackFile` / :class:`PlanesFile`
    (opened here, for a task, with one BLAS thread). Returns ``(lo, hi, rows)``: the planes of
    ``rate_pick[lo:hi]``, the sampled pixels that lie in these bands (``band_list`` consecutive).
    """
    from encode.fit import one_blas_thread, quantised_band
    from encode.stack import PixelStack
    from formats.planefile import PlaneFile

    if isinstance(stack, StackFile):
        one_blas_thread()
        with PixelStack.attach(stack) as s, PlaneFile.attach(planes.path, planes.shape) as p:
            return project_bands(s, band_list, fitted, nplanes, p, rate_pick)
    width, channels = stack.width, planes.shape[2]
    first, last = stack.bands[band_list[0]][0], stack.bands[band_list[-1]][1]
    lo, hi = np.searchsorted(rate_pick, [first * width, last * width])
    rows = np.zeros((hi - lo, channels), np.uint8)
    for band in band_list:
        r0, r1 = stack.bands[band]
        buffer = samples = stack.read_band(band, buffer)
        q = quantised_band(fitted.projector, samples, fitted.scale, fitted.bias)
        block = np.zeros((r1 - r0, width, channels), np.uint8)
        block[..., :nplanes] = q.reshape(r1 - r0, width, nplanes)
        planes.write_rows(r0, block)
        a, b = np.searchsorted(rate_pick, [r0 * width, r1 * width])
        rows[a - lo : b - lo] = block.reshape(-1, channels)[rate_pick[a:b] - r0 * width]
    return int(lo), int(hi), rows


def band_groups(bands, count: int, width: int, *, target: int = 64 << 20) -> list[list[int]]:
    """Consecutive stack bands grouped into tasks of about ``target`` bytes of stack each.

    Examples
    --------
    >>> band_groups([(0, 2), (2, 4), (4, 5)], 1, 1, target=12)
    [[0, 1], [2]]
    """
    per_row = max(1, count * width * 3)
    groups, current, size = [], [], 0
    for b, (r0, r1) in enumerate(bands):
        current.append(b)
        size += (r1 - r0) * per_row
        if size >= target:
            groups.append(current)
            current, size = [], 0
    return groups + ([current] if current else [])


def run_tasks(executor, fn, jobs, shared=(), tick=None) -> list:
    """Submit ``fn(*job, *shared)`` for every job on ``executor``; return the results in order.

    ``shared`` values go to every task; an executor that can scatter (a Dask client) sends them
    once. The first failure cancels the rest and is raised.
    """
    if hasattr(executor, "scatter") and shared:
        shared = tuple(executor.scatter(list(shared), broadcast=True))
    futures = [executor.submit(fn, *job, *shared) for job in jobs]
    try:
        results = []
        for future in futures:
            results.append(future.result())
            if tick is not None:
                tick()
        return results
    except BaseException:
        for future in futures:
            future.cancel()
        raise
