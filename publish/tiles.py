"""DeepZoom pyramids for planes too large for one WebGL texture.

A plane ``plane_N.jpg`` becomes ``plane_N.dzi`` plus ``plane_N_files/<level>/<col>_<row>.jpg``
(reference ``relight-format.md`` §6.2): a "onetile" pyramid whose level 0 is a single tile and
whose top level is the full resolution. The level count is OpenLIME's,
``L = ⌈log₂(max(W, H)/T)⌉ + 1`` (at least 1), so OpenLIME finds every level it asks for; level
``ℓ`` is ``W >> (L−1−ℓ)`` by ``H >> (L−1−ℓ)`` pixels (at least 1) in ``⌈w/T⌉ × ⌈h/T⌉`` tiles.
Tile ``(c, r)`` covers ``[max(0, cT−o), min(w, (c+1)T+o))`` in x, the same in y.

Tiles are RGB 4:4:4 JPEGs (Adobe transform 0, no YCbCr conversion, no chroma subsampling, no
ICC profile, no EXIF): they hold coefficients, not colours, like the flat planes.

Memory stays bounded: a plane is decoded once, each level is written tile by tile straight from
it, and the next level is computed in bands of rows, so at most one level and the next (a
quarter of it) are held at once, plus a few MiB of bands.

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
    "downsample_half",
    "format_dzi",
    "write_pyramid",
    "tile_image_file",
]

#: Bytes of scratch memory one band of :func:`downsample_half` may use (about).
BAND_BYTES = 4 << 20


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


class _Source:
    """Row bands and crops of a level held either as a Pillow image or as a numpy array."""

    def __init__(self, data):
        self.data = data
        if isinstance(data, Image.Image):
            self.width, self.height = data.size
        else:
            self.height, self.width = data.shape[:2]

    def rows(self, r0: int, r1: int) -> np.ndarray:
        if isinstance(self.data, Image.Image):
            return np.asarray(self.data.crop((0, r0, self.width, r1)))
        return self.data[r0:r1]

    def crop(self, x0: int, y0: int, x1: int, y1: int) -> Image.Image:
        if isinstance(self.data, Image.Image):
            return self.data.crop((x0, y0, x1, y1))
        return Image.fromarray(np.ascontiguousarray(self.data[y0:y1, x0:x1]))


def downsample_half(image) -> np.ndarray:
    """Halve an image with the binomial filter ``[1, 3, 3, 1]/8`` on each axis.

    Output pixel ``x`` is centred on input ``2x + ½`` (taps ``2x−1 … 2x+2``, clamped at the
    edges), so each output pixel covers exactly the two input pixels it replaces; sizes are
    floor-halved (at least 1). Integer arithmetic, rounded to nearest. The work is done in bands
    of rows of at most :data:`BAND_BYTES` scratch memory.

    Parameters
    ----------
    image : ndarray of shape (H, W, C), uint8, or PIL.Image.Image

    Returns
    -------
    ndarray of shape (max(1, H // 2), max(1, W // 2), C), uint8

    Examples
    --------
    >>> img = np.zeros((4, 4, 1), np.uint8); img[:, 2:] = 80
    >>> downsample_half(img)[..., 0].tolist()
    [[10, 70], [10, 70]]
    """
    source = _Source(image)
    h, w = source.height, source.width
    probe = source.rows(0, 1)
    if probe.ndim != 3 or probe.dtype != np.uint8:
        raise ValueError(f"image must be uint8 of shape (H, W, C), got {probe.dtype} {probe.shape}")
    channels = probe.shape[2]
    oh, ow = max(1, h >> 1), max(1, w >> 1)
    out = np.empty((oh, ow, channels), np.uint8)
    xs = np.arange(ow)
    taps = [np.clip(2 * xs + d, 0, w - 1) for d in (-1, 0, 1, 2)]
    band = max(1, BAND_BYTES // max(1, w * channels * 2 * 12))  # ~12 uint16 rows of scratch per output row
    for y0 in range(0, oh, band):
        y1 = min(oh, y0 + band)
        r0, r1 = max(0, 2 * y0 - 1), min(h, 2 * y1 + 1)
        rows = source.rows(r0, r1).astype(np.uint16)
        ys = np.arange(y0, y1)
        idx = [np.clip(2 * ys + d, 0, h - 1) - r0 for d in (-1, 0, 1, 2)]
        vert = rows[idx[0]] + 3 * rows[idx[1]] + 3 * rows[idx[2]] + rows[idx[3]]
        del rows
        both = vert[:, taps[0]] + 3 * vert[:, taps[1]] + 3 * vert[:, taps[2]] + vert[:, taps[3]]
        out[y0:y1] = ((both + 32) >> 6).astype(np.uint8)
    return out


def _save_tile(tile: Image.Image, path: Path, quality: int) -> None:
    if tile.mode != "RGB":
        tile = tile.convert("RGB")
    tile.save(path, format="JPEG", quality=int(quality), subsampling=0, keep_rgb=True, optimize=True)


def write_pyramid(
    image,
    folder,
    name: str,
    *,
    tile_size: int = 256,
    overlap: int = 0,
    quality: int = 95,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Write ``image`` as the DeepZoom pyramid ``folder/name.dzi`` + ``folder/name_files/``.

    Parameters
    ----------
    image : ndarray of shape (H, W, 3), uint8, or PIL.Image.Image (RGB)
        The full-resolution plane.
    folder : str or Path
        Existing folder to write into (publish writes into a temporary folder).
    name : str
        Base name, e.g. ``"plane_0"``.
    tile_size : int, optional
        Tile side (256, as RelightLab).
    overlap : int, optional
        Pixels of overlap on sides that have a neighbour (0, as RelightLab).
    quality : int, optional
        JPEG quality of the tiles.
    progress : callable, optional
        Called as ``progress(done, total)`` after each tile.

    Returns
    -------
    Path
        The ``.dzi`` file.

    Examples
    --------
    >>> import tempfile
    >>> out = Path(tempfile.mkdtemp())
    >>> dzi = write_pyramid(np.zeros((300, 600, 3), np.uint8), out, "plane_0")
    >>> dzi.name, sorted(p.name for p in (out / "plane_0_files" / "2").iterdir())
    ('plane_0.dzi', ['0_0.jpg', '0_1.jpg', '1_0.jpg', '1_1.jpg', '2_0.jpg', '2_1.jpg'])
    """
    source = _Source(image)
    levels = deepzoom_levels(source.width, source.height, tile_size)
    if isinstance(overlap, bool) or int(overlap) != overlap or overlap < 0:
        raise ValueError(f"overlap must be a non-negative integer, got {overlap!r}")
    if isinstance(quality, bool) or int(quality) != quality or not 1 <= quality <= 100:
        raise ValueError(f"quality must be an integer in 1..100, got {quality!r}")
    folder = Path(folder)
    files = folder / f"{name}_files"
    total = sum(cols * rows for _, _, cols, rows in levels)
    done = 0
    for level in range(len(levels) - 1, -1, -1):
        w, h, cols, rows = levels[level]
        if (source.width, source.height) != (w, h):  # pragma: no cover - guarded by deepzoom_levels
            raise AssertionError(f"level {level} is {source.width}x{source.height}, expected {w}x{h}")
        target = files / str(level)
        target.mkdir(parents=True, exist_ok=True)
        for row in range(rows):
            for col in range(cols):
                x0, y0 = max(0, col * tile_size - overlap), max(0, row * tile_size - overlap)
                x1 = min(w, (col + 1) * tile_size + overlap)
                y1 = min(h, (row + 1) * tile_size + overlap)
                _save_tile(source.crop(x0, y0, x1, y1), target / f"{col}_{row}.jpg", quality)
                done += 1
                if progress is not None:
                    progress(done, total)
        if level:
            source = _Source(downsample_half(source.data))
    dzi = folder / f"{name}.dzi"
    dzi.write_text(format_dzi(levels[-1][0], levels[-1][1], tile_size=tile_size, overlap=overlap), encoding="utf-8")
    return dzi


def _decode(path) -> Image.Image:
    """Decode an image file (a path or a binary file object) with Pillow, RGB, EXIF orientation
    ignored (planes hold coefficients).

    Pillow holds RGB as 4 bytes per pixel; OpenCV would need two 3-byte copies while decoding,
    and a numpy copy of Pillow's image would add a third. The levels are read from Pillow's
    image band by band instead.
    """
    old = Image.MAX_IMAGE_PIXELS
    Image.MAX_IMAGE_PIXELS = None  # our own planes, whose size info.json announced
    try:
        image = Image.open(path)
    finally:
        Image.MAX_IMAGE_PIXELS = old
    image.load()
    return image if image.mode == "RGB" else image.convert("RGB")


def tile_image_file(
    path,
    folder,
    name: str | None = None,
    *,
    tile_size: int = 256,
    overlap: int = 0,
    quality: int = 95,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Decode the image file ``path`` and write it as a DeepZoom pyramid in ``folder``.

    The image is decoded once and used in place: the peak memory is about 1.8 times the plane's
    size at 3 bytes per pixel (Pillow's 4-byte pixels, the next level, and the bands of
    :func:`downsample_half`), whatever the plane's size.

    Parameters
    ----------
    path : str, Path or binary file object
        A plane (or normals) image; publish passes a file it opened without following links.
    folder : str or Path
        Where to write ``<name>.dzi`` and ``<name>_files/``.
    name : str, optional
        Base name; the file's stem by default (required for a file object).
    tile_size, overlap, quality, progress
        As :func:`write_pyramid`.

    Returns
    -------
    Path
        The ``.dzi`` file.

    Examples
    --------
    >>> import tempfile
    >>> tmp = Path(tempfile.mkdtemp())
    >>> Image.new("RGB", (300, 20)).save(tmp / "plane_0.jpg")
    >>> tile_image_file(tmp / "plane_0.jpg", tmp).name
    'plane_0.dzi'
    """
    if hasattr(path, "read"):
        if not name:
            raise ValueError("name is required when path is a file object")
    else:
        path = Path(path)
        name = name or path.stem
    return write_pyramid(
        _decode(path),
        folder,
        name,
        tile_size=tile_size,
        overlap=overlap,
        quality=quality,
        progress=progress,
    )
