"""Writing real DNG files (pidng) and checking TIFF/DNG files for completeness.

:func:`encode_dng` turns a Bayer mosaic into the bytes of an uncompressed DNG (CFA, black and
white levels, an as-shot neutral white balance, camera make and model) that rawpy/LibRaw reads
back bit for bit. :func:`tiff_complete` reads only a TIFF's header and first IFD and says
whether every strip or tile the file points to is really there: a cheap test for a file that a
camera or a card reader has not finished writing.

pidng is imported when a DNG is written (it is needed by the simulated camera only).

Examples
--------
>>> import numpy as np
>>> mosaic = np.full((8, 12), 1000, np.uint16)
>>> data = encode_dng(mosaic, black=256, white=4095, neutral=(0.5, 1.0, 0.8))
>>> data[:4], tiff_complete(data), tiff_complete(data[:-10])
(b'II*\\x00', True, False)
"""

from __future__ import annotations

import struct
from fractions import Fraction

import numpy as np

__all__ = ["encode_dng", "mosaic_rggb", "tiff_complete"]


def mosaic_rggb(rgb: np.ndarray) -> np.ndarray:
    """Return the RGGB Bayer mosaic ``(H, W)`` of an ``(H, W, 3)`` image (H and W even).

    Examples
    --------
    >>> import numpy as np
    >>> rgb = np.zeros((2, 2, 3)); rgb[..., 0], rgb[..., 1], rgb[..., 2] = 1, 2, 3
    >>> mosaic_rggb(rgb).tolist()
    [[1.0, 2.0], [2.0, 3.0]]
    """
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.shape[0] % 2 or rgb.shape[1] % 2:
        raise ValueError(f"rgb must have shape (H, W, 3) with H and W even, got {rgb.shape}")
    out = np.empty(rgb.shape[:2], rgb.dtype)
    out[0::2, 0::2] = rgb[0::2, 0::2, 0]
    out[0::2, 1::2] = rgb[0::2, 1::2, 1]
    out[1::2, 0::2] = rgb[1::2, 0::2, 1]
    out[1::2, 1::2] = rgb[1::2, 1::2, 2]
    return out


def _rational(value: float) -> list[int]:
    f = Fraction(float(value)).limit_denominator(10000)
    return [f.numerator, f.denominator]


def encode_dng(mosaic: np.ndarray, *, black: int, white: int, neutral=(1.0, 1.0, 1.0),
               make: str = "rtiflow", model: str = "SimCam", exposure_s: float = 0.01,
               description: str = "") -> bytes:
    """Return the bytes of an uncompressed 16-bit RGGB DNG holding ``mosaic``.

    Parameters
    ----------
    mosaic : ndarray of shape (H, W), uint16
        Raw values, RGGB pattern, ``black <= value <= white``.
    black, white : int
        Black and white levels.
    neutral : sequence of 3 float
        AsShotNeutral: the camera's raw response to a neutral (white) object; LibRaw's camera
        white balance is its inverse.
    make, model : str
        Camera identity written to the file.
    exposure_s : float
        Exposure time tag.
    description : str
        ImageDescription tag (the simulated camera writes its shot number there).
    """
    from pidng.core import RAW2DNG
    from pidng.defs import CFAPattern, DNGVersion, Orientation, PhotometricInterpretation
    from pidng.dng import DNGTags, Tag

    mosaic = np.asarray(mosaic)
    if mosaic.ndim != 2 or mosaic.dtype != np.uint16:
        raise ValueError(f"mosaic must be a 2-D uint16 array, got {mosaic.dtype} {mosaic.shape}")
    if not 0 <= black < white <= 65535:
        raise ValueError(f"need 0 <= black < white <= 65535, got black={black} white={white}")
    if len(neutral) != 3 or min(neutral) <= 0:
        raise ValueError(f"neutral must be 3 positive numbers, got {neutral}")
    height, width = mosaic.shape
    tags = DNGTags()
    tags.set(Tag.ImageWidth, width)
    tags.set(Tag.ImageLength, height)
    tags.set(Tag.TileWidth, width)  # pidng 4.0.9 stores one tile: keep the Tile tags
    tags.set(Tag.TileLength, height)
    tags.set(Tag.Orientation, Orientation.Horizontal)
    tags.set(Tag.PhotometricInterpretation, PhotometricInterpretation.Color_Filter_Array)
    tags.set(Tag.SamplesPerPixel, 1)
    tags.set(Tag.BitsPerSample, 16)
    tags.set(Tag.CFARepeatPatternDim, [2, 2])
    tags.set(Tag.CFAPattern, CFAPattern.RGGB)
    tags.set(Tag.BlackLevel, int(black))
    tags.set(Tag.WhiteLevel, int(white))
    tags.set(Tag.ColorMatrix1, [[1, 1], [0, 1], [0, 1], [0, 1], [1, 1], [0, 1], [0, 1], [0, 1], [1, 1]])
    tags.set(Tag.CalibrationIlluminant1, 21)  # D65
    tags.set(Tag.AsShotNeutral, [_rational(v) for v in neutral])
    tags.set(Tag.BaselineExposure, [[0, 1]])
    tags.set(Tag.Make, make)
    tags.set(Tag.Model, model)
    tags.set(Tag.UniqueCameraModel, f"{make} {model}")
    tags.set(Tag.ExposureTime, [_rational(exposure_s)])
    if description:
        tags.set(Tag.ImageDescription, description)
    tags.set(Tag.DNGVersion, DNGVersion.V1_4)
    tags.set(Tag.DNGBackwardVersion, DNGVersion.V1_2)
    writer = RAW2DNG()
    writer.options(tags, path="", compress=False)
    return bytes(writer.convert(np.ascontiguousarray(mosaic)))


_TYPE_SIZES = {1: 1, 2: 1, 3: 2, 4: 4, 5: 8, 6: 1, 7: 1, 8: 2, 9: 4, 10: 8, 11: 4, 12: 8, 16: 8}


def tiff_complete(data: bytes | memoryview) -> bool:
    """Return True if ``data`` is a TIFF/DNG whose first IFD's strips or tiles all fit in it.

    Only classic TIFF (``II*\\0`` / ``MM\\0*``) is understood; anything else returns False.
    """
    data = memoryview(data)
    if len(data) < 8 or bytes(data[:4]) not in (b"II*\x00", b"MM\x00*"):
        return False
    end = "<" if bytes(data[:2]) == b"II" else ">"
    try:
        (ifd,) = struct.unpack_from(end + "I", data, 4)
        (count,) = struct.unpack_from(end + "H", data, ifd)
        entries = {}
        for i in range(count):
            tag, typ, n, raw = struct.unpack_from(end + "HHI4s", data, ifd + 2 + 12 * i)
            size = _TYPE_SIZES.get(typ, 1) * n
            if size <= 4:
                blob = raw
            else:
                (off,) = struct.unpack(end + "I", raw)
                if off + size > len(data):
                    return False
                blob = bytes(data[off:off + size])
            if tag in (273, 279, 324, 325) and typ in (3, 4):
                fmt = end + ("H" if typ == 3 else "I") * n
                entries[tag] = struct.unpack(fmt, blob[:size])
    except struct.error:
        return False
    for offsets_tag, counts_tag in ((273, 279), (324, 325)):
        if offsets_tag in entries:
            offsets, counts = entries[offsets_tag], entries.get(counts_tag, ())
            if len(offsets) != len(counts):
                return False
            return all(o + c <= len(data) for o, c in zip(offsets, counts))
    return False
