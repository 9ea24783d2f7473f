"""Errors raised by :mod:`encode`."""


class EncodeError(Exception):
    """Base class of every error raised by the encode package."""


class BundleError(EncodeError):
    """A relight bundle that cannot be read or written: the message names the file and the problem."""


class InputError(EncodeError):
    """Input images or lights that cannot be encoded; the message names the file and the problem."""


class OptionError(EncodeError, ValueError):
    """An encoding option out of its range: ``option`` names it, and the message starts with it.

    A ``ValueError`` too, so ``except ValueError`` keeps catching it.

    Examples
    --------
    >>> exc = OptionError("planes", "planes: rbf takes a multiple of 3 from 6 to 36, got 7")
    >>> exc.option, isinstance(exc, ValueError)
    ('planes', True)
    >>> exc.renamed("--planes")
    '--planes: rbf takes a multiple of 3 from 6 to 36, got 7'
    """

    def __init__(self, option: str, message: str) -> None:
        if not message.startswith(option):
            raise ValueError(f"the message of an OptionError starts with its option {option!r}: {message!r}")
        super().__init__(message)
        self.option = option

    def __reduce__(self):
        return type(self), (self.option, str(self))

    def renamed(self, name: str) -> str:
        """The message with the option's name replaced by ``name`` (a command-line flag, say)."""
        return name + str(self)[len(self.option) :]
