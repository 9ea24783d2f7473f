"""Plane image codecs: one plane image to JPEG, WebP or AVIF bytes, and back to pixels.

A bundle's ``format`` (:data:`formats.bundle.PLANE_FORMATS`) says how its coefficient planes
are stored. ``jpg`` is relight's layout, three planes per RGB JPEG, coded 4:4:4 with no ICC
profile and no EXIF (and, for PCA bundles, no YCbCr conversion: Adobe transform 0). ``webp``
and ``avif`` hold one plane per greyscale image: AVIF codes it as 4:0:0 luma at full range, so
decoding gives the luma values themselves; lossy WebP has no greyscale mode and codes it as
4:2:0 video-range YUV with flat chroma (Pillow's ``quality`` 0..100, ``method`` 6).

Measured on RealRTI items 3, 7 and 10 (BILINEAR 12, the same planes coded to the same rendered
error, from half to four times the rate control's default budget), AVIF planes need 0.75 times
JPEG's bytes and WebP 1.00-1.19 times (``benchmarks/results/encode_codecs.md``).

Examples
--------
>>> plane = np.tile(np.arange(64, dtype=np.uint8), (16, 1))
>>> rgb = np.repeat(plane[..., None], 3, axis=2)
>>> decode_plane_image(encode_plane_image(rgb, "jpg", 90), "jpg", 3).shape
(16, 64, 3)
>>> for fmt in ("webp", "avif"):
...     back = decode_plane_image(encode_plane_image(plane[..., None], fmt, 90), fmt, 1)
...     print(fmt, back.shape, int(np.abs(back[..., 0].astype(int) - plane).max()) <= 3)
webp (16, 64, 1) True
avif (16, 64, 1) True
"""

from __future__ import annotations

import io

import numpy as np
from PIL import Image, ImageFile

from formats.bundle import MONO_FORMATS, PLANE_FORMATS

__all__ = [
    "QUALITIES",
    "AVIF_SPEED",
    "encode_plane_image",
    "write_plane_image",
    "decode_plane_image",
]

#: The qualities the rate control may give a plane image, per format (each codec's own scale).
#: WebP and AVIF planes reach the default budget only near their top qualities, so their steps
#: are finer there; they are fewer, as each costs a full encode of the measured sample (an AVIF
#: one about 30 times a JPEG one).
QUALITIES = {
    "jpg": (20, 30, 40, 50, 60, 70, 80, 85, 90, 95),
    "webp": (30, 50, 65, 75, 85, 90, 95, 100),
    "avif": (30, 50, 65, 75, 85, 90, 95, 99),
}
#: libaom's speed for AVIF planes (0 slowest .. 10). 6 is libavif's default: on item 3, speed 3
#: saves another 2 % of the bytes at 9 times the time, speed 9 costs 6 % more bytes at a sixth.
AVIF_SPEED = 6


def _save(target, pixels: np.ndarray, fmt: str, quality: int, *, keep_rgb: bool,
          rgbx: np.ndarray | None = None) -> None:
    height, width = pixels.shape[:2]
    quality = int(quality)
    if fmt == "jpg":
        # keep_rgb: store R, G, B as they are (Adobe transform 0) instead of converting to
        # YCbCr; subsampling=0: 4:4:4. No icc_profile and no exif are passed, so none are written.
        # With optimize=True Pillow buffers the whole JPEG, sized 2·W·H for q ≥ 95: too small
        # for a detailed 4:4:4 plane ("broken data stream"). Its buffer is at least MAXBLOCK, so
        # raise that (only ever upwards, which keeps concurrent saves safe).
        # The plane is copied once, into Pillow's own 4-byte pixel layout (RGBX), which Pillow
        # then uses in place: the same JPEG bytes as an RGB image, with one copy instead of two.
        # ``rgbx``, a (H, W, 4) uint8 buffer, is reused if given (faulting in fresh pages costs
        # more than the copy).
        ImageFile.MAXBLOCK = max(ImageFile.MAXBLOCK, 3 * width * height + 65536)
        if rgbx is None or rgbx.shape != (height, width, 4) or rgbx.dtype != np.uint8:
            rgbx = np.empty((height, width, 4), np.uint8)
        rgbx[..., :3] = pixels
        image = Image.frombuffer("RGBX", (width, height), rgbx, "raw", "RGBX", 0, 1)
        image.save(target, format="JPEG", quality=quality, subsampling=0, optimize=True, keep_rgb=keep_rgb)
        return
    grey = Image.fromarray(np.ascontiguousarray(pixels.reshape(height, width)), "L")
    if fmt == "avif":
        grey.save(target, format="AVIF", quality=quality, subsampling="4:0:0", speed=AVIF_SPEED, range="full")
    else:
        grey.save(target, format="WEBP", quality=quality, method=6)


def _check(pixels: np.ndarray, fmt: str) -> None:
    if fmt not in PLANE_FORMATS:
        raise ValueError(f"unknown plane format {fmt!r} (expected one of {', '.join(PLANE_FORMATS)})")
    want = 1 if fmt in MONO_FORMATS else 3
    if pixels.dtype != np.uint8 or pixels.ndim != 3 or pixels.shape[2] != want:
        raise ValueError(f"a {fmt} plane image is (H, W, {want}) uint8, got {pixels.dtype} {pixels.shape}")


def encode_plane_image(pixels: np.ndarray, fmt: str, quality: int, *, keep_rgb: bool = True) -> bytes:
    """Return the bytes of one plane image as the bundle writer codes it.

    Parameters
    ----------
    pixels : ndarray of shape (H, W, 3) for ``jpg``, (H, W, 1) for ``webp``/``avif``, uint8
    fmt : str
        ``"jpg"``, ``"webp"`` or ``"avif"``.
    quality : int
        The codec's quality, 1..100.
    keep_rgb : bool
        JPEG only: store R, G, B as they are instead of as YCbCr.
    """
    _check(pixels, fmt)
    buffer = io.BytesIO()
    _save(buffer, pixels, fmt, quality, keep_rgb=keep_rgb)
    return buffer.getvalue()


def write_plane_image(path, pixels: np.ndarray, fmt: str, quality: int, *, keep_rgb: bool = True,
                      rgbx: np.ndarray | None = None) -> None:
    """Write one plane image to ``path`` (:func:`encode_plane_image`'s bytes).

    ``rgbx``, an (H, W, 4) uint8 scratch buffer, saves a JPEG writer an allocation per plane.
    """
    _check(pixels, fmt)
    _save(path, pixels, fmt, quality, keep_rgb=keep_rgb, rgbx=rgbx)


def decode_plane_image(source, fmt: str, channels: int) -> np.ndarray:
    """Decode a plane image (a path or bytes) to (H, W, ``channels``) uint8, no colour conversion.

    A greyscale WebP decodes to equal R, G and B; its R is taken, as the viewer samples it.
    """
    with Image.open(io.BytesIO(source) if isinstance(source, (bytes, bytearray)) else source) as image:
        image.load()
        if channels == 1:
            grey = image if image.mode == "L" else image.convert("RGB").getchannel("R")
            return np.asarray(grey, dtype=np.uint8)[..., None]
        return np.asarray(image.convert("RGB") if image.mode != "RGB" else image, dtype=np.uint8)


#: Plane images above this many pixels are written as JPEG strips (:func:`write_jpeg_strips`).
STRIP_PIXELS = 4 << 20
#: Rows of one strip: a multiple of 64, eight 8-row MCU rows, so restart numbers line up.
STRIP_ROWS = 256


def _segments(data: bytes) -> tuple[int, int]:
    """Where a baseline JPEG's SOF0 segment and its entropy-coded data start (byte offsets)."""
    at, sof = 2, -1
    while True:
        if data[at] != 0xFF:
            raise ValueError("not a JPEG marker sequence")
        marker, length = data[at + 1], int.from_bytes(data[at + 2 : at + 4], "big")
        if marker == 0xC0:
            sof = at
        if marker == 0xDA:
            return sof, at + 2 + length
        at += 2 + length


def write_jpeg_strips(path, read_rows, height: int, width: int, quality: int, *, keep_rgb: bool = True) -> None:
    """Write an (H, W, 3) plane image as one baseline JPEG, coded strip by strip.

    libjpeg's optimised Huffman tables need every DCT coefficient of the image at once (6 bytes a
    pixel, more than the plane itself), so a large plane is coded here instead with libjpeg's
    standard tables and a restart marker after every row of 8×8 blocks: each strip of
    :data:`STRIP_ROWS` rows is an independent JPEG, and their entropy-coded data, joined with the
    restart marker that falls between them, is the whole image's. The quantised coefficients are
    those of :func:`write_plane_image`, so the decoded pixels are identical; the file is about
    1 % larger (the standard tables; RealRTI planes, quality 90).

    Parameters
    ----------
    path : path-like
        The ``.jpg`` to write.
    read_rows : callable(r0, r1) -> ndarray of shape (r1 - r0, W, 3), uint8
        The plane image's rows.
    height, width : int
    quality : int
    keep_rgb : bool
        Store R, G, B as they are (Adobe transform 0) instead of as YCbCr.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> plane = np.tile(np.arange(300, dtype=np.uint8)[:, None, None], (1, 64, 3))
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "p.jpg"
    >>> write_jpeg_strips(path, lambda r0, r1: plane[r0:r1], 300, 64, 90)
    >>> whole = decode_plane_image(encode_plane_image(plane, "jpg", 90), "jpg", 3)
    >>> bool((decode_plane_image(path, "jpg", 3) == whole).all())
    True
    """
    rgbx = np.empty((min(STRIP_ROWS, height), width, 4), np.uint8)
    with open(path, "wb") as out:
        for r0 in range(0, height, STRIP_ROWS):
            r1 = min(height, r0 + STRIP_ROWS)
            strip = rgbx[: r1 - r0]
            strip[..., :3] = read_rows(r0, r1)
            buffer = io.BytesIO()
            image = Image.frombuffer("RGBX", (width, r1 - r0), strip, "raw", "RGBX", 0, 1)
            image.save(buffer, format="JPEG", quality=int(quality), subsampling=0, optimize=False,
                       keep_rgb=keep_rgb, restart_marker_rows=1)
            data = buffer.getvalue()
            sof, scan = _segments(data)
            if r0 == 0:
                head = bytearray(data[:scan])
                head[sof + 5 : sof + 7] = int(height).to_bytes(2, "big")
                out.write(head)
            else:
                out.write(b"\xff\xd7")  # the restart marker after the previous strip's last block row
            out.write(data[scan:-2])  # the entropy-coded data, without the end-of-image marker
        out.write(b"\xff\xd9")
