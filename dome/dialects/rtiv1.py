"""The "RTI v1.0" Arduino sketch (Sjors H. Nab, 2024): ``<cmd,arg>`` frames, text replies.

Facts (``docs/dome-protocol.md`` §9.2): 9600 baud; a command is ``<`` fields ``>``, fields split
on ``,`` and read with ``atoi``, at most 31 characters kept; bytes outside ``<...>`` are
ignored. ``<0>`` all off, ``<1>`` all on, ``<3,n>`` LED ``n`` alone (0-based: row ``n/8``,
column ``n%8`` of an 8x8 matrix), ``<6>`` shutter: the camera pin high 50 ms, then 500 ms
"camera processing", then the reply. Replies are lines ``<...>`` ending in CR LF; switching an
LED prints "<UV Turned off.>" and "<All lights turned off.>" before its own line. No request
ids, no status, no watchdog, no levels. At boot the sketch switches **every LED on** and prints
a banner ("RTI-Dome intialized", sic).

``<5,ms>`` is the sketch's own run (``rti()``): all off, a header ("<RTI Capture Initialised>",
"<Time to completion: m minutes and s seconds>"), then for each of the 8 rows "<Completion:
p%>" and for each of its 8 columns: that LED on, ``shutter()`` (50 ms pin, 500 ms, "<Shutter
triggered.>"), ``delay(ms)``, LED off; at the end every LED on again, "<RTI Capture Completed>".
Nothing is read until it ends.

The host maps rtiflow's verbs: HELLO and OFF/ALLOFF → ``<0>`` (the answer "<All lights turned
off.>" identifies the sketch and leaves the dome dark), ON n → ``<3,n-1>``, SHUTTER → ``<6>``,
RUN ms → ``<5,ms>`` (answered by the header; :mod:`dome.autorun` reads the rest).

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
>>> shots = []
>>> fw = RtiV1Firmware(n_leds=8, boot_s=0.0, run_rows=1, on_shutter=lambda lit, ms: shots.append(lit))
>>> _ = fw.boot(now=0.0)
>>> fw.handle(b"<5,100>", now=0.0)[0].splitlines()[-2:]
[b'<RTI Capture Initialised>', b'<Time to completion: 0 minutes and 31 seconds>']
>>> out = b"".join(fw.poll(now=t / 100) or b"" for t in range(1, 600))
>>> len(shots), shots[2], out.count(b"<Shutter triggered.>"), out.splitlines()[-2], len(fw.lit)
(8, {3: 255}, 8, b'<RTI Capture Completed>', 8)
"""

from __future__ import annotations

import heapq

from dome.dialects import toint
from dome.dialects.base import DialectFirmware
from dome.errors import DomeProtocolError
from dome.protocol import Banner, Codec, DomeInfo, DomeStatus, Reply, Request, register_codec
from dome.schedule import uniform

__all__ = ["RUN_DONE", "RUN_FAULTS", "RUN_SHOT", "RUN_START", "RtiV1Codec", "RtiV1Firmware",
           "run_period_s"]

N_LEDS = 64
SHUTTER_S = 0.05 + 0.5  # pin high 50 ms, then the sketch's fixed 500 ms camera processing
BANNER = ("===================", "RTI-Dome intialized", "Software Version: 1.0",
          "===================")
OFF_TEXT = "All lights turned off."
#: The texts of the sketch's own run (``<5,ms>``): its start, each shot, its end.
RUN_START, RUN_SHOT, RUN_DONE = ("RTI Capture Initialised", "Shutter triggered.",
                                 "RTI Capture Completed")
RULE = "==================="
#: Simulated faults of a controller-driven run (:mod:`dome.autorun_sim`): a doubled shot, the
#: controller's timer jitter, a transfer that reorders the files.
RUN_FAULTS = ("double-shot", "jitter", "reorder")


def run_period_s(exposure_ms: int) -> float:
    """Return the time from one shot of the sketch's run to the next: the shutter, then ``ms``.

    Examples
    --------
    >>> run_period_s(100)
    0.65
    """
    return round(SHUTTER_S + exposure_ms / 1000, 6)


@register_codec
class RtiV1Codec(Codec):
    """The host side of the "RTI v1.0" sketch."""

    name = "rti-v1"
    terminator = b"\n"
    uses_request_ids = False
    max_line = 128
    baudrate = 9600
    verbs = frozenset({"HELLO", "ON", "OFF", "ALLOFF", "SHUTTER", "RUN"})

    def encode(self, request: Request) -> bytes:
        if request.verb == "ON":
            if not 1 <= request.args[0] <= N_LEDS:
                raise ValueError(f"led must be in 1..{N_LEDS}, got {request.args[0]}")
            return f"<3,{request.args[0] - 1}>".encode("ascii")
        if request.verb == "SHUTTER":
            return b"<6>"
        if request.verb == "RUN":  # the sketch's whole run; its ms is an Arduino int (16 bits)
            if not 0 <= request.args[0] <= 32767:
                raise ValueError(f"run exposure must be in 0..32767 ms, got {request.args[0]}")
            return f"<5,{request.args[0]}>".encode("ascii")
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
            return text == RUN_SHOT
        if request.verb == "RUN":
            return text == RUN_START
        return text == OFF_TEXT

    def reply_wait(self, request: Request) -> float:
        return SHUTTER_S if request.verb == "SHUTTER" else 0.0

    def parse_info(self, fields: dict[str, str]) -> DomeInfo:
        return DomeInfo("RTI v1.0", "1.0", N_LEDS, 1, frozenset({"shutter"}))

    def parse_status(self, reply: Reply) -> DomeStatus:
        raise DomeProtocolError("the RTI v1.0 sketch has no status query")


class RtiV1Firmware(DialectFirmware):
    """The sketch's behaviour on the line (``n_leds`` wired, at most 64).

    Parameters
    ----------
    run_rows : int
        Rows of 8 LEDs the sketch's own run (``<5,ms>``) steps through: 8 in the sketch; fewer
        for a short simulated dome (a slot with no LED wired gives a dark frame, as it would).
    run_seed : int
        Seed of the run's simulated faults below (drawn per run and slot, never by order).
    run_jitter_s : float
        Up to this much is added to each ``delay(ms)`` of the run (a timer that drifts; the
        sketch itself does not, this is a simulated fault).
    run_double_rate : float
        Probability per shot that the camera takes it twice (a bouncing release contact): one
        extra frame of the same LED.
    **options
        Those of :class:`~dome.dialects.base.DialectFirmware`.
    """

    drops_commands = False  # its replies are what a fault loses; a lost command is a boot drop

    def __init__(self, *, run_rows: int = 8, run_seed: int = 0, run_jitter_s: float = 0.0,
                 run_double_rate: float = 0.0, **options) -> None:
        super().__init__(**options)
        if self.n_leds > N_LEDS:
            raise ValueError(f"n_leds must be at most {N_LEDS} for the RTI v1.0 sketch")
        if not isinstance(run_rows, int) or not 1 <= run_rows <= 8:
            raise ValueError(f"run_rows must be an integer in 1..8, got {run_rows!r}")
        if not 0 <= run_jitter_s <= 10 or not 0 <= run_double_rate <= 1:
            raise ValueError(f"run_jitter_s must be in [0, 10] s and run_double_rate in [0, 1], "
                             f"got {run_jitter_s}, {run_double_rate}")
        self.codec = RtiV1Codec()
        self._frame: bytearray | None = None
        self.run_rows, self.run_seed = run_rows, int(run_seed)
        self.run_jitter_s, self.run_double_rate = float(run_jitter_s), float(run_double_rate)
        self.runs = 0
        self.run_log: list[dict] = []  # per shot of a run: slot, LED lit, time, doubled
        self._steps: list[tuple[float, int, str, int]] = []  # (when, order, action, slot)
        self._order = 0

    def boot(self, *, now: float) -> bytes | None:
        self._steps.clear()  # a reboot ends the run
        return super().boot(now=now)

    def _start_run(self, exposure_ms: int, now: float) -> bytes:
        """Plan the sketch's ``rti()`` from ``now``; return what it prints at once."""
        self.runs += 1
        self.lit.clear()
        t = now
        for slot in range(self.run_rows * 8):
            if slot % 8 == 0:
                self._plan(t, "row", slot)
            self._plan(t, "shot", slot)
            self._plan(t + SHUTTER_S, "shot-done", slot)
            jitter = self.run_jitter_s * uniform(self.run_seed, "jitter", self.runs, slot)
            t += SHUTTER_S + exposure_ms / 1000 + jitter
            self._plan(t, "led-off", slot)
        self._plan(t, "end", -1)
        self.busy_until = float("inf")  # the loop reads nothing until rti() returns
        expected = exposure_ms // 1000 * 63 + 500 * 63 // 1000  # the sketch's own int arithmetic
        lines = ["<UV Turned off.>", f"<{OFF_TEXT}>", RULE, f"<{RUN_START}>",
                 f"<Time to completion: {expected // 60} minutes and {expected % 60} seconds>"]
        return "".join(f"{line}\r\n" for line in lines).encode("ascii")

    def _plan(self, when: float, action: str, slot: int) -> None:
        self._order += 1
        heapq.heappush(self._steps, (when, self._order, action, slot))

    def tick(self, now: float) -> bytes | None:
        """Run the steps of the sketch's run that are due; return what they print."""
        out = []
        while self._steps and self._steps[0][0] <= now:
            when, _, action, slot = heapq.heappop(self._steps)
            if action == "row":
                out.append(f"<Completion: {100 // 8 * (slot // 8)}%>")
            elif action == "shot":
                led = slot + 1
                self.lit = {led: 255} if led <= self.n_leds else {}
                doubled = uniform(self.run_seed, "double-shot", self.runs, slot) < self.run_double_rate
                self.run_log.append({"run": self.runs, "slot": slot, "led": led, "t": when,
                                     "doubled": doubled})
                self.fire(50)
                if doubled:
                    self.fire(50)
            elif action == "shot-done":
                out.append(f"<{RUN_SHOT}>")
            elif action == "led-off":
                self.lit.clear()
            else:  # the end: lightsOn(), then the closing lines
                self.lit = {i: 255 for i in range(1, self.n_leds + 1)}
                self.busy_until = when
                out += ["<UV Turned off.>", "<All lights turned on.>", f"<{RUN_DONE}>", RULE]
        return "".join(f"{line}\r\n" for line in out).encode("ascii") if out else None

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
        if function == 5:
            return self._start_run(arg, now), 0.0
        if function in (2, 4):  # UV light, UV photograph: not modelled
            return b"", 0.0
        return f"<INCORRECT FUNCTION CALL: {function}>\r\n".encode(), 0.0


FIRMWARE = RtiV1Firmware
