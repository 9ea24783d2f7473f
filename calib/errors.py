"""Errors raised by :mod:`calib`."""


class CalibrationError(Exception):
    """Base class of every error raised by the calib package."""
