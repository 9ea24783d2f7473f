"""Errors raised by :mod:`publish`.

Every error is a :class:`PublishError`; the subclasses say which step refused:

- :class:`BundleCheckError`: the bundle to publish is not complete or not consistent (a missing or
  wrongly sized plane, an unreadable ``info.json``); the message names the file.
- :class:`MetadataError`: the object metadata (``--metadata META.json``) is not usable.
- :class:`SiteError`: the site folder cannot take the publication (bad object id, a folder in
  the way, a file that cannot be written).
"""


class PublishError(Exception):
    """Base class of every error raised by the publish package."""


class BundleCheckError(PublishError):
    """The bundle is incomplete or inconsistent; the message names the file and the problem."""


class MetadataError(PublishError):
    """The object metadata cannot be used; the message names the file or the field."""


class SiteError(PublishError):
    """The site folder cannot take the publication; the message names the path."""
