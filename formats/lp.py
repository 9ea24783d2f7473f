"""Reading and writing ``.lp`` light files.

An ``.lp`` file holds a count on its first line, then one ``filename x y z`` line per image: the
direction from the object toward the light (x to the image right, y to the image top, z toward
the camera), or a light position whose direction is what counts.

The reader is tolerant of what real files contain: CRLF line ends, blank lines, decimal commas
(``0,5``), spaces inside file names and vectors that are not unit length. Everything else is
an :class:`LpFormatError` whose message names the file, the line and the problem.

Examples
--------
>>> import tempfile, pathlib
>>> folder = pathlib.Path(tempfile.mkdtemp())
>>> path = folder / "lights.lp"
>>> _ = path.write_text("2\\r\\nimg 01.jpg 0 0 2\\r\\n\\r\\nimg 02.jpg 0,6 0 0,8\\r\\n")
>>> lights = read_lp(path)
>>> lights.names
('img 01.jpg', 'img 02.jpg')
>>> lights.directions.round(3).tolist()
[[0.0, 0.0, 1.0], [0.6, 0.0, 0.8]]
>>> _ = write_lp(folder / "copy.lp", lights.names, lights.vectors)
>>> read_lp(folder / "copy.lp").names == lights.names
True
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from formats.durable import write_text
from formats.errors import LpFormatError

_NUMBER = r"[-+]?(?:\d+(?:[.,]\d*)?|[.,]\d+)(?:[eE][-+]?\d+)?"
_LINE = re.compile(rf"^(?P<name>.*?\S)\s+(?P<x>{_NUMBER})\s+(?P<y>{_NUMBER})\s+(?P<z>{_NUMBER})\s*$")

#: Vectors shorter than this cannot give a direction.
MIN_NORM = 1e-6


@dataclass(frozen=True)
class LightFile:
    """The contents of an ``.lp`` file.

    Attributes
    ----------
    names : tuple of str
        Image file names, in file order.
    vectors : ndarray of shape (N, 3)
        The vectors as written (directions or positions), float64.
    """

    names: tuple[str, ...]
    vectors: np.ndarray

    @property
    def directions(self) -> np.ndarray:
        """Get the unit light directions, shape (N, 3)."""
        return self.vectors / np.linalg.norm(self.vectors, axis=1, keepdims=True)

    @property
    def holds_positions(self) -> bool:
        """Get whether the vectors are positions rather than unit directions (a length off 1 by over 1 %)."""
        norms = np.linalg.norm(self.vectors, axis=1)
        return bool(len(norms)) and bool(np.any(np.abs(norms - 1.0) > 0.01))

    def __len__(self) -> int:
        return len(self.names)


def _number(token: str) -> float:
    return float(token.replace(",", "."))


def parse_lp(text: str, *, source: str = "<lp>") -> LightFile:
    """Parse the text of an ``.lp`` file.

    Parameters
    ----------
    text : str
        The file's contents.
    source : str, optional
        The name used in error messages (normally the file's path).

    Returns
    -------
    LightFile

    Raises
    ------
    LpFormatError
        On a missing or bad count, a line that is not ``name x y z``, a zero vector, a count that
        does not match the lines, or a name given twice.
    """
    lines = [(number, line.strip()) for number, line in enumerate(text.splitlines(), start=1)]
    lines = [(number, line) for number, line in lines if line]
    if not lines:
        raise LpFormatError(f"{source}: empty file, expected a count on the first line")
    first_number, first = lines[0]
    try:
        count = int(first.split()[0])
    except ValueError:
        raise LpFormatError(
            f"{source}:{first_number}: expected the number of lights, found {first[:40]!r}"
        ) from None
    if count <= 0:
        raise LpFormatError(f"{source}:{first_number}: the number of lights must be positive, not {count}")
    entries = lines[1:]
    if len(entries) != count:
        raise LpFormatError(
            f"{source}: the first line announces {count} lights but {len(entries)} light lines follow"
        )
    names, vectors = [], []
    for number, line in entries:
        match = _LINE.match(line)
        if match is None:
            raise LpFormatError(f"{source}:{number}: expected 'filename x y z', found {line[:60]!r}")
        vector = [_number(match[axis]) for axis in "xyz"]
        if not np.all(np.isfinite(vector)) or np.linalg.norm(vector) < MIN_NORM:
            raise LpFormatError(f"{source}:{number}: light vector {vector} has no direction")
        names.append(match["name"])
        vectors.append(vector)
    seen = set()
    for name in names:
        if name in seen:
            raise LpFormatError(f"{source}: image {name!r} is listed twice")
        seen.add(name)
    return LightFile(tuple(names), np.asarray(vectors, dtype=np.float64))


def horizon_warning(lights: LightFile, *, source: str = "<lp>") -> str | None:
    """Check the lights against the object's plane: a warning line, or an error when all are below.

    A dome lights the object from above (z > 0, the camera's side). A light a little below the
    horizon can be a calibration's noise at a grazing LED, and is fitted as given, with a
    warning; when no light is above, the axes are swapped or z is flipped, and nothing sensible
    can be fitted.

    Raises
    ------
    LpFormatError
        Every light has z <= 0.

    Examples
    --------
    >>> lights = LightFile(("a.jpg", "b.jpg"), np.array([[0.0, 0.6, 0.8], [1.0, 0.0, -0.1]]))
    >>> horizon_warning(lights, source="dirs.lp")
    'dirs.lp: 1 of 2 lights below the horizon (z < 0): b.jpg; fitted as given'
    """
    below = [name for name, z in zip(lights.names, lights.vectors[:, 2]) if z < 0]
    if np.all(lights.vectors[:, 2] <= 0):
        raise LpFormatError(f"{source}: no light is above the horizon (every z <= 0): "
                            "is z flipped, or are the axes swapped?")
    if not below:
        return None
    shown = ", ".join(below[:3]) + (", ..." if len(below) > 3 else "")
    return f"{source}: {len(below)} of {len(lights)} lights below the horizon (z < 0): {shown}; fitted as given"


def read_lp(path: str | os.PathLike) -> LightFile:
    """Read an ``.lp`` file; see :func:`parse_lp` for the accepted forms and the errors."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise LpFormatError(f"{path}: cannot read the light file ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    return parse_lp(text, source=str(path))


def format_lp(names, vectors) -> str:
    """Return the text of an ``.lp`` file: the count, then ``filename x y z`` per light."""
    vectors = np.asarray(vectors, dtype=np.float64)
    if vectors.ndim != 2 or vectors.shape[1] != 3:
        raise ValueError(f"vectors must have shape (N, 3), not {vectors.shape}")
    names = list(names)
    if len(names) != len(vectors):
        raise ValueError(f"names ({len(names)}) and vectors ({len(vectors)}) must have the same length")
    if np.any(np.linalg.norm(vectors, axis=1) < MIN_NORM):
        raise ValueError("vectors must not contain a zero vector")
    rows = [f"{name} {x:.8g} {y:.8g} {z:.8g}" for name, (x, y, z) in zip(names, vectors)]
    return "\n".join([str(len(names)), *rows]) + "\n"


def write_lp(path: str | os.PathLike, names, vectors) -> Path:
    """Write an ``.lp`` file atomically and durably (:mod:`formats.durable`); return its path."""
    return write_text(path, format_lp(names, vectors))
