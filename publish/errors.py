"""Errors raised by :mod:`publish`."""


class PublishError(Exception):
    """Base class of every error raised by the publish package."""
