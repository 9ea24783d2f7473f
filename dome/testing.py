"""Scripted byte exchanges for driver tests (the idea of pymeasure's ``expected_protocol``).

:func:`expected_exchange` hands out a :class:`~dome.driver.Dome` on a :class:`ScriptedTransport`
that checks every byte the driver writes against a script of ``(sent, received)`` pairs and
fails, at the end of the block, if any pair was left unused or any reply left unread. A pair
with ``sent=None`` is a line the dome sends on its own (a ready banner); ``received=None`` is a
reply that never comes (the driver then times out at once: a script never sleeps).

Examples
--------
>>> script = [(b"1 HELLO\\n", b"1 OK model=X fw=2 leds=4 proto=1\\n"),
...           (b"2 SHUTTER 50\\n", None),              # reply lost ...
...           (b"2 SHUTTER 50\\n", b"2 OK shots=1\\n")] # ... same request id resent
>>> with expected_exchange(script) as dome:
...     dome.hello().n_leds, dome.shutter(pulse_ms=50)
(4, 1)
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence

from dome.driver import Dome
from dome.transport import Transport

__all__ = ["ScriptedTransport", "expected_exchange"]

Pair = tuple[bytes | None, bytes | None]


class ScriptedTransport(Transport):
    """A transport that plays a script of ``(sent, received)`` byte pairs, strictly in order."""

    def __init__(self, pairs: Sequence[Pair]) -> None:
        super().__init__()
        self._pairs = list(pairs)
        self._index = 0
        self._rx = bytearray()
        self._queue_unsolicited()

    @property
    def name(self) -> str:
        """Get the name of this link ('script')."""
        return "script"

    def _queue_unsolicited(self) -> None:
        while self._index < len(self._pairs) and self._pairs[self._index][0] is None:
            self._rx.extend(self._pairs[self._index][1] or b"")
            self._index += 1

    def _write(self, data: bytes) -> None:
        if self._index >= len(self._pairs):
            raise AssertionError(f"unexpected write {data!r}: the script has no pairs left")
        sent, received = self._pairs[self._index]
        if data != sent:
            raise AssertionError(f"pair {self._index}: driver wrote {data!r}, script expects {sent!r}")
        self._index += 1
        self._rx.extend(received or b"")
        self._queue_unsolicited()

    def _read_some(self, timeout: float) -> bytes:
        data, self._rx = bytes(self._rx), bytearray()
        return data

    def _nothing_coming(self) -> bool:
        return not self._rx

    def check_done(self) -> None:
        """Raise AssertionError if pairs are left or received bytes were never read."""
        if self._index != len(self._pairs):
            raise AssertionError(f"unprocessed script pairs remain from {self._index}: "
                                 f"{self._pairs[self._index:]!r} (a command was never sent?)")
        unread = bytes(self._rx) + bytes(self._buffer)
        if unread:
            raise AssertionError(f"the driver never read {unread!r} (a reply was not awaited?)")


@contextlib.contextmanager
def expected_exchange(pairs: Sequence[Pair], *, first_rid: int = 1, **dome_options) -> Iterator[Dome]:
    """Yield a :class:`Dome` on a scripted link; on a clean exit, check the script was used up.

    Parameters
    ----------
    pairs : sequence of (bytes or None, bytes or None)
        The script, as the wire carries it (terminators included).
    first_rid : int
        First request id the driver uses (default 1, so scripts are readable).
    **dome_options
        Passed on to :class:`Dome` (``n_leds``, ``codec``, ``timeout``, ``retries``...).
    """
    transport = ScriptedTransport(pairs)
    dome_options.setdefault("timeout", 0.05)
    dome = Dome(transport, first_rid=first_rid, **dome_options)
    yield dome
    transport.check_done()
