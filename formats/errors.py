"""The errors of :mod:`formats`: one base, one subclass per contract.

Every message names the file (or the source it was given) and the problem, so a command line can
print it as its one error line. A library that wants its own exception type for a contract it
reads passes it as ``error=`` (each reader takes one); the message stays the same.

Examples
--------
>>> issubclass(LpFormatError, FormatError), issubclass(FormatError, ValueError)
(True, True)
"""

from __future__ import annotations

__all__ = ["FormatError", "JsonFileError", "ImageFileError", "LpFormatError", "BundleFormatError", "OverlapError"]


class FormatError(ValueError):
    """A file that breaks its on-disk contract; the message names the file and the problem."""


class JsonFileError(FormatError):
    """A JSON file that cannot be read, is not JSON, or does not hold a JSON object."""


class ImageFileError(FormatError):
    """An image file that is missing, truncated, corrupt or of an unsupported kind."""


class LpFormatError(FormatError):
    """An ``.lp`` file that cannot be read: the message names the file, the line and the problem."""


class BundleFormatError(FormatError):
    """A relight bundle whose ``info.json`` breaks the bundle format."""


class OverlapError(FormatError):
    """An output path that would replace, delete or overwrite one of the command's inputs."""
