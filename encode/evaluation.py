"""Measuring a bundle against the image files it was encoded from.

:func:`encode.quality.evaluate_bundle` compares renders with images in memory; this module
reads the images from their files the way the encoder read them — in the input space the bundle
records (``rtiflow`` → ``input_space``), linearised when the planes are linear
(``colorprofile`` ``"RGB"``) — one at a time, and knows which lights the fit left out (the
bundle's ``rtiflow`` → ``holdout`` record, or every k-th). Writing ``quality.json`` and
``quality.png`` is :mod:`encode.report`'s job.

Examples
--------
>>> import tempfile
>>> from pathlib import Path
>>> from encode.bundle import Bundle, BundleInfo
>>> info = BundleInfo(type="ptm", colorspace="rgb", width=4, height=4, nplanes=9,
...                   scale=np.ones(9), bias=np.zeros(9), lights=np.zeros((0, 3)))
>>> bundle = Bundle(info, np.zeros((4, 4, 9), np.uint8)); bundle.planes[..., :3] = 100
>>> folder = Path(tempfile.mkdtemp())
>>> _ = cv2.imwrite(str(folder / "a.png"), np.full((4, 4, 3), 100, np.uint8))
>>> result = evaluate_folder(bundle, [folder / "a.png"], [[0, 0, 1]])
>>> result["lights"][0]["name"], result["in_sample"]["count"], result["held_out"]
('a.png', 1, None)
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np

from encode.bundle import Bundle
from encode.encoder import holdout_indices
from encode.errors import InputError
from encode.quality import evaluate_bundle
from encode.report import error_map
from formats.colour import srgb_decode, srgb_encode
from formats.images import full_scale
from formats.images import read_image as read_image_file

__all__ = [
    "WORKERS",
    "Holdout",
    "choose_holdout",
    "evaluate_folder",
    "image_loader",
    "recorded_holdout",
    "worst_error_map",
]


#: Lights :func:`evaluate_folder` measures at once: the threads the encoder decodes and
#: projects on by default (``encode.options.EncodeOptions.workers``).
WORKERS = 2


class Holdout(NamedTuple):
    """The lights an evaluation counts as held out, and a note for the user (or None)."""

    indices: list[int]
    note: str | None


def recorded_holdout(extra) -> list[int] | None:
    """Return the held-out indices a bundle records under ``rtiflow`` → ``holdout``, if any.

    Parameters
    ----------
    extra : dict
        The bundle's ``rtiflow`` object (``bundle.info.extra``).

    Examples
    --------
    >>> recorded_holdout({"holdout": {"every": 3, "indices": [2, 5]}}), recorded_holdout({})
    ([2, 5], None)
    """
    record = extra.get("holdout") if isinstance(extra, dict) else None
    if isinstance(record, dict) and isinstance(record.get("indices"), list):
        return [int(i) for i in record["indices"]]
    if isinstance(record, list):
        return [int(i) for i in record]
    return None


def choose_holdout(bundle: Bundle, count: int, *, every: int | None = None, bundle_name: str = "bundle",
                   lights_name: str = "the light file") -> Holdout:
    """The held-out lights of an evaluation over ``count`` lights.

    Those the bundle records, when it records any (a different ``every`` is then ignored, with
    a note); else every ``every``-th light (:func:`encode.encoder.holdout_indices`), or none.

    Parameters
    ----------
    bundle : Bundle
    count : int
        Lights (images) evaluated.
    every : int, optional
        Every k-th light was held out of the fit (k >= 2), for bundles that record nothing.
    bundle_name, lights_name : str
        How the messages name the bundle and the light file.

    Raises
    ------
    InputError
        The bundle's record does not fit ``count`` lights (it was encoded from other images).
    OptionError
        ``every`` is not an integer >= 2.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> plain = SimpleNamespace(info=SimpleNamespace(extra={}))
    >>> choose_holdout(plain, 7, every=3)
    Holdout(indices=[2, 5], note=None)
    """
    extra = bundle.info.extra if isinstance(bundle.info.extra, dict) else {}
    held = recorded_holdout(extra)
    if held is None:
        return Holdout(holdout_indices(count, every).tolist(), None)
    note = None
    if every is not None and held != holdout_indices(count, every).tolist():
        note = f"using the {len(held)} held-out lights the bundle records, not every {every}th light"
    fitted = extra.get("fit_lights")
    if (held and max(held) >= count) or (isinstance(fitted, int) and fitted + len(held) != count):
        raise InputError(f"{bundle_name}: was fitted on {fitted} lights with {len(held)} held out, "
                         f"but {lights_name} lists {count} lights")
    return Holdout(held, note)


def _display_values(stored: np.ndarray, space: str, linear: bool) -> np.ndarray:
    """Decoded samples as the bundle's planes see them: float32 in 0..255.

    The arithmetic of :func:`encode.images.read_image` (``space`` ``"auto"``: 8-bit is sRGB,
    16-bit and float are linear and get the sRGB curve), then the linearisation of linear
    (``"RGB"``) planes; ``tests/encode/test_encode_evaluation.py`` holds the two equal.
    """
    values = stored.astype(np.float64) / full_scale(stored.dtype)
    if space == "linear" or (space == "auto" and stored.dtype != np.uint8):
        values = srgb_encode(values)
    image = (values * 255.0).astype(np.float32)
    return srgb_decode(image / np.float32(255)) * np.float32(255) if linear else image


def image_loader(bundle: Bundle, paths: Sequence[os.PathLike | str]) -> Callable[[int], np.ndarray]:
    """Return ``load(i)``: the ``i``-th image as the bundle's planes see it, 0..255 float32.

    Read in the input space the bundle records (``srgb`` or ``linear``; else ``auto``), and
    linearised when the bundle's colour profile is linear ``RGB``: the values of
    :func:`encode.images.read_image`. 8- and 16-bit samples go through a table of every
    stored value, made once (a 16-bit frame's sRGB curve costs ten times its decoding; 8-bit
    ones are looked up with ``cv2.LUT``); ``load`` may be called from several threads.

    Examples
    --------
    >>> import tempfile
    >>> from types import SimpleNamespace
    >>> path = Path(tempfile.mkdtemp()) / "a.png"
    >>> _ = cv2.imwrite(str(path), np.full((1, 1, 3), 65535 // 2, np.uint16))
    >>> bundle = SimpleNamespace(info=SimpleNamespace(extra={}, colorprofile="sRGB"))
    >>> round(float(image_loader(bundle, [path])(0)[0, 0, 0]), 3)  # linear 0.5 in sRGB units
    187.515
    """
    extra = bundle.info.extra if isinstance(bundle.info.extra, dict) else {}
    space = extra.get("input_space", "auto")
    space = space if space in ("srgb", "linear") else "auto"
    linear = bundle.info.colorprofile == "RGB"
    files = [Path(p) for p in paths]
    tables: dict[np.dtype, np.ndarray] = {}

    def load(i: int) -> np.ndarray:
        stored = read_image_file(files[i], channels="rgb", error=InputError)
        if stored.dtype not in (np.uint8, np.uint16):
            return _display_values(stored, space, linear)
        table = tables.get(stored.dtype)
        if table is None:  # two threads may both make it: the same table
            every = np.arange(np.iinfo(stored.dtype).max + 1, dtype=stored.dtype)
            table = tables.setdefault(stored.dtype, _display_values(every, space, linear))
        if stored.dtype == np.uint8:
            return cv2.LUT(stored, table)  # the same values as np.take, three times faster
        return np.take(table, stored)

    return load


def evaluate_folder(bundle: Bundle, paths: Sequence[os.PathLike | str], lights, *,
                    names: Sequence[str] | None = None, holdout: Sequence[int] | None = None,
                    rbf_kernel: str = "sigma", progress=None, workers: int = WORKERS) -> dict:
    """Compare the bundle's renders with the image files at their lights.

    Parameters
    ----------
    bundle : Bundle
    paths : sequence of path-like
        One image per light, read one at a time (:func:`image_loader`).
    lights : array_like of shape (N, 3)
    names : sequence of str, optional
        A name per light for the result (default: the file names).
    holdout : sequence of int, optional
        Indices of the lights the fit left out (default: those the bundle records, else none;
        see :func:`choose_holdout`).
    rbf_kernel : {"sigma", "adaptive"}
        Passed to :func:`encode.render.render`.
    progress : callable(done, total), optional
    workers : int, optional
        Lights measured at once, on as many threads (default: as many as the encoder's
        ``EncodeOptions.workers``).

    Returns
    -------
    dict
        The result of :func:`encode.quality.evaluate_bundle`, ready for
        :func:`encode.report.write_quality_json`.

    Raises
    ------
    InputError
        An image cannot be read or does not have the bundle's size.
    """
    if names is None:
        names = [Path(p).name for p in paths]
    if holdout is None:
        holdout = recorded_holdout(bundle.info.extra) or []
    return evaluate_bundle(bundle, image_loader(bundle, paths), lights, names=names, holdout=holdout,
                           rbf_kernel=rbf_kernel, progress=progress, workers=workers)


def worst_error_map(bundle: Bundle, paths: Sequence[os.PathLike | str], lights, result: dict, *,
                    rbf_kernel: str = "sigma") -> np.ndarray | None:
    """The error map (:func:`encode.report.error_map`) at the worst light of ``result``, or None."""
    worst = result.get("worst")
    if worst is None:
        return None
    image = image_loader(bundle, paths)(worst)
    return error_map(bundle, image, np.asarray(lights, dtype=np.float64)[worst], rbf_kernel=rbf_kernel)
