"""The "RTI v1.0" Arduino sketch (Sjors H. Nab, 2024): ``<cmd,arg>`` frames, text replies.

Facts (``docs/dome-protocol.md`` §9.2): 9600 baud; a command is ``<`` fields ``>``, fields split
on ``,`` and read with ``atoi``, at most 31 characters kept; bytes outside ``<...>`` are
ignored. ``<0>`` all off, ``<1>`` all on, ``<3,n>`` LED ``n`` alone (0-based: row ``n/8``,
column ``n%8`` of an 8x8 matrix), ``<6>`` shutter: the camera pin high 50 ms, then 500 ms
"camera processing", then the reply. Replies are lines ``<...>`` ending in CR LF; switching an
LED prints "<UV Turned off.>" and "<All lights turned off.>" before its own line. No request
ids, no status, no watchdog, no levels. At boot the sketch switches **every LED on** and prints
a banner ("RTI-Dome intialized", sic).

The host maps rtiflow's verbs: HELLO and OFF/ALLOFF → ``<0>`` (the answer "<All lights turned
off.>" identifies the sketch and leaves the dome dark), ON n → ``<3,n-1>``, SHUTTER → ``<6>``.

Examples
--------
>>> codec = RtiV1Codec()
>>> codec.encode(Request(1, "ON", (17, 255)))
b'<3,16>'
>>> request = Request(2, "ON", (17, 255))
>>> codec.answers(request, codec.decode(b"<Single LED turned on, number: 16, row: 2, column: 0>\\r\\n"))
True
>>> fw = RtiV1Firmware(n_leds=64, boot_s=0.0)
>>> fw.boot(now=0.0).splitlines()[3], len(fw.lit)   # boots with every LED on
(b'RTI-Dome intialized', 64)
>>> fw.split(b"junk<3,16><6", idle_s=0.0, now=1.0)
([b'<3,16>'], b'<6')
>>> fw.handle(b"<3,16>", now=1.0)[0].splitlines()[-1], fw.lit
(b'<Single LED turned on, number: 16, row: 2, column: 0>', {17: 255})
"""

from __future__ import annotations

from dome.dialects import toint
from dome.dialects.base import DialectFirmware
from dome.errors import DomeProtocolError
from dome.protocol import Banner, Codec, DomeInfo, DomeStatus, Reply, Request, register_codec

__all__ = ["RtiV1Codec", "RtiV1Firmware"]

N_LEDS = 64
SHUTTER_S = 0.05 + 0.5  # pin high 50 ms, then the sketch's fixed 500 ms camera processing
BANNER = ("===================", "RTI-Dome intialized", "Software Version: 1.0",
          "===================")
OFF_TEXT = "All lights turned off."


@register_codec
class RtiV1Codec(Codec):
    """The host side of the "RTI v1.0" sketch."""

    name = "rti-v1"
    terminator = b"\n"
    uses_request_ids = False
    max_line = 128
    baudrate = 9600
    verbs = frozenset({"HELLO", "ON", "OFF", "ALLOFF", "SHUTTER"})

    def encode(self, request: Request) -> bytes:
        if request.verb == "ON":
            if not 1 <= request.args[0] <= N_LEDS:
                raise ValueError(f"led must be in 1..{N_LEDS}, got {request.args[0]}")
            return f"<3,{request.args[0] - 1}>".encode("ascii")
        if request.verb == "SHUTTER":
            return b"<6>"
        if request.verb in ("HELLO", "OFF", "ALLOFF"):
            return b"<0>"
        raise ValueError(f"the {self.name} dialect has no {request.verb}")

    def decode(self, line: bytes) -> Reply | Banner:
        try:
            text = line.decode("ascii").rstrip("\r\n")
        except UnicodeDecodeError:
            raise DomeProtocolError(f"non-ASCII bytes in line {line[:40]!r}") from None
        if text == BANNER[1]:
            return Banner({"model": "RTI v1.0"})
        if len(text) >= 2 and text[0] == "<" and text[-1] == ">" and "<" not in text[1:]:
            inner = text[1:-1]
            if inner.startswith("INCORRECT FUNCTION CALL"):
                return Reply(0, False, code=10, text=inner)
            return Reply(0, True, {"text": inner})
        raise DomeProtocolError(f"not a <...> reply of the RTI v1.0 sketch: {text[:40]!r}")

    def answers(self, request: Request, message: Reply) -> bool:
        if not message.ok:
            return True
        text = message.fields.get("text", "")
        if request.verb == "ON":
            return text.startswith(f"Single LED turned on, number: {request.args[0] - 1},")
        if request.verb == "SHUTTER":
            return text == "Shutter triggered."
        return text == OFF_TEXT

    def reply_wait(self, request: Request) -> float:
        return SHUTTER_S if request.verb == "SHUTTER" else 0.0

    def parse_info(self, fields: dict[str, str]) -> DomeInfo:
        return DomeInfo("RTI v1.0", "1.0", N_LEDS, 1, frozenset({"shutter"}))

    def parse_status(self, reply: Reply) -> DomeStatus:
        raise DomeProtocolError("the RTI v1.0 sketch has no status query")


class RtiV1Firmware(DialectFirmware):
    """The sketch's behaviour on the line (``n_leds`` wired, at most 64)."""

    drops_commands = False  # its replies are what a fault loses; a lost command is a boot drop

    def __init__(self, **options) -> None:
        super().__init__(**options)
        if self.n_leds > N_LEDS:
            raise ValueError(f"n_leds must be at most {N_LEDS} for the RTI v1.0 sketch")
        self.codec = RtiV1Codec()
        self._frame: bytearray | None = None

    def on_ready(self, now: float) -> bytes:
        self.lit = {i: 255 for i in range(1, self.n_leds + 1)}  # setup() lights everything
        lines = ["<UV Turned off.>", "<All lights turned on.>", *BANNER]
        return "".join(f"{line}\r\n" for line in lines).encode("ascii")

    def split(self, buffer: bytes, *, idle_s: float, now: float) -> tuple[list[bytes], bytes]:
        """Read up to one whole ``<...>`` frame, as the sketch's loop does between commands."""
        if not self.ready:
            return [], b""  # bytes that come while booting are lost
        if self.busy(now):
            return [], buffer  # inside a delay: the bytes wait in the serial buffer
        for i, byte in enumerate(buffer):
            ch = bytes([byte])
            if self._frame is None:
                if ch == b"<":
                    self._frame = bytearray()
            elif ch == b">":
                frame, self._frame = b"<" + bytes(self._frame) + b">", None
                return [frame], bytes(buffer[i + 1:])
            elif len(self._frame) < 31:
                self._frame += ch
            else:  # a full buffer keeps overwriting its last character
                self._frame[-1:] = ch
        return [], b""

    def handle(self, line: bytes, *, now: float) -> tuple[bytes, float] | None:
        if not self.ready:
            return None
        fields = line[1:-1].decode("ascii", "replace").split(",")
        function = toint(fields[0]) if fields[0] else 0
        arg = toint(fields[1]) if len(fields) > 1 else 0
        off = "<UV Turned off.>\r\n<All lights turned off.>\r\n"
        if function == 0:
            self.lit.clear()
            return off.encode(), 0.0
        if function == 1:
            self.lit = {i: 255 for i in range(1, self.n_leds + 1)}
            return b"<UV Turned off.>\r\n<All lights turned on.>\r\n", 0.0
        if function == 3:
            self.lit.clear()
            if 0 <= arg < self.n_leds:
                self.lit[arg + 1] = 255
            text = f"<Single LED turned on, number: {arg}, row: {arg // 8}, column: {arg % 8}>"
            return (off + text + "\r\n").encode(), 0.0
        if function == 6:
            self.fire(50)
            self.busy_until = now + SHUTTER_S
            return b"<Shutter triggered.>\r\n", SHUTTER_S
        if function in (2, 4, 5):  # UV light, UV photograph, the sketch's own run: not modelled
            return b"", 0.0
        return f"<INCORRECT FUNCTION CALL: {function}>\r\n".encode(), 0.0


FIRMWARE = RtiV1Firmware
