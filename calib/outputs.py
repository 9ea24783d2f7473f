"""The files a calibration leaves: the ``.lp``, ``calib.json``, the contact sheet, a ``.dome``.

:func:`write_calibration` writes them together, atomically (:func:`formats.durable.write_files`:
either every file is replaced or none is): the ``.lp`` lists the frames that have a direction,
in the calibration's order; ``calib.json`` (:func:`calib.report.calibration_document`) and
``calib-contact.png`` (:func:`calib.report.contact_sheet_png`) go beside it or into a report
folder of their own; a relight
``.dome`` (:func:`dome_file`) goes where it is asked to.

Examples
--------
>>> import tempfile
>>> from pathlib import Path
>>> rows, cols = np.mgrid[0:90, 0:120]
>>> def frame(r, c):
...     disc = (rows - 45) ** 2 + (cols - 60) ** 2 < 30**2
...     return np.where(disc, 0.02, 0.5) + 0.9 * np.exp(-((rows - r) ** 2 + (cols - c) ** 2) / 3.0)
>>> frames = [frame(40, 66), frame(50, 52), frame(38, 55), np.full((90, 120), 0.01)]
>>> cal = calibrate(frames, spheres=[(45, 60, 30)])
>>> folder = Path(tempfile.mkdtemp())
>>> written = write_calibration(folder / "lights.lp", cal, ["a.png", "b.png", "c.png", "d.png"])
>>> [p.name for p in written.paths]
['lights.lp', 'calib.json', 'calib-contact.png']
>>> (folder / "lights.lp").read_text().splitlines()[0], written.document["summary"]["valid"]
('3', 3)
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calib.calibrate import calibrate  # noqa: F401 (doctest)
from calib.dome import DomeFile, format_dome, spherical_positions
from calib.report import calibration_document, contact_sheet_png
from calib.result import Calibration
from formats.durable import write_files
from formats.lp import format_lp

__all__ = ["CalibrationFiles", "DOCUMENT", "CONTACT_SHEET", "dome_file", "lp_names", "write_calibration"]

#: Name of the calibration document.
DOCUMENT = "calib.json"
#: Name of the contact sheet.
CONTACT_SHEET = "calib-contact.png"


@dataclass(frozen=True)
class CalibrationFiles:
    """What :func:`write_calibration` wrote.

    Attributes
    ----------
    paths : list of Path
        The files, in order: the ``.lp``, ``calib.json``, ``calib-contact.png`` and the
        ``.dome`` when one was asked for.
    document : dict
        The ``calib.json`` document (its ``summary`` says how many frames have a light).
    """

    paths: list[Path]
    document: dict


def lp_names(paths: Sequence[os.PathLike | str], lp_path: os.PathLike | str) -> list[str]:
    """Image names for an ``.lp``: relative to its folder when below it, else absolute (POSIX).

    Examples
    --------
    >>> lp_names(["/data/shots/a.png", "/elsewhere/b.png"], "/data/lights.lp")
    ['shots/a.png', '/elsewhere/b.png']
    """
    folder = Path(lp_path).resolve().parent
    names = []
    for path in paths:
        path = Path(path).resolve()
        names.append(path.relative_to(folder).as_posix() if path.is_relative_to(folder) else path.as_posix())
    return names


def dome_file(cal: Calibration, *, dome_diameter_mm: float | None = None, image_width_mm: float | None = None,
              label: str = "", notes: str = "") -> DomeFile:
    """The relight ``.dome`` of a calibration: the frames that have a direction.

    Parameters
    ----------
    cal : Calibration
    dome_diameter_mm : float, optional
        Gives ``positionsSphere`` (the directions on a sphere of that diameter).
    image_width_mm : float, optional
        Recorded; with two spheres and a pixel size the triangulated positions become
        ``positions3d`` (only when every kept frame has one).
    label, notes : str
        Recorded in the file.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> cal = SimpleNamespace(valid=np.array([True, False]), positions_mm=None,
    ...                       directions=np.array([[0.0, 0.0, 1.0], [np.nan] * 3]))
    >>> dome = dome_file(cal, dome_diameter_mm=500)
    >>> len(dome), dome.positions_sphere.tolist()
    (1, [[0.0, 0.0, 250.0]])
    """
    keep = np.asarray(cal.valid, bool)
    directions = cal.directions[keep]
    positions = cal.positions_mm
    return DomeFile(
        directions=directions,
        positions_sphere=spherical_positions(directions, dome_diameter_mm) if dome_diameter_mm else None,
        positions_3d=positions[keep] if positions is not None and np.isfinite(positions[keep]).all() else None,
        label=label,
        notes=notes,
        image_width_mm=image_width_mm or 0.0,
        dome_diameter_mm=dome_diameter_mm or 0.0,
        light_configuration="directional",
    )


def write_calibration(lp_path: os.PathLike | str, cal: Calibration, names: Sequence[str], *,
                      source: str | None = None, camera_source: str | None = None,
                      dome: tuple[os.PathLike | str, DomeFile] | None = None,
                      report_dir: os.PathLike | str | None = None) -> CalibrationFiles:
    """Write the ``.lp``, ``calib.json`` and ``calib-contact.png`` of a calibration, atomically.

    Parameters
    ----------
    lp_path : path-like
        The ``.lp`` to write. Missing folders are created.
    cal : Calibration
    names : sequence of str
        The name of every frame of ``cal`` as the ``.lp`` lists it (see :func:`lp_names`);
        frames without a direction are left out of the ``.lp`` (``calib.json`` says why).
    source : str, optional
        Where the images came from, recorded in ``calib.json``.
    camera_source : str, optional
        Where the camera model came from (``"EXIF of a.png"``), recorded in ``calib.json``.
    dome : (path, DomeFile), optional
        Also write this ``.dome`` file (:func:`dome_file`), together with the others.
    report_dir : path-like, optional
        Where ``calib.json`` and ``calib-contact.png`` go (default: the ``.lp``'s folder). Keep
        them out of an image folder: the contact sheet is an image without a light.

    Returns
    -------
    CalibrationFiles

    Raises
    ------
    ValueError
        ``names`` does not have one name per frame.
    OSError
        A file cannot be written; none of the files was replaced then.
    """
    if len(names) != len(cal.names):
        raise ValueError(f"names must have one name per frame ({len(cal.names)}), got {len(names)}")
    lp_path = Path(lp_path)
    reports = lp_path.parent if report_dir is None else Path(report_dir)
    keep = np.asarray(cal.valid, bool)
    lp_text = format_lp([n for n, k in zip(names, keep) if k], cal.directions[keep])
    lp_name = Path(os.path.relpath(lp_path.resolve(), reports.resolve())).as_posix()
    document = calibration_document(cal, source=source, lp_name=lp_name)
    if camera_source is not None:
        document["camera"]["source"] = camera_source
    outputs = [
        (lp_path, lp_text.encode("utf-8")),
        (reports / DOCUMENT, (json.dumps(document, indent=2, allow_nan=False) + "\n").encode("utf-8")),
        (reports / CONTACT_SHEET, contact_sheet_png(cal)),
    ]
    if dome is not None:
        dome_path, contents = dome
        outputs.append((Path(dome_path), format_dome(contents).encode("utf-8")))
    for path, _ in outputs:
        path.parent.mkdir(parents=True, exist_ok=True)
    return CalibrationFiles(paths=write_files(outputs), document=document)
