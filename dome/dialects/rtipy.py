"""RTIPy's Arduino sketch (Palaeopi / Ashmolean, LoLShield): comma commands without a terminator.

Facts (``docs/dome-protocol.md`` §9.1): 9600 baud; the sketch reads a command with
``Serial.readString()``, which returns after one second without a new byte, so a command has no
terminator and two commands sent within that second are read as one string (the second is
lost). It echoes ``I received: <string> the instructionByte was: <first field>`` with no line
end, then acts: ``T,x,y,s`` lights the LED at column ``x``, row ``y`` for ``s`` whole seconds
inside a blocking delay (nothing is read meanwhile) and switches it off; ``L,...`` lights a
fixed LED for 60 s; ``C,...`` runs the whole capture (controller-timed). Any other first field
is only echoed. No OFF, no status, no watchdog, no banner, no shutter outside ``C``. The setup
file's layout: rows 0..7, columns 3..12, at most 72 LEDs.

The host maps rtiflow's verbs: HELLO → ``?`` (echoed, nothing else happens), ON n →
``T,x,y,hold`` (the echo is the acknowledgement; the LED is lit from the echo for ``hold``
seconds), OFF/ALLOFF → nothing (the LED goes off by itself). The camera is fired by the host.

Examples
--------
>>> codec = RtiPyCodec()
>>> codec.encode(Request(1, "ON", (11, 255)))
b'T,3,1,1'
>>> codec.answers(Request(1, "ON", (11, 255)),
...               codec.decode(b"I received: T,3,1,1 the instructionByte was: T"))
True
>>> fw = RtiPyFirmware(n_leds=72, boot_s=0.0)
>>> _ = fw.boot(now=0.0)
>>> fw.split(b"T,3,1,1", idle_s=0.5, now=1.0), fw.split(b"T,3,1,1", idle_s=1.0, now=1.0)
(([], b'T,3,1,1'), ([b'T,3,1,1'], b''))
>>> fw.handle(b"T,3,1,1", now=1.0)[0], dict(fw.lit), fw.poll(now=2.5), fw.lit
(b'I received: T,3,1,1 the instructionByte was: T', {11: 255}, None, {})
"""

from __future__ import annotations

from dome.dialects import toint
from dome.dialects.base import DialectFirmware
from dome.errors import DomeProtocolError
from dome.protocol import Codec, DomeInfo, DomeStatus, Reply, Request, register_codec

__all__ = ["RtiPyCodec", "RtiPyFirmware", "position", "READ_TIMEOUT_S"]

#: Arduino's ``Serial.readString`` returns after this long without a byte.
READ_TIMEOUT_S = 1.0
ROWS, COLUMNS, MAX_LEDS = (0, 8), (3, 13), 72


def position(led: int) -> tuple[int, int]:
    """Return ``(column, row)`` of LED ``led`` (1-based) in the setup file's layout.

    Examples
    --------
    >>> position(1), position(10), position(72)
    ((3, 0), (12, 0), (4, 7))
    """
    if not 1 <= led <= MAX_LEDS:
        raise ValueError(f"led must be in 1..{MAX_LEDS}, got {led}")
    per_row = COLUMNS[1] - COLUMNS[0]
    return COLUMNS[0] + (led - 1) % per_row, ROWS[0] + (led - 1) // per_row


def _echo(command: str) -> str:
    return f"I received: {command} the instructionByte was: {command.split(',')[0]}"


@register_codec
class RtiPyCodec(Codec):
    """The host side of RTIPy's sketch; ``hold_s`` is how long ``T`` keeps an LED on."""

    name = "rtipy"
    terminator = b"was: T"
    uses_request_ids = False
    max_line = 256
    baudrate = 9600
    verbs = frozenset({"HELLO", "ON", "OFF", "ALLOFF"})
    self_timed_leds = True

    def __init__(self, hold_s: int = 1) -> None:
        if not isinstance(hold_s, int) or not 1 <= hold_s <= 60:
            raise ValueError(f"hold_s must be whole seconds in 1..60, got {hold_s!r}")
        self.hold_s = hold_s

    @property
    def terminators(self) -> tuple[bytes, ...]:
        return (b"was: T", b"was: ?")

    def _command(self, request: Request) -> str:
        if request.verb == "HELLO":
            return "?"
        if request.verb == "ON":
            column, row = position(request.args[0])
            return f"T,{column},{row},{self.hold_s}"
        return ""

    def encode(self, request: Request) -> bytes:
        if request.verb not in self.verbs:
            raise ValueError(f"the {self.name} dialect has no {request.verb}")
        return self._command(request).encode("ascii")

    def expects_reply(self, request: Request) -> bool:
        return request.verb in ("HELLO", "ON")

    def decode(self, line: bytes) -> Reply:
        text = line.decode("ascii", "replace")
        start = text.rfind("I received: ")
        if start < 0:
            raise DomeProtocolError(f"not an echo of RTIPy's sketch: {text[:40]!r}")
        return Reply(0, True, {"text": text[start:]})

    def answers(self, request: Request, message: Reply) -> bool:
        # two commands read as one string act as the first: its echo starts the same way
        return message.fields.get("text", "").startswith(f"I received: {self._command(request)}")

    def reply_wait(self, request: Request) -> float:
        return READ_TIMEOUT_S

    def busy_after(self, request: Request) -> float:
        return float(self.hold_s) if request.verb == "ON" else 0.0

    def parse_info(self, fields: dict[str, str]) -> DomeInfo:
        return DomeInfo("RTIPy", "-", MAX_LEDS, 1, frozenset())

    def parse_status(self, reply: Reply) -> DomeStatus:
        raise DomeProtocolError("RTIPy's sketch has no status query")


class RtiPyFirmware(DialectFirmware):
    """The sketch's behaviour on the line; ``read_timeout_s`` is readString's silence."""

    def __init__(self, *, read_timeout_s: float = READ_TIMEOUT_S, **options) -> None:
        super().__init__(**options)
        if self.n_leds > MAX_LEDS:
            raise ValueError(f"n_leds must be at most {MAX_LEDS} for RTIPy's layout")
        self.read_timeout_s = float(read_timeout_s)
        self.codec = RtiPyCodec()
        self._off_at: float | None = None
        self._by_position = {position(i): i for i in range(1, self.n_leds + 1)}

    def split(self, buffer: bytes, *, idle_s: float, now: float) -> tuple[list[bytes], bytes]:
        """One string: everything that came until the line was silent for the read timeout."""
        if not self.ready:
            return [], b""  # the bootloader drops them
        if self.busy(now) or not buffer or idle_s < self.read_timeout_s:
            return [], buffer
        return [buffer], b""

    def tick(self, now: float) -> None:
        if self._off_at is not None and now >= self._off_at:
            self.lit.clear()
            self._off_at = None
        return None

    def boot(self, *, now: float) -> bytes | None:
        self._off_at = None
        return super().boot(now=now)

    def handle(self, line: bytes, *, now: float) -> tuple[bytes, float] | None:
        if not self.ready:
            return None
        text = line.decode("ascii", "replace")
        fields = text.split(",")
        echo = _echo(text).encode("ascii", "replace")
        if fields[0] == "T":
            column, row, hold = (toint(fields[i]) if len(fields) > i else 0 for i in (1, 2, 3))
            led = self._by_position.get((column, row))
            self.lit = {led: 255} if led else {}
            self._off_at = now + max(0, hold)
            self.busy_until = self._off_at
        elif fields[0] == "L":
            led = self._by_position.get((3, 0))
            self.lit = {led: 255} if led else {}
            self._off_at = self.busy_until = now + 60.0
            echo += b"I should be lighting an LED right now!"
        return echo, 0.0


FIRMWARE = RtiPyFirmware
