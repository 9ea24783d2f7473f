"""Byte transports between the host and a dome.

A :class:`Transport` moves bytes and cuts them into lines; it knows nothing of the protocol.
The public methods log every frame at DEBUG and translate link failures into
:class:`~dome.errors.DomeDisconnectedError`; subclasses implement ``_write`` and ``_read_some``.
:class:`SerialTransport` wraps pyserial: a device path (``/dev/ttyACM0``, the simulator's pty),
a pyserial URL (``loop://``, ``socket://host:port``) or an already-open serial object.

Examples
--------
>>> t = SerialTransport("loop://", timeout=0.01)
>>> t.write(b"1 PING\\n")
>>> t.read_line(b"\\n", timeout=0.5)
b'1 PING\\n'
>>> t.read_line(b"\\n", timeout=0.01) is None
True
>>> t.close()
"""

from __future__ import annotations

import abc
import logging
import os
import stat
import time

import serial

from dome.errors import DomeDisconnectedError, DomePortError

try:  # pyserial's POSIX backend lets termios.error (not an OSError) escape from flush()
    import termios

    _LINK_ERRORS: tuple[type[BaseException], ...] = (serial.SerialException, OSError, termios.error)
except ImportError:  # pragma: no cover - Windows
    _LINK_ERRORS = (serial.SerialException, OSError)

__all__ = ["SerialTransport", "Transport", "check_port", "open_transport"]

log = logging.getLogger(__name__)


class Transport(abc.ABC):
    """A byte link with line framing. Subclasses implement :meth:`_write` and :meth:`_read_some`."""

    def __init__(self) -> None:
        self._buffer = bytearray()

    # DO NOT OVERRIDE: logging and line framing live here, once.
    def write(self, data: bytes) -> None:
        """Send ``data`` as is."""
        log.debug("WRITE %r", data)
        try:
            self._write(bytes(data))
        except _LINK_ERRORS as exc:
            raise DomeDisconnectedError(f"write to {self.name} failed: {exc}") from exc

    def read_line(self, terminator: bytes | tuple[bytes, ...], *, timeout: float,
                  max_len: int = 256) -> bytes | None:
        """Return the next line (terminator included), or ``None`` when ``timeout`` s pass first.

        ``terminator`` may be a tuple: the line then ends at the first of them. A run of
        ``max_len`` bytes without a terminator is returned as one (junk) line, so a noisy link
        can never grow the buffer without bound.
        """
        deadline = time.monotonic() + timeout
        ends = (terminator,) if isinstance(terminator, bytes) else tuple(terminator)
        while True:
            found = [(i, len(t)) for t in ends if (i := self._buffer.find(t)) >= 0]
            end, size = min(found) if found else (-1, 0)
            if end >= 0 or len(self._buffer) >= max_len:
                cut = end + size if end >= 0 else max_len
                line = bytes(self._buffer[:cut])
                del self._buffer[:cut]
                log.debug("READ %r", line)
                return line
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            try:
                chunk = self._read_some(min(left, 0.05))
            except _LINK_ERRORS as exc:
                raise DomeDisconnectedError(f"read from {self.name} failed: {exc}") from exc
            if not chunk and self._nothing_coming():
                return None
            self._buffer.extend(chunk)

    def reset_input(self) -> None:
        """Drop everything received and not yet read."""
        self._buffer.clear()
        try:
            self._reset_input()
        except _LINK_ERRORS as exc:
            raise DomeDisconnectedError(f"flush of {self.name} failed: {exc}") from exc

    @property
    def name(self) -> str:
        """Get a human-readable name of the link (the port)."""
        return type(self).__name__

    @abc.abstractmethod
    def _write(self, data: bytes) -> None: ...

    @abc.abstractmethod
    def _read_some(self, timeout: float) -> bytes:
        """Return whatever arrives within ``timeout`` s (possibly ``b""``)."""

    def _reset_input(self) -> None:
        """Drop the link's own input buffer (optional)."""

    def _nothing_coming(self) -> bool:
        """Return True when no more bytes can arrive (scripted links): a read then times out."""
        return False

    def close(self) -> None:
        """Release the link; further calls fail."""


def _open_problem(exc: BaseException) -> str:
    """Why a port did not open, once: pyserial wraps the OS error's text in its own message.

    Examples
    --------
    >>> _open_problem(OSError(2, "No such file or directory"))
    'No such file or directory'
    >>> _open_problem(ValueError("bad baud rate"))
    'bad baud rate'
    """
    errno_ = getattr(exc, "errno", None)
    if errno_:
        return os.strerror(errno_)
    return str(exc)


class SerialTransport(Transport):
    """A pyserial link.

    Parameters
    ----------
    port : str or serial.SerialBase
        A device path, a pyserial URL (``loop://``, ``socket://host:port``, ``spy://...``) or an
        open serial object (which this transport then owns and closes).
    baudrate : int
        Line speed; ignored by ptys and URLs that have none.
    timeout : float
        Longest single blocking read, in seconds (reads are polled in slices of this length).
    """

    def __init__(self, port: str | serial.SerialBase, *, baudrate: int = 115200,
                 timeout: float = 0.05) -> None:
        super().__init__()
        if timeout <= 0:
            raise ValueError(f"timeout must be > 0 s, got {timeout}")
        if isinstance(port, serial.SerialBase):
            self._serial = port
            self._port = port.port or "serial"
        elif isinstance(port, str) and port:
            self._port = port
            try:
                self._serial = serial.serial_for_url(port, baudrate=baudrate, timeout=timeout,
                                                     write_timeout=2.0, exclusive=True)
            except TypeError:  # URL handlers that do not take 'exclusive'
                self._serial = serial.serial_for_url(port, baudrate=baudrate, timeout=timeout,
                                                     write_timeout=2.0)
            except (serial.SerialException, OSError, ValueError) as exc:
                raise DomePortError(f"cannot open dome port {port}: {_open_problem(exc)}") from exc
        else:
            raise TypeError(f"port must be a device path, URL or serial object, got {port!r}")

    @property
    def name(self) -> str:
        """Get the port name or URL."""
        return self._port

    @property
    def is_open(self) -> bool:
        """Get whether the port is open."""
        return bool(self._serial.is_open)

    def _write(self, data: bytes) -> None:
        self._serial.write(data)
        self._serial.flush()

    def _read_some(self, timeout: float) -> bytes:
        self._serial.timeout = timeout
        waiting = self._serial.in_waiting
        return self._serial.read(max(1, waiting))

    def _reset_input(self) -> None:
        self._serial.reset_input_buffer()

    def close(self) -> None:
        try:
            self._serial.close()
        except _LINK_ERRORS:  # closing a vanished device
            pass


def open_transport(port: str | serial.SerialBase | Transport, **kwargs) -> Transport:
    """Return ``port`` if it is a Transport, else a :class:`SerialTransport` opened on it."""
    if isinstance(port, Transport):
        return port
    return SerialTransport(port, **kwargs)


def check_port(port: str) -> None:
    """Refuse a port that can never be a dome's: empty, a regular file or a folder, a bad URL.

    A device path must be a character device when it exists (a missing one is reported when it
    is opened: a dome may be plugged in later); a pyserial URL (``loop://``, ``socket://...``)
    must name a protocol pyserial knows. Nothing is opened.

    Raises
    ------
    DomePortError
        Naming the port and the problem.

    Examples
    --------
    >>> check_port("loop://")
    >>> check_port("/")
    Traceback (most recent call last):
    ...
    dome.errors.DomePortError: / is a folder, not a serial device
    """
    if not isinstance(port, str) or not port.strip() or any(ord(c) < 32 for c in port):
        raise DomePortError(f"must be a serial device or a pyserial URL, got {str(port)[:40]!r}")
    if "://" in port:
        try:
            serial.serial_for_url(port, do_not_open=True)
        except (ValueError, serial.SerialException) as exc:
            raise DomePortError(f"{port} is not a pyserial URL ({exc})") from None
        return
    try:
        mode = os.stat(port).st_mode
    except FileNotFoundError:
        return
    except OSError as exc:
        raise DomePortError(f"{port}: {exc.strerror or exc}") from None
    if not stat.S_ISCHR(mode):
        kind = ("a folder" if stat.S_ISDIR(mode) else "a regular file" if stat.S_ISREG(mode)
                else "not a character device")
        raise DomePortError(f"{port} is {kind}, not a serial device")
