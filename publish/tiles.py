"""DeepZoom pyramids for planes too large for one WebGL texture.

A plane ``plane_N.jpg`` becomes ``plane_N.dzi`` plus ``plane_N_files/<level>/<col>_<row>.jpg``.
The pyramid's geometry, its descriptor, its tiles (RGB 4:4:4 JPEGs holding coefficients, not
colours) and the writer fed by rows are :mod:`formats.deepzoom`'s, which the encoder uses too
(``rtiflow encode --tiles``); this module feeds that writer from a whole image in memory
(:func:`write_pyramid`) or from a plane image file decoded band by band
(:func:`tile_image_file`, :func:`formats.bands.read_bands`), so memory stays bounded whatever the
plane's size: a band, a tile row and a few rows per level.

Examples
--------
>>> import tempfile
>>> out = Path(tempfile.mkdtemp())
>>> write_pyramid(np.zeros((300, 513, 3), np.uint8), out, "plane_0").name
'plane_0.dzi'
>>> [lv[:2] for lv in deepzoom_levels(513, 300, 256)]
[(128, 75), (256, 150), (513, 300)]
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from PIL import Image

from formats.bands import read_bands
from formats.deepzoom import PyramidWriter, deepzoom_level_count, deepzoom_levels, format_dzi, halve_rows
from publish.errors import BundleCheckError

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
    band = max(1, BAND_BYTES // max(1, w * channels * 2 * 12))  # ~12 uint16 rows of scratch per output row
    for y0 in range(0, oh, band):
        y1 = min(oh, y0 + band)
        r0, r1 = max(0, 2 * y0 - 1), min(h, 2 * y1 + 1)
        out[y0:y1] = halve_rows(source.rows(r0, r1), r0, h, y0, y1)
    return out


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
    if source.rows(0, 1).shape[2:] != (3,):
        raise ValueError("image must be RGB (H, W, 3)")
    with PyramidWriter(folder, name, source.width, source.height, tile_size=tile_size, overlap=overlap,
                       quality=quality, progress=progress) as pyramid:
        step = max(1, BAND_BYTES // max(1, 3 * source.width))
        for r0 in range(0, source.height, step):
            pyramid.feed(np.ascontiguousarray(source.rows(r0, min(source.height, r0 + step))))
    return Path(folder) / f"{name}.dzi"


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

    The image is decoded band by band (:func:`formats.bands.read_bands`) straight into a
    :class:`formats.deepzoom.PyramidWriter`: the memory is a band, a tile row and a few rows per
    level, whatever the plane's size.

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
    width, height = _size(path)
    bands = [(r0, min(height, r0 + FEED_ROWS)) for r0 in range(0, height, FEED_ROWS)]
    with PyramidWriter(folder, name, width, height, tile_size=tile_size, overlap=overlap, quality=quality,
                       progress=progress) as pyramid:
        for rows in read_bands(path, bands, channels="rgb", error=BundleCheckError):
            if rows.dtype != np.uint8:
                raise BundleCheckError(f"{getattr(path, 'name', path)}: {rows.dtype} samples, a plane image is 8-bit")
            pyramid.feed(rows)
    return Path(folder) / f"{name}.dzi"


#: Rows of the image decoded at once while it is tiled.
FEED_ROWS = 256


def _size(path) -> tuple[int, int]:
    """The (width, height) of an image file or of an open one (read from its start, then rewound)."""
    old = Image.MAX_IMAGE_PIXELS
    Image.MAX_IMAGE_PIXELS = None  # our own planes, whose size info.json announced
    try:
        with Image.open(path) as image:
            size = image.size
    except (OSError, SyntaxError, ValueError) as exc:
        raise BundleCheckError(f"{getattr(path, 'name', path)}: cannot read the image ({exc})") from None
    finally:
        Image.MAX_IMAGE_PIXELS = old
        if hasattr(path, "seek"):
            path.seek(0)
    return size
