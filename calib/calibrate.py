"""Light calibration of a stack: spheres, highlights, directions, 3D positions.

:func:`calibrate` takes any sequence of frames (arrays, or a lazy loader such as
:class:`calib.io.ImageStack`), reads each frame at most twice (once, small, to find the spheres
when none are given; once to crop around the spheres), and holds no more than the crops and the
frames it keeps for the second pass (up to :data:`calib.frames.KEEP_FRAMES_BYTES`: a small stack
is decoded once).

It runs six stages, plain functions of plain data: the arguments and frames checked, the
spheres found or taken as given, and the crops read (:mod:`calib.frames`); then the spheres
fitted on their silhouettes (:func:`refine_spheres`), each sphere's two cues of each light (the
highlight, corrected for a glossy lobe, and the shading of the disc: :mod:`calib.cues`)
combined by their uncertainties and made one direction per frame, and the gains
(:mod:`calib.lights`).

Examples
--------
>>> import numpy as np
>>> rows, cols = np.mgrid[0:120, 0:160]
>>> def frame(light):
...     n = np.array(light) + [0, 0, 1.0]
...     n /= np.linalg.norm(n)
...     r, c = 60 - 40 * n[1], 80 + 40 * n[0]          # mirror highlight, orthographic
...     disc = (rows - 60) ** 2 + (cols - 80) ** 2 < 40**2
...     return np.where(disc, 0.02, 0.5) + np.exp(-((rows - r) ** 2 + (cols - c) ** 2) / 3.0)
>>> lights = [(0.3, 0.2, 0.93), (-0.4, 0.1, 0.91), (0.0, -0.5, 0.87), (0.1, 0.6, 0.79)]
>>> lights = [np.array(l) / np.linalg.norm(l) for l in lights]
>>> result = calibrate([frame(l) for l in lights], spheres=[(60, 80, 40)])
>>> bool(np.degrees(np.arccos(np.sum(result.directions * lights, axis=1))).max() < 0.5)
True
>>> result.valid.all(), result.spheres[0].source
(np.True_, 'user-refined')
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from calib.cues import TONES, linearise
from calib.direction import Camera, sphere_geometry
from calib.errors import SphereNotFoundError
from calib.frames import FrameReader, SphereCrop, check_arguments, cut_by_frame, read_crops, sphere_guesses
from calib.lights import find_highlights, lens_warnings, patch_gains, solve_lights
from calib.result import Calibration
from calib.silhouette import Sphere, fit_silhouette


# --------------------------------------------------------------------------- 3. silhouettes


def fit_guess(crop: SphereCrop, *, refine: bool = True, tone: str = "linear") -> Sphere | None:
    """Fit one sphere on its silhouette in its crops (:func:`calib.silhouette.fit_silhouette`).

    A found (``auto``) sphere is always fitted, a given one only with ``refine``; a ``user``
    guess is searched in a wide band, refitted in the automatic search's narrower band around
    that fit, and kept as given when the fit moves it, or changes its radius, by 15 % or more.

    Parameters
    ----------
    crop : SphereCrop
        The guess and its crops.
    refine : bool
        Whether to fit a given sphere.
    tone : {"linear", "srgb"}
        The frames' tone curve, undone before the fit (:func:`calib.cues.linearise`): the sRGB
        curve steepens the dark side of a blurred edge and flattens the bright one, which moves
        the half-way crossing outward on a bright glossy sphere (0.33 px on a 72 px one).

    Returns
    -------
    Sphere or None
        In image coordinates; None when a found sphere's silhouette could not be fitted.

    Examples
    --------
    >>> rows, cols = np.mgrid[0:90, 0:100]
    >>> disc = np.where((rows - 45.3) ** 2 + (cols - 50.6) ** 2 < 30.0**2, 0.05, 0.6)
    >>> guess = Sphere((45.0, 51.0), 29.0, source="user")
    >>> fitted = fit_guess(SphereCrop(guess, (0, 0, 90, 100), np.array([disc] * 3, np.float32)))
    >>> np.round(fitted.center, 1).tolist(), round(fitted.radius, 1), fitted.source
    ([45.3, 50.6], 30.0, 'user-refined')
    """
    guess, (r0, c0, _, _), stack = crop.sphere, crop.box, crop.stack
    if not (refine or guess.source == "auto"):
        return guess
    local = crop.local
    user = guess.source == "user"
    stack = linearise(stack, tone)
    maximum, median = stack.max(axis=0), np.median(stack, axis=0)
    source = "user-refined" if user else guess.source
    fitted = fit_silhouette(maximum, median, local.center, local.radius,
                            ellipse=local.ellipse if local.elliptical else None, frames=stack, source=source,
                            search=0.15 if user else 0.1)
    if fitted is not None and user:
        # a rough circle searches a wide band, where a chrome sphere's mirrored
        # surroundings add edges; refit in the auto search's narrower band around the fit
        again = fit_silhouette(maximum, median, fitted.center, fitted.radius,
                               ellipse=fitted.ellipse if fitted.elliptical else None, frames=stack, source=source)
        fitted = again or fitted
    if fitted is None:
        return None if guess.source == "auto" else guess
    moved = np.hypot(fitted.center[0] - local.center[0], fitted.center[1] - local.center[1])
    if not user or (moved < 0.15 * guess.radius and abs(fitted.radius - guess.radius) < 0.15 * guess.radius):
        return fitted.shifted(r0, c0)
    return guess


def refine_spheres(crops: Sequence[SphereCrop], image_shape, camera: Camera = Camera(), *,
                   refine: bool = True, tone: str = "linear") -> tuple[list[SphereCrop], list[str]]:
    """Fit every sphere on its silhouette (:func:`fit_guess`), drop those it cannot use, place
    the rest in 3D (:func:`calib.direction.sphere_geometry`).

    Parameters
    ----------
    crops : sequence of SphereCrop
        The guesses and their crops (:func:`calib.frames.read_crops`).
    image_shape : (H, W)
    camera : Camera
    refine : bool
        Whether to fit given spheres (found ones always are).
    tone : {"linear", "srgb"}
        The frames' tone curve (see :func:`fit_guess`).

    Returns
    -------
    kept : list of SphereCrop
        The fitted spheres, with their ``geometry``.
    dropped : list of str
        Why each found sphere was left out (silhouette not fitted, or cut by the frame).

    Raises
    ------
    SphereNotFoundError
        When the frame cuts a given sphere, or no sphere is left.

    Examples
    --------
    >>> rows, cols = np.mgrid[0:90, 0:100]
    >>> disc = np.where((rows - 45.3) ** 2 + (cols - 50.6) ** 2 < 30.0**2, 0.05, 0.6)
    >>> guess = Sphere((45.0, 51.0), 29.0, source="user")
    >>> kept, dropped = refine_spheres([SphereCrop(guess, (0, 0, 90, 100), np.array([disc] * 3, np.float32))], (90, 100))
    >>> round(kept[0].geometry.radius, 1), dropped
    (30.0, [])
    """
    kept, dropped = [], []
    for crop in crops:
        guess = crop.sphere
        sphere = fit_guess(crop, refine=refine, tone=tone)
        if sphere is None:
            dropped.append(f"the silhouette at row {guess.center[0]:.0f}, col {guess.center[1]:.0f} could not be fitted")
            continue
        if not sphere.inside_frame(image_shape):
            if guess.source.startswith("user"):
                raise SphereNotFoundError(cut_by_frame(sphere, image_shape))
            dropped.append(f"sphere at row {sphere.center[0]:.0f}, col {sphere.center[1]:.0f} is cut by the frame")
            continue
        kept.append(SphereCrop(sphere, crop.box, crop.stack, sphere_geometry(sphere, camera, image_shape)))
    if not kept:
        raise SphereNotFoundError("no usable sphere: " + "; ".join(dropped))
    return kept, dropped


# --------------------------------------------------------------------------- the whole


def calibrate(
    frames: Sequence,
    *,
    names: Sequence[str] | None = None,
    spheres: Sequence | None = None,
    camera: Camera = Camera(),
    pixel_size_mm: float | None = None,
    refine: bool = True,
    min_lights: int = 3,
    max_radius: float = 0.92,
    detect_size: int = 1024,
    white_patch: tuple[int, int, int, int] | None = None,
    dome_radius_mm: float | None = None,
    tone: str = "linear",
    progress: Callable[[int, int], None] | None = None,
) -> Calibration:
    """Calibrate the light of every frame from the reflective spheres it shows.

    Parameters
    ----------
    frames : sequence of ndarray
        ``N`` frames of one size, ``(H, W)`` or ``(H, W, C)``, any dtype (integers are scaled
        by their range; floats are taken as 0..1). A lazy sequence is read at most twice.
    names : sequence of str, optional
        Frame names (default ``frame-000``...).
    spheres : sequence, optional
        The spheres, as :class:`Sphere` or ``(row, col, radius)`` guesses; found automatically
        when not given.
    camera : Camera
        Orthographic by default; a perspective :class:`Camera` when the focal length is known.
    pixel_size_mm : float, optional
        Object-plane pixel size, so that positions are also given in mm.
    refine : bool
        Refine given spheres on the silhouette (kept as given when the fit strays).
    min_lights : int
        Fewer frames with a direction is a :class:`TooFewLightsError`.
    max_radius : float
        Highlights farther out than this fraction of the radius are rejected (rim).
    detect_size : int
        Frames are reduced to about this size to find the spheres.
    white_patch : (row0, col0, row1, col1), optional
        A flat white matte area; its brightness per frame gives the lights' gains.
    dome_radius_mm : float, optional
        Distance of the lights from the image centre (needs ``pixel_size_mm``). A light that only
        one sphere sees is then placed where that sphere's ray meets the dome, and its direction
        taken from the centre. With two spheres or more the radius defaults to the median
        distance of the triangulated lights.
    tone : {"linear", "srgb"}
        The frames' tone curve: ``linear`` for developed RAW frames (values proportional to
        light), ``srgb`` for camera JPEGs; undone before the lobe and shading fits.
    progress : callable, optional
        Called as ``progress(done, total)`` after each frame read.

    Returns
    -------
    Calibration

    Raises
    ------
    SphereNotFoundError
        No sphere found, or a given sphere cut by the frame.
    TooFewLightsError
        Fewer than ``min_lights`` frames gave a highlight.
    CalibrationError
        Frames of different sizes.
    """
    if tone not in TONES:
        raise ValueError(f"tone must be one of {TONES}, not {tone!r}")
    names, given = check_arguments(len(frames), names=names, spheres=spheres, min_lights=min_lights,
                                   pixel_size_mm=pixel_size_mm, dome_radius_mm=dome_radius_mm)
    reader = FrameReader(frames, names, total=len(names) * (1 if given else 2), progress=progress)
    guesses = sphere_guesses(reader, given, detect_size, tone)
    crops = read_crops(reader, guesses, white_patch)
    image_shape = crops.image_shape
    kept, dropped = refine_spheres(crops.spheres, image_shape, camera, refine=refine, tone=tone)
    found = find_highlights(kept, camera, image_shape, max_radius=max_radius, tone=tone)
    lights = solve_lights(found, names, min_lights=min_lights, pixel_size_mm=pixel_size_mm, dome_radius_mm=dome_radius_mm)
    final = tuple(crop.sphere for crop in kept)
    return Calibration(
        names=names,
        image_shape=tuple(int(v) for v in image_shape),
        camera=camera,
        spheres=final,
        geometries=tuple(crop.geometry for crop in kept),
        highlights=found.highlights,
        sphere_directions=found.directions,
        reflection_points=found.points,
        directions=lights.directions,
        cues=found.cues,
        spread_deg=lights.spread_deg,
        positions=lights.positions,
        position_residuals=lights.residuals,
        ray_angles_deg=lights.ray_angles_deg,
        direction_sources=lights.sources,
        rejected=lights.rejected,
        pixel_size_mm=pixel_size_mm,
        thumbnails=found.thumbnails,
        gains=patch_gains(crops.patch_means, lights.directions) if white_patch is not None else None,
        warnings=tuple(lens_warnings(final, camera) + dropped),
    )
