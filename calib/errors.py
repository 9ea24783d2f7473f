"""Errors raised by :mod:`calib`.

Hierarchy::

    CalibrationError               base of everything calib raises on bad input or bad data
    ├── SphereNotFoundError        no usable sphere in the images (none found, cut by the frame)
    ├── TooFewLightsError          too few frames gave a usable highlight
    ├── CalibrationFileError       a .dome, profile or calib.json file that cannot be read
    └── ImageReadError             an image that cannot be decoded

An ``.lp`` file that cannot be read raises :class:`formats.errors.LpFormatError` (the ``.lp``
contract lives in :mod:`formats.lp`).

Per-frame problems (a frame in shadow, a highlight on the rim) are not exceptions: they are
:class:`calib.highlight.FailedHighlight` values, so one bad frame never aborts a set.
"""


class CalibrationError(Exception):
    """Base class of every error raised by the calib package."""


class SphereNotFoundError(CalibrationError):
    """No usable calibration sphere: none found, or the one given is cut by the frame."""


class TooFewLightsError(CalibrationError):
    """Too few frames gave a usable highlight to calibrate the lights."""


class CalibrationFileError(CalibrationError):
    """A calibration file (.dome, dome profile, calib.json) that cannot be read or is malformed."""


class ImageReadError(CalibrationError):
    """An image file that cannot be read or decoded."""
