"""Errors raised by :mod:`dome`.

Every error of the acquisition side derives from :class:`DomeError`, so a caller can catch the
whole family at once and still tell the kinds apart::

    DomeError
    ├── DomeConnectionError        transient: worth a retry (Prefect retries only these)
    │   ├── DomeTimeoutError       no valid reply within the timeout, after the retries
    │   ├── DomeDisconnectedError  the port went away (cable pulled, device closed)
    │   └── DomeResetError         the firmware rebooted (ready banner) while a command was pending
    ├── DomePortError              the port cannot be opened at all (no such device, permission)
    ├── DomeHandshakeError         something answers on the port, but not a dome we can speak to
    ├── DomeProtocolError          a line that does not follow the protocol
    ├── DomeCommandError           the firmware answered ``ERR <code> <text>``
    ├── CaptureError               the capture session cannot go on (frames, camera, session folder)
    │   └── SessionError           a session folder that is missing, malformed or not resumable
    └── DevelopError               a RAW frame that cannot be developed

Examples
--------
>>> issubclass(DomeTimeoutError, DomeConnectionError), issubclass(SessionError, DomeError)
(True, True)
>>> str(DomeCommandError(20, "led 49 out of range 1..48", command="ON 49 255"))
'dome refused ON 49 255: ERR 20 led 49 out of range 1..48'
"""

from __future__ import annotations


class DomeError(Exception):
    """Base class of every error raised by the dome package."""


class DomeConnectionError(DomeError):
    """A transient link problem: the same command may succeed if tried again."""


class DomeTimeoutError(DomeConnectionError):
    """No valid reply arrived in time, even after the driver's own retries."""


class DomeDisconnectedError(DomeConnectionError):
    """The serial port disappeared or failed while it was open."""


class DomeResetError(DomeConnectionError):
    """The firmware sent its ready banner: it rebooted, LED state and settings are lost."""


class DomePortError(DomeError):
    """The serial port cannot be opened (no such device, busy, no permission)."""


class DomeHandshakeError(DomeError):
    """The device on the port does not answer the handshake as a supported dome."""


class DomeProtocolError(DomeError):
    """A line received from the dome does not follow the protocol (garbage, wrong shape)."""


class DomeCommandError(DomeError):
    """The firmware refused a command with ``ERR <code> <text>``.

    Parameters
    ----------
    code : int
        The error code of the reply (see ``docs/dome-protocol.md``).
    text : str
        The firmware's explanation.
    command : str, optional
        The command that was refused, for the message.
    """

    def __init__(self, code: int, text: str, *, command: str = "") -> None:
        self.code = int(code)
        self.text = text
        self.command = command
        where = f" {command}" if command else ""
        super().__init__(f"dome refused{where}: ERR {self.code} {text}")


class CaptureError(DomeError):
    """The capture cannot go on: camera frames missing, bad frames, unusable session folder."""


class SessionError(CaptureError):
    """A session folder that is missing, malformed or cannot be resumed."""


class DevelopError(DomeError):
    """A captured frame that cannot be read or developed."""
