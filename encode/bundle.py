"""Reading and writing relight-format web bundles (``info.json`` + ``plane_N.jpg``, or WebP/AVIF planes).

The writer follows relight's current layout (reference ``relight-format.md`` §1): the basis inline
in ``info.json``, one ``materials`` entry with per-plane ``scale``/``bias`` (and ``range`` for the
PCA types), keys in relight's order, and coefficient planes three per JPEG, never chroma-subsampled
and with no ICC profile and no EXIF. Planes whose three channels are independent coefficients
(mrgb, mycc, lrgb) are stored as RGB JPEGs (Adobe transform 0); planes whose channels are the R, G
and B of one term (colorspace ``rgb``: ptm, hsh) are stored as YCbCr 4:4:4, as relight does: the
channels are strongly correlated there, and the colour transform makes them about half the size.
A bundle whose ``format`` is ``webp`` or ``avif`` holds one greyscale image per plane instead
(:func:`formats.bundle.plane_images`, :mod:`encode.codecs`); only rtiflow's viewer reads those.
Writing is atomic: the bundle is built in a temporary folder beside the target and renamed into place.

The reader takes any relight bundle, including the reference tool's older ones (one shared
``scale``, ``sigma`` on every type, no ``quality``/``colorprofile``, the basis in
``materials.bin``).

Examples
--------
>>> import tempfile, pathlib
>>> import numpy as np
>>> info = BundleInfo(type="ptm", colorspace="rgb", width=4, height=2, nplanes=9,
...                   scale=np.ones(9), bias=np.zeros(9), lights=np.array([[0.0, 0.0, 1.0]]))
>>> planes = np.full((2, 4, 9), 128, np.uint8)
>>> out = write_bundle(pathlib.Path(tempfile.mkdtemp()) / "coin", Bundle(info, planes))
>>> sorted(p.name for p in out.iterdir())
['info.json', 'plane_0.jpg', 'plane_1.jpg', 'plane_2.jpg']
>>> back = read_bundle(out)
>>> back.info.type, back.planes.shape, int(back.planes[0, 0, 0])
('ptm', (2, 4, 9), 128)
"""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from encode.codecs import STRIP_PIXELS, STRIP_ROWS, decode_plane_image, write_jpeg_strips, write_plane_image
from encode.errors import BundleError
from formats.bundle import NORMALS_FILE, PCA_TYPES, TYPES, Bundle, BundleInfo, check_info, check_planes, jpeg_count
from formats.deepzoom import PyramidWriter
from formats.durable import staged_folder
from formats.images import read_header, read_image
from formats.info_json import bundle_folder, format_info, parse_info
from formats.info_json import read_info as formats_read_info

__all__ = [
    "BundleInfo",
    "Bundle",
    "write_bundle",
    "read_bundle",
    "read_info",
    "jpeg_count",
    "format_info",
    "parse_info",
    "TYPES",
    "PCA_TYPES",
]


#: Memory the plane writer may use at once. Each JPEG being written holds its RGBX copy (4 bytes
#: a pixel) and libjpeg's whole-image DCT coefficients for the optimised Huffman tables (6 bytes
#: a pixel), plus its output: two are written at once only while both fit.
WRITER_MEMORY = 256 << 20
_BYTES_PER_PIXEL = 10.5


def writer_threads(width: int, height: int) -> int:
    """Return how many plane JPEGs of ``width`` × ``height`` :func:`write_bundle` writes at once.

    Examples
    --------
    >>> writer_threads(2048, 2048), writer_threads(4096, 4096)
    (2, 1)
    """
    return 2 if 2 * _BYTES_PER_PIXEL * width * height <= WRITER_MEMORY else 1


def write_bundle(path, bundle: Bundle, *, overwrite: bool = False, tile_size: int | None = None) -> Path:
    """Write ``bundle`` to the folder ``path`` atomically and return the folder.

    The files are written into a temporary folder beside ``path`` and renamed into place, so a
    failure never leaves a partial bundle; an existing folder is replaced only with
    ``overwrite=True`` (and then only once the new bundle is complete).

    Parameters
    ----------
    path : str or Path
        The bundle folder to create.
    bundle : Bundle
        Info and planes; checked before anything is written.
    overwrite : bool, optional
        Replace an existing folder at ``path``.
    tile_size : int, optional
        Write every plane image (and the normals) as a DeepZoom pyramid of tiles of this side,
        straight from the planes (:class:`formats.deepzoom.PyramidWriter`), instead of flat
        images: ``plane_N.dzi`` + ``plane_N_files/``, the layout publish and the viewer load
        tile by tile. JPEG planes only.

    Returns
    -------
    Path

    Raises
    ------
    ValueError
        If the bundle is inconsistent (wrong plane count, basis size, ...).
    BundleError
        If ``path`` exists and ``overwrite`` is false, or the files cannot be written.

    Examples
    --------
    >>> import tempfile
    >>> info = BundleInfo(type="ptm", colorspace="rgb", width=1, height=1, nplanes=9,
    ...                   scale=np.ones(9), bias=np.zeros(9), lights=np.zeros((0, 3)))
    >>> target = Path(tempfile.mkdtemp()) / "b"
    >>> _ = write_bundle(target, Bundle(info, np.zeros((1, 1, 9), np.uint8)))
    >>> write_bundle(target, Bundle(info, np.zeros((1, 1, 9), np.uint8)))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    encode.errors.BundleError: ...: already exists (pass overwrite=True to replace it)
    """
    check_info(bundle.info)
    check_planes(bundle)
    if tile_size is not None and bundle.info.format != "jpg":
        raise BundleError(f"{path}: DeepZoom tiles hold JPEG planes only, not {bundle.info.format}")
    text = format_info(bundle.info)
    target = Path(path)
    if target.exists() and not overwrite:
        raise BundleError(f"{target}: already exists (pass overwrite=True to replace it)")
    if target.exists() and not target.is_dir():
        raise BundleError(f"{target}: exists and is not a folder")
    parent = next((p for p in target.parents if p.exists()), None)
    if parent is not None and not parent.is_dir():
        raise BundleError(f"{target}: cannot write the bundle ({parent} is a file, not a folder)")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with staged_folder(target, overwrite=overwrite) as temp:
            if tile_size is not None:
                _write_pyramids(temp, bundle, tile_size)
            else:
                _write_planes(temp, bundle)
            if bundle.normals is not None and tile_size is None:
                Image.fromarray(np.ascontiguousarray(bundle.normals), "RGB").save(temp / NORMALS_FILE, format="PNG")
            (temp / "info.json").write_text(text, encoding="utf-8")
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename and str(exc.filename) != str(target) else ""
        raise BundleError(f"{target}: cannot write the bundle ({where}{exc.strerror or exc})") from None
    return target


def plane_qualities(info: BundleInfo) -> list[int]:
    """The quality of each plane image: the rate control's choice, else ``info.quality``.

    The choice is recorded under ``rtiflow.rate.plane_quality`` (:mod:`encode.ratecontrol`);
    relight's one ``quality`` field then holds the highest of them.

    Examples
    --------
    >>> info = BundleInfo(type="ptm", colorspace="rgb", width=1, height=1, nplanes=9, quality=90,
    ...                   scale=np.ones(9), bias=np.zeros(9), lights=np.zeros((0, 3)))
    >>> plane_qualities(info)
    [90, 90, 90]
    """
    count = len(info.images)
    chosen = (info.extra.get("rate") or {}).get("plane_quality")
    if chosen is not None and len(chosen) == count:
        return [int(q) for q in chosen]
    return [int(info.quality)] * count


def _plane_rows(planes, r0: int, r1: int, first: int, last: int) -> np.ndarray:
    """Rows ``r0:r1`` of channels ``first:last`` of an ndarray or a :class:`PlaneFile`."""
    return np.ascontiguousarray(planes[r0:r1, :, first:last])


def _whole_plane(planes, first: int, last: int) -> np.ndarray:
    """Channels ``first:last`` of all rows, read in bands (a :class:`PlaneFile` is read a band at a time)."""
    if isinstance(planes, np.ndarray):
        return planes[..., first:last]
    height, width = planes.shape[:2]
    out = np.empty((height, width, last - first), np.uint8)
    step = max(1, (16 << 20) // max(1, width * planes.shape[2]))
    for r0 in range(0, height, step):
        out[r0 : r0 + step] = planes[r0 : r0 + step, :, first:last]
    return out


def _write_planes(folder: Path, bundle: Bundle) -> None:
    """Write the bundle's plane images into ``folder``, two at a time when memory allows.

    A JPEG plane image above :data:`encode.codecs.STRIP_PIXELS` is coded strip by strip
    (:func:`encode.codecs.write_jpeg_strips`), reading its rows as it goes: the memory is a
    strip's, whatever the image's size.
    """
    # Pillow releases the GIL while it encodes: two planes at a time use both cores, when
    # their working memory fits the writer's budget.
    buffers = threading.local()  # one RGBX buffer per writer thread, reused plane after plane
    info = bundle.info
    qualities = plane_qualities(info)
    images = info.images
    strips = info.format == "jpg" and info.width * info.height > STRIP_PIXELS
    keep_rgb = info.colorspace != "rgb"

    def save(k: int) -> None:
        name, channels = images[k]
        first, last = channels[0], channels[-1] + 1
        if strips:
            write_jpeg_strips(folder / name, lambda r0, r1: _plane_rows(bundle.planes, r0, r1, first, last),
                              info.height, info.width, qualities[k], keep_rgb=keep_rgb)
            return
        if info.format == "jpg" and getattr(buffers, "rgbx", None) is None:
            buffers.rgbx = np.empty((info.height, info.width, 4), np.uint8)
        write_plane_image(folder / name, _whole_plane(bundle.planes, first, last), info.format,
                          qualities[k], keep_rgb=keep_rgb, rgbx=getattr(buffers, "rgbx", None))

    threads = 2 if strips else writer_threads(info.width, info.height)
    with ThreadPoolExecutor(max_workers=threads) as pool:
        for saving in [pool.submit(save, k) for k in range(len(images))]:
            saving.result()


def _write_pyramids(folder: Path, bundle: Bundle, tile_size: int) -> None:
    """Write each plane image (and the normals) as a DeepZoom pyramid, two at a time, fed by strips."""
    info = bundle.info
    qualities = plane_qualities(info)
    jobs = [(name.rsplit(".", 1)[0], bundle.planes, channels[0], channels[-1] + 1, qualities[k])
            for k, (name, channels) in enumerate(info.images)]
    if bundle.normals is not None:
        jobs.append((NORMALS_FILE.rsplit(".", 1)[0], bundle.normals, 0, 3, max(qualities)))

    def save(job) -> None:
        name, source, first, last, quality = job
        with PyramidWriter(folder, name, info.width, info.height, tile_size=tile_size, quality=quality) as pyramid:
            for r0 in range(0, info.height, STRIP_ROWS):
                pyramid.feed(_plane_rows(source, r0, min(info.height, r0 + STRIP_ROWS), first, last))

    with ThreadPoolExecutor(max_workers=2) as pool:
        for saving in [pool.submit(save, job) for job in jobs]:
            saving.result()


def read_info(path) -> BundleInfo:
    """Read a bundle's ``info.json`` (and ``materials.bin`` when the basis is not inline).

    Parameters
    ----------
    path : str or Path
        The bundle folder, or its ``info.json``.

    Returns
    -------
    BundleInfo

    Raises
    ------
    BundleError
        Naming the file and the problem.

    Examples
    --------
    >>> read_info("/nonexistent")
    Traceback (most recent call last):
    ...
    encode.errors.BundleError: /nonexistent/info.json: no such file
    """
    return formats_read_info(path, error=BundleError)


def _load_plane(path: Path, info: BundleInfo) -> np.ndarray:
    """Decode one plane JPEG to RGB uint8 (:func:`formats.images.read_image`: no EXIF rotation).

    The size its header claims is compared with ``info.json`` first, so a plane that claims
    another size is refused before it is decoded.
    """
    if not path.is_file():
        if path.with_suffix(".dzi").is_file():
            raise BundleError(f"{path.with_suffix('.dzi')}: a DeepZoom bundle (encode --tiles); this command "
                              "reads flat bundles: encode without --tiles, or publish this one")
        raise BundleError(f"{path}: missing plane image")
    header = read_header(path, error=BundleError)
    if header is not None and (header.width, header.height) != (info.width, info.height):
        raise BundleError(
            f"{path}: plane is {header.width}x{header.height}, info.json says {info.width}x{info.height}"
        )
    image = read_image(path, channels="bgr", error=BundleError)  # as decoded: no channel copy
    if image.dtype != np.uint8:
        raise BundleError(f"{path}: plane image has {image.dtype} samples, expected 8-bit")
    if image.shape[:2] != (info.height, info.width):
        raise BundleError(
            f"{path}: plane is {image.shape[1]}x{image.shape[0]}, info.json says "
            f"{info.width}x{info.height}"
        )
    return image[..., ::-1]


def _load_mono(path: Path, info: BundleInfo) -> np.ndarray:
    """Decode one greyscale WebP/AVIF plane to (H, W, 1) uint8, its size checked before decoding."""
    if not path.is_file():
        raise BundleError(f"{path}: missing plane image")
    try:
        with Image.open(path, formats=[info.format.upper()]) as image:
            size = image.size
        if size != (info.width, info.height):
            raise BundleError(f"{path}: plane is {size[0]}x{size[1]}, info.json says {info.width}x{info.height}")
        return decode_plane_image(path, info.format, 1)
    except (UnidentifiedImageError, SyntaxError, ValueError) as exc:
        raise BundleError(f"{path}: not a readable {info.format.upper()} plane image ({exc})") from None
    except OSError as exc:
        raise BundleError(f"{path}: cannot decode the plane image ({exc.strerror or exc})") from None


def read_bundle(path) -> Bundle:
    """Read a whole bundle: its info and every plane image.

    Parameters
    ----------
    path : str or Path
        The bundle folder, or its ``info.json``.

    Returns
    -------
    Bundle

    Raises
    ------
    BundleError
        Naming the file and the problem (missing or undecodable plane, wrong size, ...).

    Examples
    --------
    >>> import tempfile
    >>> folder = Path(tempfile.mkdtemp())
    >>> _ = (folder / "info.json").write_text('{"type": "ptm", "width": 1')
    >>> read_bundle(folder)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    encode.errors.BundleError: .../info.json: not valid JSON (...)
    """
    info = read_info(path)
    folder = bundle_folder(path)
    planes = np.zeros((info.height, info.width, 3 * info.njpegs), dtype=np.uint8)
    load = _load_plane if info.format == "jpg" else _load_mono
    for name, channels in info.images:
        planes[..., channels[0] : channels[-1] + 1] = load(folder / name, info)
    normals = None
    if (folder / NORMALS_FILE).is_file():
        normals = np.ascontiguousarray(_load_plane(folder / NORMALS_FILE, info))
    return Bundle(info, planes, normals)
