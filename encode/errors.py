"""Errors raised by :mod:`encode`."""


class EncodeError(Exception):
    """Base class of every error raised by the encode package."""


class BundleError(EncodeError):
    """A relight bundle that cannot be read or written: the message names the file and the problem."""


class InputError(EncodeError):
    """Input images or lights that cannot be encoded; the message names the file and the problem."""
