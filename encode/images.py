"""Reading the input images of an RTI stack and matching them to their lights.

Images are JPEG, PNG (8 or 16 bit) or TIFF (8, 16 bit or 32-bit float), colour or grey. The
encoder works in sRGB display units (0..255, as the viewers expect): 8-bit images are taken as
sRGB as stored, 16-bit and float images as linear (the output of ``rtiflow develop``) and are
converted with the sRGB curve. ``space="srgb"`` or ``"linear"`` overrides that guess. EXIF
orientation is ignored, as relight does: every image of a stack comes from the same camera pose.

A stack is one capture, so :func:`check_images` takes one size, one bit depth and one kind
from its headers, before anything is decoded: all colour, or all grey (a monochrome camera; its
frames are promoted to RGB). A grey frame among colour ones is a wrong file — a preview, a
channel exported alone — and is refused by name, as a frame of another size is. An alpha
channel is dropped (RTI has no transparency; exporters add an opaque one), so RGBA and RGB mix.
Every header is also held to the pixel limit (:func:`formats.images.check_pixels`).

Examples
--------
>>> import tempfile, pathlib, numpy as np, cv2
>>> folder = pathlib.Path(tempfile.mkdtemp())
>>> _ = cv2.imwrite(str(folder / "a.png"), np.full((2, 3, 3), 65535, np.uint16))
>>> probe_image(folder / "a.png")
ImageHeader(width=3, height=2, bits=16)
>>> read_image(folder / "a.png")[0, 0].tolist()
[255.0, 255.0, 255.0]
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from encode.errors import InputError
from formats.colour import srgb_decode, srgb_encode
from formats.bands import read_bands
from formats.images import check_pixels, full_scale, read_header
from formats.images import read_image as read_image_file

__all__ = [
    "IMAGE_SUFFIXES",
    "ImageHeader",
    "MatchedInputs",
    "probe_image",
    "check_images",
    "read_image",
    "read_image_uint8",
    "read_bands_uint8",
    "list_images",
    "match_images",
]

#: File name endings read as images (case-insensitive).
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff")

SPACES = ("auto", "srgb", "linear")
PROFILES = ("sRGB", "RGB")


@dataclass(frozen=True)
class ImageHeader:
    """What a stack's headers say: size and bits per sample (8, 16 or 32 for float)."""

    width: int
    height: int
    bits: int


def probe_image(path) -> ImageHeader:
    """Read an image's size and bit depth from its header (:func:`formats.images.read_header`).

    Raises
    ------
    InputError
        The file is missing, empty, not a JPEG, PNG or TIFF, or its header is broken or does not
        say the size.
    """
    path = Path(path)
    header = read_header(path, error=InputError)
    if header is None:
        raise InputError(f"{path}: not a JPEG, PNG or TIFF image, or its header does not say the image size")
    return ImageHeader(header.width, header.height, header.bits)


def _decode(path: Path, *, bgr: bool = False) -> np.ndarray:
    """Decode a file to an RGB (or BGR) array (H, W, 3) of its stored dtype (uint8, uint16, float32)."""
    return read_image_file(path, channels="bgr" if bgr else "rgb", error=InputError)


def check_images(paths) -> ImageHeader:
    """Check every image's header: under the pixel limit, and one size, bit depth and kind.

    Nothing is decoded: the headers alone decide (:func:`formats.images.read_header`, which no
    decompression-bomb check of Pillow's stands in front of), so a stack with one bad frame
    fails at once, naming it.

    Parameters
    ----------
    paths : sequence of path-like
        The stack's images.

    Returns
    -------
    ImageHeader
        The common size and bit depth.

    Raises
    ------
    InputError
        Naming the first file that is missing, unreadable, claims more pixels than
        :func:`formats.images.max_pixels`, or differs from the first image in size, bit depth
        or kind (grey against colour).

    Examples
    --------
    >>> import tempfile, pathlib, numpy as np, cv2
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> _ = cv2.imwrite(str(folder / "a.png"), np.zeros((2, 3, 3), np.uint8))
    >>> _ = cv2.imwrite(str(folder / "b.png"), np.zeros((2, 3), np.uint8))
    >>> check_images([folder / "a.png", folder / "a.png"])
    ImageHeader(width=3, height=2, bits=8)
    >>> check_images([folder / "a.png", folder / "b.png"])  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    encode.errors.InputError: .../b.png: grey image but a.png is colour; all images must be colour, or all grey
    """
    paths = [Path(p) for p in paths]
    if not paths:
        raise InputError("no input images")
    first = None
    for path in paths:
        header = read_header(path, error=InputError)
        if header is None:
            raise InputError(f"{path}: not a JPEG, PNG or TIFF image, or its header does not say the "
                             "image size (BigTIFF, a JPEG with its height in a DNL marker)")
        check_pixels(header.width, header.height, path, error=InputError)
        if first is None:
            first = header
            continue
        if (header.width, header.height) != (first.width, first.height):
            raise InputError(
                f"{path}: image is {header.width}x{header.height} but {paths[0].name} is "
                f"{first.width}x{first.height}; all images must have the same size"
            )
        if header.bits != first.bits:
            raise InputError(
                f"{path}: {_depth(header.bits)} image but {paths[0].name} is {_depth(first.bits)}; "
                "all images must have the same bit depth"
            )
        if header.grey != first.grey:
            kind = lambda h: "grey" if h.grey else "colour"  # noqa: E731
            raise InputError(
                f"{path}: {kind(header)} image but {paths[0].name} is {kind(first)}; all images must be "
                "colour, or all grey"
            )
    return ImageHeader(first.width, first.height, first.bits)


def _depth(bits: int) -> str:
    return "32-bit float" if bits == 32 else f"{bits}-bit"


def _is_linear(dtype, space: str) -> bool:
    if space == "auto":
        return dtype != np.uint8
    return space == "linear"


def _check_options(space: str, profile: str = "sRGB") -> None:
    if space not in SPACES:
        raise ValueError(f"space must be one of {SPACES}, got {space!r}")
    if profile not in PROFILES:
        raise ValueError(f"profile must be one of {PROFILES}, got {profile!r}")


def read_image(path, *, space: str = "auto") -> np.ndarray:
    """Read an image as float32 sRGB display values in 0..255.

    Parameters
    ----------
    path : path-like
        A JPEG, PNG or TIFF file.
    space : {"auto", "srgb", "linear"}, optional
        How the stored values are encoded. ``"auto"``: 8-bit is sRGB, 16-bit and float are linear.

    Returns
    -------
    ndarray of shape (H, W, 3), float32

    Raises
    ------
    InputError
        If the file is missing or cannot be decoded.

    Examples
    --------
    >>> import tempfile, pathlib, numpy as np, cv2
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "grey.png"
    >>> _ = cv2.imwrite(str(path), np.full((1, 2), 128, np.uint8))
    >>> read_image(path).shape, round(float(read_image(path, space="linear")[0, 0, 0]), 2)
    ((1, 2, 3), 187.84)
    """
    _check_options(space)
    path = Path(path)
    image = _decode(path)
    values = image.astype(np.float64) / full_scale(image.dtype)
    if _is_linear(image.dtype, space):
        values = srgb_encode(values)
    return (values * 255.0).astype(np.float32)


def _lut(bits: int, linear_in: bool, profile: str) -> np.ndarray | None:
    """Return a table from stored integer values to output uint8 values, or None for identity."""
    top = 255 if bits == 8 else 65535
    x = np.arange(top + 1, dtype=np.float64) / top
    if profile == "sRGB" and linear_in:
        x = srgb_encode(x)
    elif profile == "RGB" and not linear_in:
        x = srgb_decode(x)
    elif bits == 8:
        return None
    return np.round(x * 255).astype(np.uint8)


def read_image_uint8(path, *, space: str = "auto", profile: str = "sRGB", bgr: bool = False) -> np.ndarray:
    """Read an image as uint8 RGB in the encoder's working space (the stack's storage).

    Parameters
    ----------
    path : path-like
        A JPEG, PNG or TIFF file.
    space : {"auto", "srgb", "linear"}, optional
        How the stored values are encoded (see :func:`read_image`).
    profile : {"sRGB", "RGB"}, optional
        The working space: sRGB display values (default) or linear RGB (relight-cli's default,
        ``colorprofile: "RGB"``).
    bgr : bool, optional
        Return the channels in OpenCV's B, G, R order (saves a colour conversion pass).

    Returns
    -------
    ndarray of shape (H, W, 3), uint8

    Examples
    --------
    >>> import tempfile, pathlib, numpy as np, cv2
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "lin.tif"
    >>> _ = cv2.imwrite(str(path), np.full((1, 1, 3), 13107, np.uint16))
    >>> read_image_uint8(path)[0, 0].tolist(), read_image_uint8(path, profile="RGB")[0, 0].tolist()
    ([124, 124, 124], [51, 51, 51])
    """
    _check_options(space, profile)
    path = Path(path)
    image = _decode(path, bgr=bgr)
    return _to_uint8(image, _is_linear(image.dtype, space), profile)


def _to_uint8(image: np.ndarray, linear_in: bool, profile: str) -> np.ndarray:
    """Stored samples (uint8, uint16 or float32) to the working space's uint8."""
    if image.dtype == np.float32:
        out = np.empty(image.shape, np.uint8)
        for r0 in range(0, image.shape[0], 256):
            band = np.clip(image[r0 : r0 + 256], 0.0, 1.0)
            if profile == "sRGB" and linear_in:
                band = srgb_encode(band)
            elif profile == "RGB" and not linear_in:
                band = srgb_decode(band)
            out[r0 : r0 + 256] = np.round(band * 255)
        return out
    table = _lut(8 if image.dtype == np.uint8 else 16, linear_in, profile)
    return image if table is None else table[image]


def read_bands_uint8(path, bands, *, space: str = "auto", profile: str = "sRGB", bgr: bool = False, size=None):
    """Yield the bands of rows of an image as :func:`read_image_uint8` gives them, one at a time.

    The image is decoded band by band (:func:`formats.bands.read_bands`), so the memory is one
    band's, whatever the image's size; the values are those of :func:`read_image_uint8`.

    Parameters
    ----------
    path : path-like
    bands : sequence of (r0, r1)
        Row ranges that tile the image from the top.
    space, profile, bgr
        As :func:`read_image_uint8`.
    size : (int, int), optional
        The (width, height) the image must decode to, else an :class:`InputError`.

    Yields
    ------
    ndarray of shape (r1 - r0, W, 3), uint8

    Examples
    --------
    >>> import tempfile, pathlib, numpy as np, cv2
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "lin.tif"
    >>> _ = cv2.imwrite(str(path), np.full((3, 2, 3), 13107, np.uint16))
    >>> [b[0, 0].tolist() for b in read_bands_uint8(path, [(0, 1), (1, 3)])]
    [[124, 124, 124], [124, 124, 124]]
    """
    _check_options(space, profile)
    for rows in read_bands(path, bands, channels="bgr" if bgr else "rgb", size=size, error=InputError):
        yield _to_uint8(rows, _is_linear(rows.dtype, space), profile)


def list_images(folder) -> list[Path]:
    """Return the image files directly inside ``folder``, sorted by name ignoring case.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> for name in ("b.JPG", "A.png", "notes.txt", ".hidden.jpg"):
    ...     _ = (folder / name).write_bytes(b"")
    >>> [p.name for p in list_images(folder)]
    ['A.png', 'b.JPG']
    """
    folder = Path(folder)
    files = [
        p
        for p in folder.iterdir()
        if p.suffix.lower() in IMAGE_SUFFIXES and not p.name.startswith(".") and p.is_file()
    ]
    return sorted(files, key=lambda p: (p.name.lower(), p.name))


@dataclass(frozen=True)
class MatchedInputs:
    """Images matched to their lights.

    Attributes
    ----------
    paths : tuple of Path
        One image per light, in light order.
    lights : ndarray of shape (N, 3)
        Unit light directions.
    note : str or None
        Set when the images were matched by sorted order because the names did not resolve.
    """

    paths: tuple[Path, ...]
    lights: np.ndarray
    note: str | None = None


def _resolve(folder: Path, name: str, by_lower: dict[str, Path]) -> Path | None:
    name = name.replace("\\", "/").strip()
    candidate = folder / name
    if name and not name.startswith("/") and candidate.is_file():
        return candidate
    base = name.rsplit("/", 1)[-1]
    if base and (folder / base).is_file():
        return folder / base
    return by_lower.get(base.lower())


def match_images(folder, names, vectors, *, source: str = "the .lp file") -> MatchedInputs:
    """Match the names of a light file to the images of a folder.

    Names resolve as a path relative to ``folder``, else by their last component, else by that
    component ignoring case. When every name resolves the light file decides the order; when no
    name resolves, the folder's images are taken in sorted name order (relight's only rule) and
    ``note`` says so. Images the light file does not name are left out, and ``note`` names them
    (a calibration leaves out the frames without a usable highlight).

    Parameters
    ----------
    folder : path-like
        The input folder.
    names : sequence of str
        Image names from the light file, one per light.
    vectors : array_like of shape (N, 3)
        Light vectors (need not be unit length).
    source : str, optional
        The light file's name, used in messages.

    Returns
    -------
    MatchedInputs

    Raises
    ------
    InputError
        A zero or non-finite vector, a name that does not resolve while others do, two names for
        one file, or (when no name resolves) a number of images that differs from the number of
        lights.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> for name in ("IMG_2.jpg", "IMG_1.jpg"):
    ...     _ = (folder / name).write_bytes(b"")
    >>> m = match_images(folder, ["img_2.JPG", "IMG_1.jpg"], [[0, 0, 2], [0, 1, 1]])
    >>> [p.name for p in m.paths], m.lights[0].tolist(), m.note
    (['IMG_2.jpg', 'IMG_1.jpg'], [0.0, 0.0, 1.0], None)
    >>> match_images(folder, ["a.jpg", "b.jpg"], [[0, 0, 1], [0, 1, 1]]).note[:40]
    'light names in the .lp file match no ima'
    """
    folder = Path(folder)
    names = [str(n) for n in names]
    vectors = np.asarray(vectors, dtype=np.float64)
    if vectors.shape != (len(names), 3):
        raise ValueError(f"vectors must have shape ({len(names)}, 3), got {vectors.shape}")
    if not folder.is_dir():
        raise InputError(f"{folder}: input folder not found")
    norms = np.linalg.norm(vectors, axis=1)
    for i, (name, norm) in enumerate(zip(names, norms)):
        if not np.isfinite(norm) or norm < 1e-6:
            raise InputError(f"{source}: light {i + 1} ({name}) is a zero or invalid vector")
    lights = vectors / norms[:, None]
    images = list_images(folder)
    by_lower = {p.name.lower(): p for p in images}
    resolved = [_resolve(folder, name, by_lower) for name in names]
    if not any(resolved):
        if not images:
            raise InputError(f"{folder}: no images (JPEG, PNG or TIFF) in the input folder")
        if len(images) != len(names):
            raise InputError(
                f"{source}: lists {len(names)} lights but {folder} holds {len(images)} images "
                "(and the names do not match the files)"
            )
        note = (
            f"light names in {source} match no image in {folder}; images matched to lights in "
            f"sorted name order ({images[0].name} ... {images[-1].name})"
        )
        return MatchedInputs(tuple(images), lights, note)
    for name, path in zip(names, resolved):
        if path is None:
            raise InputError(f"{folder / name}: image listed in {source} not found")
    seen: dict[Path, str] = {}
    for name, path in zip(names, resolved):
        key = path.resolve()
        if key in seen:
            raise InputError(f"{source}: {seen[key]!r} and {name!r} name the same image {path}")
        seen[key] = name
    extra = [p for p in images if p.resolve() not in seen]
    note = None
    if extra:  # a calibration leaves out the frames without a usable highlight
        listed = ", ".join(p.name for p in extra[:3]) + (" ..." if len(extra) > 3 else "")
        note = (f"{len(extra)} of the {len(images)} images of {folder} are not in {source} and are "
                f"left out: {listed}")
    return MatchedInputs(tuple(resolved), lights, note)
