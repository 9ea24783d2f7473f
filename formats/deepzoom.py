"""DeepZoom pyramids: their geometry, their ``.dzi`` descriptor, and a writer fed by rows.

A plane ``plane_N.jpg`` as a pyramid is ``plane_N.dzi`` plus
``plane_N_files/<level>/<col>_<row>.jpg`` (reference ``relight-format.md`` §6.2): a "onetile"
pyramid whose level 0 is a single tile and whose top level is the full resolution. The level
count is OpenLIME's, ``L = ⌈log₂(max(W, H)/T)⌉ + 1`` (at least 1), so OpenLIME finds every
level it asks for; level ``ℓ`` is ``W >> (L−1−ℓ)`` by ``H >> (L−1−ℓ)`` pixels (at least 1) in
``⌈w/T⌉ × ⌈h/T⌉`` tiles. Tile ``(c, r)`` covers ``[max(0, cT−o), min(w, (c+1)T+o))`` in x, the
same in y. Each level is the one above halved with the binomial filter ``[1, 3, 3, 1]/8`` on
each axis (:func:`halve_rows`).

Tiles are RGB 4:4:4 JPEGs (Adobe transform 0, no YCbCr conversion, no chroma subsampling, no
ICC profile, no EXIF), each with its own optimised Huffman tables: they hold coefficients, not
colours, like the flat planes.

:class:`PyramidWriter` takes the full-resolution rows from the top down, in bands of any
height, and writes each tile as soon as its rows are there, while it halves the rows it has for
the next level, and so on down: it holds a tile row plus a few rows per level, so a pyramid of
any size is written in memory set by its width and the tile size. The encoder feeds it from its
disk-backed planes (``rtiflow encode --tiles``), publish from a decoded plane image.

Examples
--------
>>> deepzoom_level_count(513, 200, 256)
3
>>> [lv[:2] for lv in deepzoom_levels(513, 200, 256)]
[(128, 50), (256, 100), (513, 200)]
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from PIL import Image

__all__ = [
    "deepzoom_level_count",
    "deepzoom_levels",
    "format_dzi",
    "halve_rows",
    "PyramidWriter",
]


def _check_size(width, height, tile_size) -> tuple[int, int, int]:
    for name, value in (("width", width), ("height", height), ("tile_size", tile_size)):
        if isinstance(value, bool) or int(value) != value or value < 1:
            raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(width), int(height), int(tile_size)


def deepzoom_level_count(width: int, height: int, tile_size: int = 256) -> int:
    """Return OpenLIME's level count ``⌈log₂(max(W, H)/T)⌉ + 1`` (at least 1), in integers.

    Parameters
    ----------
    width, height : int
        Full-resolution size in pixels.
    tile_size : int, optional
        Tile side ``T``.

    Returns
    -------
    int

    Examples
    --------
    >>> deepzoom_level_count(256, 100), deepzoom_level_count(257, 100), deepzoom_level_count(2696, 2672)
    (1, 2, 5)
    """
    width, height, tile_size = _check_size(width, height, tile_size)
    side = max(width, height)
    k = 0
    while side > tile_size << k:
        k += 1
    return k + 1


def deepzoom_levels(width: int, height: int, tile_size: int = 256) -> list[tuple[int, int, int, int]]:
    """Return ``(w, h, cols, rows)`` of every pyramid level, level 0 (one tile) first.

    Examples
    --------
    >>> deepzoom_levels(600, 300, 256)
    [(150, 75, 1, 1), (300, 150, 2, 1), (600, 300, 3, 2)]
    """
    width, height, tile_size = _check_size(width, height, tile_size)
    count = deepzoom_level_count(width, height, tile_size)
    out = []
    for level in range(count):
        shift = count - 1 - level
        w, h = max(1, width >> shift), max(1, height >> shift)
        out.append((w, h, -(-w // tile_size), -(-h // tile_size)))
    return out


def format_dzi(width: int, height: int, *, tile_size: int = 256, overlap: int = 0, format: str = "jpg") -> str:
    """Return the text of a DeepZoom ``.dzi`` descriptor.

    Examples
    --------
    >>> print(format_dzi(5, 3))  # doctest: +NORMALIZE_WHITESPACE
    <?xml version="1.0" encoding="UTF-8"?>
    <Image xmlns="http://schemas.microsoft.com/deepzoom/2008" Format="jpg" Overlap="0"
    TileSize="256"><Size Height="3" Width="5"/></Image>
    """
    width, height, tile_size = _check_size(width, height, tile_size)
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        f'<Image xmlns="http://schemas.microsoft.com/deepzoom/2008" Format="{format}" '
        f'Overlap="{int(overlap)}" TileSize="{tile_size}"><Size Height="{height}" Width="{width}"/></Image>\n'
    )


def halve_rows(rows: np.ndarray, first: int, height: int, y0: int, y1: int) -> np.ndarray:
    """Output rows ``y0:y1`` of an image halved with ``[1, 3, 3, 1]/8`` on each axis.

    Output pixel ``x`` is centred on input ``2x + ½`` (taps ``2x−1 … 2x+2``, clamped at the
    edges), so each output pixel covers exactly the two input pixels it replaces; sizes are
    floor-halved (at least 1). Integer arithmetic, rounded to nearest.

    Parameters
    ----------
    rows : ndarray of shape (n, W, C), uint8
        Input rows ``first … first + n − 1``: they must include every tap of the output rows,
        ``max(0, 2·y0 − 1)`` to ``min(height, 2·y1 + 1)``.
    first : int
        The input row ``rows[0]`` is.
    height : int
        The input image's height (for the clamping at its bottom edge).
    y0, y1 : int
        Output rows to make.

    Examples
    --------
    >>> img = np.zeros((4, 4, 1), np.uint8); img[:, 2:] = 80
    >>> halve_rows(img, 0, 4, 0, 2)[..., 0].tolist()
    [[10, 70], [10, 70]]
    """
    w = rows.shape[1]
    ow = max(1, w >> 1)
    xs = np.arange(ow)
    taps = [np.clip(2 * xs + d, 0, w - 1) for d in (-1, 0, 1, 2)]
    ys = np.arange(y0, y1)
    idx = [np.clip(2 * ys + d, 0, height - 1) - first for d in (-1, 0, 1, 2)]
    if min(int(i.min()) for i in idx) < 0 or max(int(i.max()) for i in idx) >= len(rows):
        raise ValueError(f"rows {first}..{first + len(rows)} miss taps of output rows {y0}..{y1}")
    wide = rows.astype(np.uint16)
    vert = wide[idx[0]] + 3 * wide[idx[1]] + 3 * wide[idx[2]] + wide[idx[3]]
    del wide
    both = vert[:, taps[0]] + 3 * vert[:, taps[1]] + 3 * vert[:, taps[2]] + vert[:, taps[3]]
    return ((both + 32) >> 6).astype(np.uint8)


def _save_tile(pixels: np.ndarray, path: Path, quality: int) -> None:
    Image.fromarray(np.ascontiguousarray(pixels), "RGB").save(
        path, format="JPEG", quality=int(quality), subsampling=0, keep_rgb=True, optimize=True)


class _Level:
    """One level of a pyramid being written: its rows so far, the tiles and rows still to make."""

    def __init__(self, index: int, width: int, height: int, cols: int, rows: int, folder: Path) -> None:
        self.index, self.width, self.height, self.cols, self.rows = index, width, height, cols, rows
        self.folder = folder
        self.buffer = np.zeros((0, width, 3), np.uint8)
        self.first = 0  # the image row buffer[0] is
        self.next_tile_row = 0
        self.next_out = 0  # the next row of the level below to make

    @property
    def end(self) -> int:
        return self.first + len(self.buffer)


class PyramidWriter:
    """Write a DeepZoom pyramid ``folder/name.dzi`` + ``folder/name_files/`` from rows fed top down.

    Parameters
    ----------
    folder : str or Path
        Existing folder to write into.
    name : str
        Base name, e.g. ``"plane_0"``.
    width, height : int
        Full-resolution size.
    tile_size : int, optional
        Tile side (256, as RelightLab).
    overlap : int, optional
        Pixels of overlap on sides that have a neighbour (0, as RelightLab).
    quality : int, optional
        JPEG quality of the tiles.
    progress : callable, optional
        Called as ``progress(done, total)`` after each tile.

    Examples
    --------
    >>> import tempfile
    >>> out = Path(tempfile.mkdtemp())
    >>> image = np.zeros((300, 600, 3), np.uint8)
    >>> with PyramidWriter(out, "plane_0", 600, 300) as pyramid:
    ...     for r0 in range(0, 300, 100):
    ...         pyramid.feed(image[r0 : r0 + 100])
    >>> sorted(p.name for p in (out / "plane_0_files" / "2").iterdir())
    ['0_0.jpg', '0_1.jpg', '1_0.jpg', '1_1.jpg', '2_0.jpg', '2_1.jpg']
    """

    def __init__(self, folder, name: str, width: int, height: int, *, tile_size: int = 256, overlap: int = 0,
                 quality: int = 95, progress: Callable[[int, int], None] | None = None) -> None:
        width, height, tile_size = _check_size(width, height, tile_size)
        if isinstance(overlap, bool) or int(overlap) != overlap or overlap < 0:
            raise ValueError(f"overlap must be a non-negative integer, got {overlap!r}")
        if isinstance(quality, bool) or int(quality) != quality or not 1 <= quality <= 100:
            raise ValueError(f"quality must be an integer in 1..100, got {quality!r}")
        self.folder, self.name = Path(folder), name
        self.width, self.height = width, height
        self.tile_size, self.overlap, self.quality = tile_size, int(overlap), int(quality)
        self.progress = progress
        files = self.folder / f"{name}_files"
        self.levels = [_Level(i, *geometry, files / str(i))
                       for i, geometry in enumerate(deepzoom_levels(width, height, tile_size))]
        for level in self.levels:
            level.folder.mkdir(parents=True, exist_ok=True)
        self.total = sum(level.cols * level.rows for level in self.levels)
        self.done = 0
        self.closed = False

    def feed(self, rows: np.ndarray) -> None:
        """Add the next full-resolution rows (uint8, shape (n, width, 3)), in order from row 0."""
        top = self.levels[-1]
        if rows.dtype != np.uint8 or rows.ndim != 3 or rows.shape[1:] != (self.width, 3):
            raise ValueError(f"rows must be uint8 of shape (n, {self.width}, 3), got {rows.dtype} {rows.shape}")
        if top.end + len(rows) > self.height:
            raise ValueError(f"more than the {self.height} rows of the image")
        self._add(len(self.levels) - 1, rows)

    def _add(self, index: int, rows: np.ndarray) -> None:
        level = self.levels[index]
        level.buffer = np.concatenate([level.buffer, rows]) if len(level.buffer) else np.ascontiguousarray(rows)
        complete = level.end == level.height
        T, o = self.tile_size, self.overlap
        while level.next_tile_row < level.rows:  # every tile row whose rows are all there
            r = level.next_tile_row
            y0, y1 = max(0, r * T - o), min(level.height, (r + 1) * T + o)
            if y1 > level.end:
                break
            band = level.buffer[y0 - level.first : y1 - level.first]
            for c in range(level.cols):
                x0, x1 = max(0, c * T - o), min(level.width, (c + 1) * T + o)
                _save_tile(band[:, x0:x1], level.folder / f"{c}_{r}.jpg", self.quality)
                self.done += 1
                if self.progress is not None:
                    self.progress(self.done, self.total)
            level.next_tile_row += 1
        if index:  # halve what the rows so far allow, for the level below
            below = self.levels[index - 1]
            ready = below.height if complete else max(0, min(below.height, (level.end - 1) // 2))
            if ready > level.next_out:
                out = halve_rows(level.buffer, level.first, level.height, level.next_out, ready)
                level.next_out = ready
                self._add(index - 1, out)
        keep = level.height  # drop the rows no tile and no output row needs any more
        if level.next_tile_row < level.rows:
            keep = max(0, level.next_tile_row * T - o)
        if index:
            keep = min(keep, max(0, 2 * level.next_out - 1))
        if keep > level.first:
            level.buffer = level.buffer[keep - level.first :].copy()
            level.first = keep

    def close(self) -> Path:
        """Check every row came, write the ``.dzi`` and return it."""
        if self.closed:
            return self.folder / f"{self.name}.dzi"
        if self.levels[-1].end != self.height or self.done != self.total:
            raise ValueError(f"{self.name}: {self.levels[-1].end} of the {self.height} rows were given")
        dzi = self.folder / f"{self.name}.dzi"
        dzi.write_text(format_dzi(self.width, self.height, tile_size=self.tile_size, overlap=self.overlap),
                       encoding="utf-8")
        self.closed = True
        return dzi

    def __enter__(self) -> PyramidWriter:
        return self

    def __exit__(self, kind, *rest) -> None:
        if kind is None:
            self.close()
