"""rtiacquire's light controller: a "USB I/O 24R1" board, 24 digital lines in three 8-bit ports.

Facts (``docs/dome-protocol.md`` §9.3): 38400 baud; ``?`` is answered ``USB I/O 24R1`` CR LF
(the only reply the board ever gives); ``!A\\x00`` ``!B\\x00`` ``!C\\x00`` make every line of
ports A, B, C an output; ``A<byte>`` ``B<byte>`` ``C<byte>`` set the ports. A light is a triple
of port bytes (rtiacquire's ``led-maps.txt``: named sections of ``0xAA, 0xBB, 0xCC`` lines, one
per light), all off is ``0x00, 0x00, 0x00``. No acknowledgement, no shutter (rtiacquire fires the
camera over USB with libgphoto2), no watchdog, no status.

The host writes the port directions again with every light (a board that browned out has lost
them, and says nothing), and ends every write with ``?``: the board handles its bytes in order,
so its identity reply is the acknowledgement that the lights are set — the only one it can give.
A write lost to a reset is sent again when that reply does not come.

Examples
--------
>>> codec = UsbIo24Codec()
>>> codec.encode(Request(1, "ON", (10, 255)))
b'!A\\x00!B\\x00!C\\x00A\\x00B\\x02C\\x00?'
>>> fw = UsbIo24Firmware(n_leds=24, boot_s=0.0)
>>> _ = fw.boot(now=0.0)
>>> frames, rest = fw.split(codec.encode(Request(1, "ON", (10, 255))), idle_s=0.0, now=0.0)
>>> [fw.handle(f, now=0.0) for f in frames][-1], fw.lit, rest
((b'USB I/O 24R1\\r\\n', 0.0), {10: 255}, b'')
>>> fw.handle(b"?", now=0.0)
(b'USB I/O 24R1\\r\\n', 0.0)
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

from dome.dialects.base import DialectFirmware
from dome.errors import DomeProtocolError
from dome.protocol import Codec, DomeInfo, DomeStatus, Reply, Request, register_codec

__all__ = ["IDENTITY", "UsbIo24Codec", "UsbIo24Firmware", "default_map", "read_led_map"]

IDENTITY = "USB I/O 24R1"
DIRECTIONS = b"!A\x00!B\x00!C\x00"  # every line an output
Triple = tuple[int, int, int]


def default_map(count: int = 24) -> list[Triple]:
    """Return one line per light: light ``i`` (1-based) on bit ``(i-1) % 8`` of port A, B or C.

    Examples
    --------
    >>> default_map()[0], default_map()[8], default_map()[23]
    ((1, 0, 0), (0, 1, 0), (0, 0, 128))
    """
    if not 1 <= count <= 24:
        raise ValueError(f"count must be in 1..24, got {count}")
    return [tuple(1 << (i % 8) if i // 8 == port else 0 for port in range(3)) for i in range(count)]


def read_led_map(path, section: str) -> list[Triple]:
    """Return the lights of ``section`` in an rtiacquire ``led-maps.txt`` style file.

    Sections start with a line ``** name **``; each light is a line of three bytes
    ``0x01, 0x08, 0x00``. Raises ``ValueError`` naming the file and line otherwise.
    """
    path = Path(path)
    lights: list[Triple] | None = None
    for number, raw in enumerate(path.read_text(encoding="ascii").splitlines(), 1):
        line = raw.strip()
        if not line:
            continue
        head = re.fullmatch(r"\*\*\s*(.*?)\s*\*\*", line)
        if head:
            if lights is not None:
                break
            lights = [] if head.group(1) == section else None
            continue
        if lights is not None:
            parts = [p.strip() for p in line.split(",")]
            if len(parts) != 3 or not all(re.fullmatch(r"0[xX][0-9a-fA-F]{1,2}", p) for p in parts):
                raise ValueError(f"{path}:{number}: a light must be three bytes 0xNN, got {line[:40]!r}")
            lights.append(tuple(int(p, 16) for p in parts))
    if not lights:
        raise ValueError(f"{path}: no lights in section {section!r}")
    return lights


def _ports(triple: Triple) -> bytes:
    return b"".join(port + bytes([value]) for port, value in zip((b"A", b"B", b"C"), triple))


@register_codec
class UsbIo24Codec(Codec):
    """The host side of the USB I/O 24R1 board. ``led_map``: one port triple per light."""

    name = "usbio24"
    terminator = b"\r\n"
    uses_request_ids = False
    max_line = 64
    baudrate = 38400
    verbs = frozenset({"HELLO", "ON", "OFF", "ALLOFF"})

    def __init__(self, led_map: Sequence[Triple] | None = None) -> None:
        self.led_map = [tuple(t) for t in (led_map or default_map())]

    def encode(self, request: Request) -> bytes:
        if request.verb == "HELLO":
            return b"?"
        if request.verb == "ON":
            if not 1 <= request.args[0] <= len(self.led_map):
                raise ValueError(f"led must be in 1..{len(self.led_map)}, got {request.args[0]}")
            state = _ports(self.led_map[request.args[0] - 1])
        elif request.verb in ("OFF", "ALLOFF"):
            state = _ports((0, 0, 0))
        else:
            raise ValueError(f"the {self.name} dialect has no {request.verb}")
        return DIRECTIONS + state + b"?"  # the identity reply comes once the writes are done

    def decode(self, line: bytes) -> Reply:
        text = line.decode("ascii", "replace").rstrip("\r\n")
        if not text or any(not " " <= ch <= "~" for ch in text):
            raise DomeProtocolError(f"line noise from the board: {line[:40]!r}")
        return Reply(0, True, {"text": text})

    def answers(self, request: Request, message: Reply) -> bool:
        return message.fields.get("text") == IDENTITY

    def setup_bytes(self) -> bytes:
        return DIRECTIONS

    def parse_info(self, fields: dict[str, str]) -> DomeInfo:
        return DomeInfo(IDENTITY, "-", len(self.led_map), 1, frozenset())

    def parse_status(self, reply: Reply) -> DomeStatus:
        raise DomeProtocolError("the USB I/O 24R1 board has no status query")


class UsbIo24Firmware(DialectFirmware):
    """The board: three ports of 8 lines, inputs at power-up; the dome's lights on its lines."""

    def __init__(self, *, led_map: Sequence[Triple] | None = None, **options) -> None:
        super().__init__(**options)
        self.led_map = [tuple(t) for t in (led_map or default_map(min(24, self.n_leds)))]
        if len(self.led_map) < self.n_leds:
            raise ValueError(f"the LED map has {len(self.led_map)} lights, the dome {self.n_leds}")
        self.codec = UsbIo24Codec(self.led_map)
        self._reset_ports()

    def _reset_ports(self) -> None:
        self.ports = [0, 0, 0]
        self.directions = [0xFF, 0xFF, 0xFF]  # inputs: nothing driven

    def boot(self, *, now: float) -> bytes | None:
        self._reset_ports()
        return super().boot(now=now)

    def split(self, buffer: bytes, *, idle_s: float, now: float) -> tuple[list[bytes], bytes]:
        """Cut the bytes into the board's commands: ``?``, ``!`` port dir, port value."""
        if not self.ready:
            return [], b""
        frames, i = [], 0
        while i < len(buffer):
            ch = buffer[i:i + 1]
            size = 1 if ch == b"?" else 3 if ch == b"!" else 2 if ch in (b"A", b"B", b"C") else 0
            if size == 0:  # a byte the board does not know: skipped
                i += 1
                continue
            if i + size > len(buffer):
                break
            frames.append(buffer[i:i + size])
            i += size
        return frames, buffer[i:]

    #: Its only reply can be lost; a write that never arrives is what a reset does (below).
    drops_commands = False

    def fault_point(self, frame: bytes) -> bool:
        """Faults strike the identity query and port A's writes: about one per host command."""
        return frame[:1] in (b"?", b"A")

    def event(self, frame: bytes) -> str:
        return frame[:1].decode("ascii") + frame[1:].hex()

    def handle(self, line: bytes, *, now: float) -> tuple[bytes, float] | None:
        if not self.ready:
            return None
        if line == b"?":
            return f"{IDENTITY}\r\n".encode("ascii"), 0.0
        if line[:1] == b"!" and line[1:2] in (b"A", b"B", b"C"):
            self.directions[b"ABC".index(line[1:2])] = line[2]
        elif line[:1] in (b"A", b"B", b"C"):
            self.ports[b"ABC".index(line[:1])] = line[1]
        self._update()
        return b"", 0.0

    def _update(self) -> None:
        driven = [value & ~direction & 0xFF for value, direction in zip(self.ports, self.directions)]
        self.lit = {i: 255 for i, triple in enumerate(self.led_map[:self.n_leds], 1)
                    if any(triple) and all(d & t == t for d, t in zip(driven, triple))}


FIRMWARE = UsbIo24Firmware
