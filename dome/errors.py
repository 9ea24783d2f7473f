"""Errors raised by :mod:`dome`.

Every error of the acquisition side derives from :class:`DomeError`, so a caller can catch the
whole family at once and still tell the kinds apart.
"""


class DomeError(Exception):
    """Base class of every error raised by the dome package."""
