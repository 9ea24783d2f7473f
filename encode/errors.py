"""Errors raised by :mod:`encode`."""


class EncodeError(Exception):
    """Base class of every error raised by the encode package."""
