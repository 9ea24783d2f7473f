"""The dome driver: LED and shutter commands in domain terms over any :class:`Transport`.

:class:`Dome` validates every argument before a byte is written, gives every command a request
id, waits for exactly the reply with that id (skipping garbage and stale lines), resends the
*same* request id when a reply is lost (the firmware answers a repeated id from its cache
without executing it twice, so even SHUTTER is safe to resend; a dialect without ids gets a
SHUTTER or RUN once, :meth:`dome.protocol.Codec.resend_safe`), and notices a firmware reset by
its ready banner. Leaving the ``with`` block always switches every LED off.

Examples
--------
>>> from dome.testing import expected_exchange
>>> with expected_exchange([(b"1 ON 3 200\\n", b"1 OK led=3 level=200\\n")], n_leds=8) as dome:
...     dome.led_on(3, level=200)
>>> with expected_exchange([], n_leds=8) as dome:
...     dome.led_on(9)
Traceback (most recent call last):
...
ValueError: led must be in 1..8, got 9
"""

from __future__ import annotations

import logging
import random
import time
from collections.abc import Callable

import serial

from dome.errors import (
    DomeCommandError,
    DomeDisconnectedError,
    DomeError,
    DomeHandshakeError,
    DomePortError,
    DomeProtocolError,
    DomeResetError,
    DomeTimeoutError,
)
from dome.protocol import Banner, Codec, DomeInfo, DomeStatus, Reply, Request, get_codec
from dome.transport import SerialTransport, Transport

__all__ = ["Dome", "ExchangeHook"]

log = logging.getLogger(__name__)

#: ``hook(event, line)`` with event one of sent, reply, error, garbage, stale, banner, timeout.
ExchangeHook = Callable[[str, str], None]

LEVEL_RANGE = (1, 255)
PULSE_RANGE_MS = (1, 10_000)
WATCHDOG_RANGE_MS = (100, 600_000)


def _check_int(name: str, value: object, low: int, high: int) -> int:
    if not isinstance(value, int) or isinstance(value, bool):
        raise TypeError(f"{name} must be an integer, got {value!r}")
    if not low <= value <= high:
        raise ValueError(f"{name} must be in {low}..{high}, got {value}")
    return value


class Dome:
    """A light dome behind a transport.

    Parameters
    ----------
    transport : Transport
        The byte link (see :meth:`open` for the usual way to get one).
    codec : Codec or str, optional
        The dialect; default rtidome.
    n_leds : int, optional
        LED count, if known before the handshake (:meth:`hello` sets it).
    timeout : float
        Seconds to wait for one reply before resending.
    retries : int
        Resends of the same request before :class:`~dome.errors.DomeTimeoutError`.
    on_exchange : callable, optional
        ``hook(event, line)`` called for every line sent and received (the capture journal).
    reopen : callable, optional
        Returns a fresh transport on the same port; enables :meth:`reconnect`.
    first_rid : int, optional
        First request id; default random, so two host processes never reuse a cached id.
    """

    def __init__(self, transport: Transport, *, codec: Codec | str | None = None,
                 n_leds: int | None = None, timeout: float = 0.5, retries: int = 3,
                 on_exchange: ExchangeHook | None = None,
                 reopen: Callable[[], Transport] | None = None, first_rid: int | None = None) -> None:
        if timeout <= 0:
            raise ValueError(f"timeout must be > 0 s, got {timeout}")
        _check_int("retries", retries, 0, 100)
        if n_leds is not None:
            _check_int("n_leds", n_leds, 1, 10_000)
        self._transport = transport
        self._codec = get_codec(codec)
        self._n_leds = n_leds
        self._timeout = float(timeout)
        self._retries = retries
        self._reopen = reopen
        self.on_exchange = on_exchange
        self._rid = (first_rid if first_rid is not None else random.randint(1, 60_000)) - 1
        self._info: DomeInfo | None = None
        self._watchdog_ms: int | None = None
        self._resets = 0
        self._closed = False
        self._quiet_until = 0.0  # the firmware reads nothing before then (busy in a delay)

    # -- construction ----------------------------------------------------------------------------
    @classmethod
    def open(cls, port: str | serial.SerialBase, *, codec: Codec | str | None = None,
             baudrate: int | None = None, timeout: float = 0.5, retries: int = 3,
             ready_timeout: float = 3.0, watchdog_ms: int | None = None,
             on_exchange: ExchangeHook | None = None) -> Dome:
        """Open ``port``, wait until the dome answers the handshake, and return the driver.

        Raises
        ------
        DomePortError
            The port cannot be opened.
        DomeHandshakeError
            Nothing on the port answers HELLO as a dome within ``ready_timeout`` s.
        """
        if watchdog_ms is not None:
            _check_int("watchdog_ms", watchdog_ms, *WATCHDOG_RANGE_MS)
        if ready_timeout <= 0:
            raise ValueError(f"ready_timeout must be > 0 s, got {ready_timeout}")
        codec = get_codec(codec)
        baudrate = baudrate or codec.baudrate
        transport = SerialTransport(port, baudrate=baudrate)
        reopen = (lambda: SerialTransport(port, baudrate=baudrate)) if isinstance(port, str) else None
        dome = cls(transport, codec=codec, timeout=timeout, retries=retries,
                   on_exchange=on_exchange, reopen=reopen)
        try:
            dome.recover(timeout=ready_timeout)  # handshake; reopens if the port drops meanwhile
            if watchdog_ms is not None:
                dome.set_watchdog(watchdog_ms)
        except BaseException:
            dome._transport.close()
            raise
        dome._resets = 0  # a boot banner while opening is no reset
        return dome

    # -- properties ------------------------------------------------------------------------------
    @property
    def info(self) -> DomeInfo | None:
        """Get what the last handshake reported (model, firmware, LED count), or None."""
        return self._info

    @property
    def n_leds(self) -> int | None:
        """Get the number of LEDs (from the handshake, or as given)."""
        return self._n_leds

    @property
    def port(self) -> str:
        """Get the name of the port the dome is on."""
        return self._transport.name

    @property
    def watchdog_ms(self) -> int | None:
        """Get the firmware watchdog period this driver set (re-applied after a reset)."""
        return self._watchdog_ms

    @property
    def codec(self) -> Codec:
        """Get the dialect's codec."""
        return self._codec

    @property
    def capabilities(self) -> frozenset[str]:
        """Get what the dome can do (``shutter``, ``status``, ``watchdog``, ``level``...)."""
        return self._info.capabilities if self._info is not None else frozenset()

    @property
    def resets(self) -> int:
        """Measure how many firmware resets (ready banners) the driver has seen."""
        return self._resets

    # -- the commands ----------------------------------------------------------------------------
    def hello(self) -> DomeInfo:
        """Run the handshake once and return the :class:`~dome.protocol.DomeInfo`."""
        reply = self._exchange("HELLO")
        info = self._codec.parse_info(reply.fields)
        if info.protocol != 1:
            raise DomeHandshakeError(f"dome on {self.port} speaks protocol {info.protocol}, need 1")
        self._info, self._n_leds = info, info.n_leds
        setup = self._codec.setup_bytes()
        if setup:
            self._hook("sent", setup)
            self._transport.write(setup)
        return info

    def handshake(self, *, ready_timeout: float = 3.0) -> DomeInfo:
        """Say HELLO until the dome answers (it may still be booting), for ``ready_timeout`` s."""
        deadline = time.monotonic() + ready_timeout
        problem = "no reply"
        while True:
            try:
                return self.hello()
            except (DomeResetError, DomeTimeoutError, DomeProtocolError) as exc:
                problem = str(exc)
            except DomeCommandError as exc:
                raise DomeHandshakeError(f"device on {self.port} refused the handshake: {exc}") from exc
            if time.monotonic() >= deadline:
                raise DomeHandshakeError(
                    f"no dome answers the handshake on {self.port} within {ready_timeout:g} s "
                    f"({problem})")

    def led_on(self, led: int, *, level: int = 255) -> None:
        """Switch LED ``led`` (1-based) on at ``level`` (1..255); other LEDs stay as they are."""
        self._check_led(led)
        _check_int("level", level, *LEVEL_RANGE)
        self._exchange("ON", led, level)

    def led_off(self, led: int) -> None:
        """Switch LED ``led`` off."""
        self._check_led(led)
        self._exchange("OFF", led)

    def all_off(self) -> None:
        """Switch every LED off."""
        self._exchange("ALLOFF")

    def shutter(self, *, pulse_ms: int = 100) -> int:
        """Close the camera's remote-release contact for ``pulse_ms``; return the shot counter."""
        _check_int("pulse_ms", pulse_ms, *PULSE_RANGE_MS)
        reply = self._exchange("SHUTTER", pulse_ms, extra_wait=pulse_ms / 1000)
        try:
            return int(reply.fields.get("shots", "-1"))
        except ValueError:
            raise DomeProtocolError(f"SHUTTER reply has a bad shots= field: {reply}") from None

    def status(self) -> DomeStatus:
        """Measure the dome's state: lit LEDs, shutter count, watchdog period and trips."""
        return self._codec.parse_status(self._exchange("STATUS"))

    def ping(self) -> None:
        """Send a no-op that feeds the firmware watchdog (nothing, in a dialect without one)."""
        if "PING" in self._codec.verbs:
            self._exchange("PING")

    def set_watchdog(self, period_ms: int) -> None:
        """Set the firmware watchdog: LEDs go off after ``period_ms`` without a host line.

        A dialect without a watchdog only records the period (the keepalive rate).
        """
        _check_int("period_ms", period_ms, *WATCHDOG_RANGE_MS)
        if "WATCHDOG" in self._codec.verbs:
            self._exchange("WATCHDOG", period_ms)
        self._watchdog_ms = period_ms

    def reset(self, *, ready_timeout: float = 5.0) -> DomeInfo:
        """Reboot the firmware, wait for its banner and handshake again."""
        try:
            self._exchange("RESET")
        except DomeResetError:
            pass
        return self.recover(timeout=ready_timeout)

    # -- recovery --------------------------------------------------------------------------------
    def reconnect(self, *, timeout: float = 10.0) -> DomeInfo:
        """Close and reopen the port (a pulled cable), handshake, re-apply the watchdog."""
        if self._reopen is None:
            raise DomeDisconnectedError(f"dome on {self.port} is gone and cannot be reopened")
        deadline = time.monotonic() + timeout
        while True:
            self._transport.close()
            try:
                self._transport = self._reopen()
                return self._resync(max(0.5, deadline - time.monotonic()))
            except (DomePortError, DomeDisconnectedError, DomeHandshakeError) as exc:
                # a handshake error here is a dome still booting behind a port that came back
                if time.monotonic() >= deadline:
                    raise DomeDisconnectedError(f"{exc}; gave up after {timeout:g} s") from exc
                time.sleep(0.1)

    def recover(self, *, timeout: float = 10.0) -> DomeInfo:
        """Bring the link back after a connection error: handshake (reopening if needed)."""
        try:
            return self._resync(timeout)
        except DomeDisconnectedError:
            return self.reconnect(timeout=timeout)

    def _resync(self, timeout: float) -> DomeInfo:
        deadline = time.monotonic() + timeout
        while True:
            info = self.handshake(ready_timeout=max(0.1, deadline - time.monotonic()))
            if self._watchdog_ms is None:
                return info
            try:
                self.set_watchdog(self._watchdog_ms)
                return info
            except (DomeResetError, DomeTimeoutError):  # another fault right after the handshake
                if time.monotonic() >= deadline:
                    raise

    def close(self) -> None:
        """Switch every LED off (best effort) and release the port."""
        if self._closed:
            return
        self._closed = True
        try:
            self.all_off()
        except DomeError as exc:
            log.warning("could not switch the LEDs off on %s: %s", self.port, exc)
        finally:
            self._transport.close()

    def __enter__(self) -> Dome:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    # -- the exchange ----------------------------------------------------------------------------
    def _check_led(self, led: int) -> None:
        if self._n_leds is None:
            raise DomeHandshakeError("LED count unknown: run the handshake (hello) first")
        _check_int("led", led, 1, self._n_leds)

    def _next_rid(self) -> int:
        self._rid = self._rid % 65535 + 1
        return self._rid

    def _hook(self, event: str, line: bytes | str) -> None:
        if self.on_exchange is not None:
            text = line.decode("ascii", "backslashreplace") if isinstance(line, bytes) else line
            self.on_exchange(event, text.rstrip("\r\n"))

    def _exchange(self, verb: str, *args: int, extra_wait: float = 0.0) -> Reply:
        if self._closed and verb != "ALLOFF":
            raise DomeDisconnectedError(f"dome on {self.port} is closed")
        codec = self._codec
        if verb not in codec.verbs:
            raise DomeCommandError(10, f"the {codec.name} dialect has no {verb}", command=verb)
        request = Request(self._next_rid(), verb, tuple(args))
        data = codec.encode(request)
        wait = self._timeout + extra_wait + codec.reply_wait(request)
        if not data:  # the dialect has nothing to send for it (an LED that goes off by itself)
            return Reply(request.rid, True)
        tries = 0
        for _ in range(self._retries + 1):
            tries += 1
            if (idle := self._quiet_until - time.monotonic()) > 0:
                time.sleep(idle)  # the firmware is in a delay: what it gets now is lost or glued
            self._hook("sent", data)
            self._transport.write(data)
            if not codec.expects_reply(request):
                self._quiet_until = time.monotonic() + codec.busy_after(request)
                return Reply(request.rid, True)
            reply = self._await(request, wait)
            if reply is None:
                if not codec.resend_safe(request):
                    break  # a resend would execute it again: the caller learns it may have run
                continue
            if reply.ok:
                self._quiet_until = time.monotonic() + codec.busy_after(request)
                return reply
            raise DomeCommandError(reply.code or 0, reply.text, command=str(request))
        self._hook("timeout", str(request))
        once = "" if codec.resend_safe(request) else f" (not resent: the {codec.name} dialect would run it again)"
        raise DomeTimeoutError(f"no reply to {request} from the dome on {self.port} after "
                               f"{tries} {'try' if tries == 1 else 'tries'} of {self._timeout:g} s{once}")

    def _await(self, request: Request, timeout: float) -> Reply | None:
        """Return the reply to ``request``, or None when it is time to resend."""
        deadline = time.monotonic() + timeout
        codec = self._codec
        while (left := deadline - time.monotonic()) > 0:
            line = self._transport.read_line(codec.terminators, timeout=left,
                                             max_len=codec.max_line)
            if line is None:
                return None
            try:
                message = codec.decode(line)
            except DomeProtocolError:
                self._hook("garbage", line)
                continue
            if isinstance(message, Banner):
                self._hook("banner", line)
                self._resets += 1
                raise DomeResetError(f"dome on {self.port} rebooted while {request} was pending")
            if not message.ok and message.rid == 0 and message.code == 12:
                self._hook("error", line)  # our line arrived mangled: resend now
                return None
            if not codec.answers(request, message):
                self._hook("stale", line)
                continue
            self._hook("reply" if message.ok else "error", line)
            return message
        return None

