"""The frames of a stack, for :func:`calib.calibrate.calibrate`: checked, searched, cropped.

Its first stages: :func:`check_arguments`; every frame read through a :class:`FrameReader`
(checked by :func:`check_frame`, counted for ``progress``); the spheres given, or found on
reduced copies (:func:`sphere_guesses`, :func:`detect_spheres`: the first read); then
:func:`read_crops`, the second read, which keeps each frame's crop around each sphere
(:class:`SphereCrop`) and its white patch's mean (:func:`patch_mean`). The frames are any
sequence; no file is opened here (:class:`calib.io.ImageStack` reads files).

Every frame must have the first one's size, and none may be above the pixel limit
(:func:`formats.images.check_pixels`). When the frames are image files (an
:class:`~calib.io.ImageStack`), their headers are all checked before the first is decoded
(:meth:`~calib.io.ImageStack.check_headers`): one size, and one kind — grey or colour, one bit
depth — as the encoder requires of its input (a stack is one capture; a frame of another kind
is a wrong file). Arrays given in memory may mix grey and colour: each is reduced to grey.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from calib import _cv
from calib.cues import linearise
from calib.direction import SphereGeometry
from calib.errors import CalibrationError, SphereNotFoundError
from calib.geometry import CurveFit
from calib.silhouette import Sphere
from calib.sphere import find_spheres
from formats.images import check_pixels


def as_grey(image) -> np.ndarray:
    """Return a float32 grey copy, about 0..1: integers over their range, the brightest channel.

    Examples
    --------
    >>> as_grey(np.array([[[255, 0, 10]]], np.uint8)).tolist()
    [[1.0]]
    """
    image = np.asarray(image)
    if image.ndim == 3:
        image = np.maximum(np.maximum(image[..., 0], image[..., 1]), image[..., 2]) if image.shape[2] >= 3 else image[..., 0]
    if image.ndim != 2:
        raise ValueError(f"a frame must be (H, W) or (H, W, C), not of shape {image.shape}")
    if np.issubdtype(image.dtype, np.integer):
        return image.astype(np.float32) / np.float32(np.iinfo(image.dtype).max)
    if image.dtype == bool:
        return image.astype(np.float32)
    return np.asarray(image, np.float32)


# --------------------------------------------------------------------------- 1. arguments, frames


def user_sphere(spec) -> Sphere:
    """Return a given sphere as a :class:`Sphere`: as it is, or a ``(row, col, radius)`` guess.

    Raises
    ------
    ValueError
        When ``spec`` is neither, or its radius is 2 pixels or less.

    Examples
    --------
    >>> user_sphere((60, 80.5, 40)).center, user_sphere((60, 80.5, 40)).source
    ((60.0, 80.5), 'user')
    """
    if isinstance(spec, Sphere):
        return spec
    try:
        row, col, radius = (float(v) for v in spec)
    except (TypeError, ValueError):
        raise ValueError(f"spheres must be Sphere objects or (row, col, radius) triples, not {spec!r}") from None
    if not radius > 2:
        raise ValueError(f"sphere radius must be larger than 2 pixels, not {radius}")
    return Sphere((row, col), radius, source="user")


def check_arguments(count: int, *, names: Sequence[str] | None = None, spheres: Sequence | None = None,
                    min_lights: int = 3, pixel_size_mm: float | None = None,
                    dome_radius_mm: float | None = None) -> tuple[tuple[str, ...], list[Sphere] | None]:
    """Check :func:`~calib.calibrate.calibrate`'s arguments before any frame is read.

    Parameters
    ----------
    count : int
        The number of frames.
    names, spheres, min_lights, pixel_size_mm, dome_radius_mm
        As :func:`~calib.calibrate.calibrate` takes them.

    Returns
    -------
    names : tuple of str
        The names given, or ``frame-000``...
    given : list of Sphere or None
        The spheres given (see :func:`user_sphere`), None when they are to be found.

    Raises
    ------
    CalibrationError
        When there are no frames.
    ValueError
        For any other argument out of its range.

    Examples
    --------
    >>> check_arguments(2)
    (('frame-000', 'frame-001'), None)
    >>> check_arguments(2, names=["a"])
    Traceback (most recent call last):
    ...
    ValueError: names (1) and frames (2) must have the same length
    """
    if count < 1:
        raise CalibrationError("no frames to calibrate")
    if min_lights < 1:
        raise ValueError(f"min_lights must be at least 1, not {min_lights}")
    for label, value in (("pixel_size_mm", pixel_size_mm), ("dome_radius_mm", dome_radius_mm)):
        if value is not None and not (np.isfinite(value) and value > 0):
            raise ValueError(f"{label} must be a positive number, not {value}")
    if dome_radius_mm is not None and pixel_size_mm is None:
        raise ValueError("dome_radius_mm needs pixel_size_mm (to place the dome in image units)")
    names = tuple(names) if names is not None else tuple(f"frame-{i:03d}" for i in range(count))
    if len(names) != count:
        raise ValueError(f"names ({len(names)}) and frames ({count}) must have the same length")
    given = None if spheres is None else [user_sphere(s) for s in spheres]
    if given is not None and not given:
        raise ValueError("spheres must not be empty (leave it out to find spheres automatically)")
    return names, given


def check_frame(raw: np.ndarray, name: str, shape: tuple[int, int] | None = None) -> tuple[int, int]:
    """Check that a frame is an image, of ``shape`` ``(H, W)`` when one is given; return its own.

    Raises
    ------
    CalibrationError
        When ``raw`` is not 2- or 3-dimensional, or not of ``shape``.

    Examples
    --------
    >>> check_frame(np.zeros((4, 6, 3)), "a.png")
    (4, 6)
    >>> check_frame(np.zeros((4, 5)), "b.png", (4, 6))
    Traceback (most recent call last):
    ...
    calib.errors.CalibrationError: frame 'b.png' is 5x4 but the first frame is 6x4: all frames must have one size
    """
    if raw.ndim not in (2, 3):
        raise CalibrationError(f"frame {name!r} is not an image (array of shape {raw.shape})")
    check_pixels(raw.shape[1], raw.shape[0], f"frame {name!r}", error=CalibrationError, what="has")
    if shape is not None and raw.shape[:2] != shape:
        raise CalibrationError(
            f"frame {name!r} is {raw.shape[1]}x{raw.shape[0]} but the first frame is "
            f"{shape[1]}x{shape[0]}: all frames must have one size"
        )
    return raw.shape[:2]


#: Decoded frames a :class:`FrameReader` keeps for the calibration's second pass: a
#: 1024×768 demo stack of 48 16-bit frames (226 MB) fits, a stack of 24 MP frames does not.
KEEP_FRAMES_BYTES = 256 << 20


@dataclass
class FrameReader:
    """Reads the frames of a sequence one at a time, checks them, and counts what is done.

    ``frames`` (arrays, or a lazy loader) have ``names`` (for the messages); :meth:`report`
    calls ``progress(done, total)``, ``total`` being every read the calibration makes; ``shape``
    is ``(H, W)`` of the first frame read (None before), which every later one must have. A
    loader with a ``check_headers()`` method (:class:`calib.io.ImageStack`) has it called
    before the first read.

    Frames read from a loader are kept while they fit in ``keep_bytes`` (default
    :data:`KEEP_FRAMES_BYTES`), so that a small stack is decoded once although the calibration
    reads it twice (finding the spheres, then cutting the crops); a large one is read again.

    Examples
    --------
    >>> seen = []
    >>> reader = FrameReader([np.zeros((4, 6))] * 2, ("a", "b"), total=2, progress=lambda d, t: seen.append((d, t)))
    >>> reader.read(1).shape, reader.shape, reader.count
    ((4, 6), (4, 6), 2)
    >>> reader.report(); reader.report(); seen
    [(1, 2), (2, 2)]
    """

    frames: Sequence
    names: tuple[str, ...]
    total: int
    progress: Callable[[int, int], None] | None = None
    shape: tuple[int, int] | None = None
    done: int = 0
    headers_checked: bool = False
    keep_bytes: int = KEEP_FRAMES_BYTES
    kept: dict[int, np.ndarray] = field(default_factory=dict, repr=False)

    @property
    def count(self) -> int:
        """Get the number of frames."""
        return len(self.names)

    def read(self, i: int) -> np.ndarray:
        """Return frame ``i`` as an array, checked by :func:`check_frame` (the first sets ``shape``).

        Raises
        ------
        CalibrationError
            The frame is not an image, above the pixel limit, or not of the first frame's size;
            an image file of another kind (:meth:`calib.io.ImageStack.check_headers`).
        """
        if not self.headers_checked:
            self.headers_checked = True
            check = getattr(self.frames, "check_headers", None)
            if callable(check):
                check()
        if i in self.kept:
            return self.kept[i]
        raw = np.asarray(self.frames[i])
        self.shape = check_frame(raw, self.names[i], self.shape)
        if raw.nbytes + sum(frame.nbytes for frame in self.kept.values()) <= self.keep_bytes:
            self.kept[i] = raw
        return raw

    def report(self) -> None:
        """Count one frame done, and tell ``progress``."""
        self.done += 1
        if self.progress is not None:
            self.progress(self.done, self.total)


# --------------------------------------------------------------------------- 2. the spheres


def detect_spheres(reader: FrameReader, detect_size: int = 1024, tone: str = "linear") -> list[Sphere]:
    """Find the spheres on copies of every frame reduced to about ``detect_size`` (the first read).

    Parameters
    ----------
    reader : FrameReader
        Reads every frame once, and reports each.
    detect_size : int
        The largest side of the reduced copies is at most about this (whole-pixel reduction).
    tone : {"linear", "srgb"}
        The frames' tone curve, undone on the copies (:func:`calib.cues.linearise`): the sRGB
        curve lifts a bright glossy sphere's shading toward its highlight.

    Returns
    -------
    list of Sphere
        In full-size image coordinates, ``source="auto"``.

    Raises
    ------
    SphereNotFoundError
        As :func:`calib.sphere.find_spheres` raises it.

    Examples
    --------
    >>> rows, cols = np.mgrid[0:120, 0:160]
    >>> def frame(r, c):
    ...     disc = (rows - 60) ** 2 + (cols - 80) ** 2 < 30**2
    ...     return np.where(disc, 0.02, 0.4) + 0.9 * np.exp(-((rows - r) ** 2 + (cols - c) ** 2) / 3.0)
    >>> spots = [(52, 74), (66, 90), (58, 70), (63, 84), (55, 88), (68, 75)]
    >>> reader = FrameReader([frame(r, c) for r, c in spots], tuple("abcdef"), total=6)
    >>> [sphere] = detect_spheres(reader)
    >>> np.round(sphere.center).tolist(), round(sphere.radius), reader.done
    ([60.0, 80.0], 30, 6)
    """
    small = []
    factor = 1
    for i in range(reader.count):
        raw = reader.read(i)
        if i == 0:
            factor = max(1, int(np.ceil(max(raw.shape[:2]) / detect_size)))
        if factor > 1:
            h, w = (raw.shape[0] // factor) * factor, (raw.shape[1] // factor) * factor
            raw = raw[:h, :w]
            if raw.dtype not in (np.uint8, np.uint16, np.float32):
                raw = as_grey(raw)
            raw = _cv.resize_area(raw, (h // factor, w // factor))
        # float32, not float16: the dark surround of a sphere needs the precision (a float16
        # stack lost one of two spheres on a 640x480 capture)
        small.append(linearise(as_grey(raw), tone))
        reader.report()
    found = find_spheres(np.asarray(small, np.float32))
    offset = (factor - 1) / 2.0
    spheres = []
    for s in found:
        ellipse = None
        if s.elliptical:
            e = s.ellipse
            ellipse = CurveFit((e.center[0] * factor + offset, e.center[1] * factor + offset),
                               (e.axes[0] * factor, e.axes[1] * factor), e.angle, e.rms * factor, e.inliers)
        spheres.append(Sphere((s.center[0] * factor + offset, s.center[1] * factor + offset), s.radius * factor, ellipse))
    return spheres


def sphere_guesses(reader: FrameReader, given: list[Sphere] | None = None, detect_size: int = 1024,
                   tone: str = "linear") -> list[Sphere]:
    """Return the spheres given, or else those :func:`detect_spheres` finds (reading every frame).

    Examples
    --------
    >>> reader = FrameReader([np.zeros((4, 6))], ("a",), total=1)
    >>> [s.center for s in sphere_guesses(reader, [user_sphere((30, 40, 10))])], reader.done
    ([(30.0, 40.0)], 0)
    """
    return given if given is not None else detect_spheres(reader, detect_size, tone)


# --------------------------------------------------------------------------- 3. the crops


@dataclass(frozen=True)
class SphereCrop:
    """One sphere and the crop of every frame around it.

    Attributes
    ----------
    sphere : Sphere
        In image coordinates.
    box : tuple of int
        The crop, ``(row0, col0, row1, col1)`` in the image.
    stack : ndarray of shape (N, h, w)
        The frames' grey crops, float32 holding float16 values.
    geometry : SphereGeometry or None
        The sphere in 3D, once the silhouette is fitted (:func:`calib.calibrate.refine_spheres`).
    """

    sphere: Sphere
    box: tuple[int, int, int, int]
    stack: np.ndarray
    geometry: SphereGeometry | None = None

    @property
    def origin(self) -> tuple[int, int]:
        """Get the crop's ``(row, col)`` in the image."""
        return self.box[0], self.box[1]

    @property
    def local(self) -> Sphere:
        """Get the sphere in the crop's coordinates."""
        return self.sphere.shifted(-self.box[0], -self.box[1])


@dataclass(frozen=True)
class FrameCrops:
    """What the second read keeps: :class:`SphereCrop` per sphere, image shape, patch means."""

    spheres: tuple[SphereCrop, ...]
    image_shape: tuple[int, int]
    patch_means: tuple[float, ...] | None = None


def cut_by_frame(sphere: Sphere, shape) -> str:
    """Return the message for a given sphere that the frame of ``shape`` cuts."""
    return (f"sphere at row {sphere.center[0]:.1f}, col {sphere.center[1]:.1f}, radius {sphere.radius:.1f} "
            f"is cut by the frame ({shape[1]}x{shape[0]} pixels)")


def crop_boxes(guesses: Sequence[Sphere], shape) -> list[tuple[int, int, int, int]]:
    """Return the crop around each sphere (see :meth:`Sphere.box`) in an image of ``shape``.

    Raises
    ------
    SphereNotFoundError
        When the frame cuts a given (``user``) sphere.

    Examples
    --------
    >>> crop_boxes([user_sphere((30, 40, 10))], (60, 80))
    [(14, 24, 47, 57)]
    """
    boxes = []
    for sphere in guesses:
        if sphere.source.startswith("user") and not sphere.inside_frame(shape):
            raise SphereNotFoundError(cut_by_frame(sphere, shape))
        boxes.append(sphere.box(shape, margin=1.3))
    return boxes


def check_white_patch(white_patch) -> tuple[int, int, int, int]:
    """Return ``(row0, col0, row1, col1)`` as integers; ValueError unless it is a proper box.

    Examples
    --------
    >>> check_white_patch((2.0, 3, 10, 12))
    (2, 3, 10, 12)
    """
    r0, c0, r1, c1 = (int(v) for v in white_patch)
    if not (0 <= r0 < r1 and 0 <= c0 < c1):
        raise ValueError(f"white_patch must be (row0, col0, row1, col1) with row0 < row1, col0 < col1, not {white_patch}")
    return r0, c0, r1, c1


def patch_mean(raw: np.ndarray, white_patch) -> float:
    """Return the mean grey value (see :func:`as_grey`) of a frame's white patch.

    Raises
    ------
    CalibrationError
        When the patch lies outside the frame.

    Examples
    --------
    >>> round(patch_mean(np.full((4, 6), 51, np.uint8), (0, 0, 2, 2)), 6)
    0.2
    """
    r0, c0, r1, c1 = (int(v) for v in white_patch)
    patch = as_grey(raw[r0:r1, c0:c1])
    if patch.size == 0:
        raise CalibrationError(f"white_patch {white_patch} lies outside the {raw.shape[1]}x{raw.shape[0]} frame")
    return float(patch.mean())


def read_crops(reader: FrameReader, guesses: Sequence[Sphere], white_patch=None) -> FrameCrops:
    """Read every frame once more, keeping only its crop around each sphere and its patch mean.

    Parameters
    ----------
    reader : FrameReader
        Reads every frame, and reports each.
    guesses : sequence of Sphere
        Where the spheres are; the boxes are set on the first frame (:func:`crop_boxes`).
    white_patch : (row0, col0, row1, col1), optional
        See :func:`patch_mean`.

    Returns
    -------
    FrameCrops
        ``patch_means`` is None without a ``white_patch``.

    Raises
    ------
    ValueError
        When ``white_patch`` is not a box (before any frame is read).
    SphereNotFoundError
        When the frame cuts a given sphere.
    CalibrationError
        When a frame is not an image or not of the first one's size, or the patch lies outside.
    """
    if white_patch is not None:
        check_white_patch(white_patch)
    crops = [[] for _ in guesses]
    boxes = []
    means = []
    for i in range(reader.count):
        raw = reader.read(i)
        if i == 0:
            boxes = crop_boxes(guesses, raw.shape)
        for crop, (r0, c0, r1, c1) in zip(crops, boxes):
            crop.append(as_grey(raw[r0:r1, c0:c1]).astype(np.float16))
        if white_patch is not None:
            means.append(patch_mean(raw, white_patch))
        reader.report()
    spheres = tuple(SphereCrop(guess, box, np.asarray(crop, np.float32)) for guess, box, crop in zip(guesses, boxes, crops))
    return FrameCrops(spheres, reader.shape, tuple(means) if white_patch is not None else None)
