"""A model of the rtidome firmware: the state machine behind the protocol, with time passed in.

:class:`Firmware` is what a microcontroller would run: it parses host lines, keeps the LED
state, pulses the shutter, runs the watchdog that switches the LEDs off when the host goes
silent, caches its last reply so a repeated request id is answered without executing twice,
and announces itself with a ready banner after a reboot. It does no I/O and reads no clock:
:class:`~dome.simulator.Simulator` feeds it lines and the time, and puts it on a pty.

Examples
--------
>>> fw = Firmware(n_leds=8)
>>> fw.boot(now=0.0) is None                 # booting: the banner comes when boot_s has passed
True
>>> fw.poll(now=1.0)
b'READY model=RTIDOME-SIM fw=1.0.0 leds=8 proto=1 caps=level,reset,shutter,status,watchdog\\n'
>>> fw.handle(b"1 ON 3 128\\n", now=1.1)
(b'1 OK led=3 level=128\\n', 0.0)
>>> fw.handle(b"2 SHUTTER 100\\n", now=1.2)  # the reply waits for the end of the pulse
(b'2 OK shots=1\\n', 0.1)
>>> fw.handle(b"2 SHUTTER 100\\n", now=1.3)  # same id again: cached reply, no second shot
(b'2 OK shots=1\\n', 0.0)
>>> fw.poll(now=20.0) is None, fw.lit, fw.trips  # host silent: the watchdog switched off
(True, {}, 1)
"""

from __future__ import annotations

from collections.abc import Callable

from dome.errors import DomeProtocolError
from dome.protocol import DomeInfo, Reply, Request, RtiDomeCodec

__all__ = ["Firmware", "CAPABILITIES"]

CAPABILITIES = frozenset({"level", "shutter", "watchdog", "status", "reset"})
DEFAULT_WATCHDOG_MS = 5000


class Firmware:
    """The dome firmware's state machine.

    Parameters
    ----------
    n_leds : int
        LED count (1-based indices 1..n_leds).
    model, version : str
        What the handshake and banner report.
    dead_leds : iterable of int
        LEDs that accept commands but emit no light (a broken LED or solder joint).
    on_shutter : callable, optional
        ``on_shutter(emitting, pulse_ms)`` at each shutter pulse, with the LEDs that really emit
        ``{index: level}``: the cable to the camera.
    boot_s : float
        Time from power-up or reset to the ready banner.
    """

    def __init__(self, *, n_leds: int, model: str = "RTIDOME-SIM", version: str = "1.0.0",
                 dead_leds=(), on_shutter: Callable[[dict[int, int], int], None] | None = None,
                 boot_s: float = 0.2) -> None:
        if not isinstance(n_leds, int) or not 1 <= n_leds <= 9999:
            raise ValueError(f"n_leds must be an integer in 1..9999, got {n_leds!r}")
        self.info = DomeInfo(model, version, n_leds, 1, CAPABILITIES)
        self.dead_leds = frozenset(int(i) for i in dead_leds)
        self.on_shutter = on_shutter
        self.boot_s = float(boot_s)
        self.codec = RtiDomeCodec()
        self.lit: dict[int, int] = {}
        self.shots = 0
        self.trips = 0
        self.watchdog_ms = DEFAULT_WATCHDOG_MS
        self._booted_at = 0.0
        self._ready_at: float | None = None
        self._last_rx = 0.0
        self._cache: tuple[bytes, bytes] | None = None
        self.boots = 0
        self._pending_reset = False

    @property
    def emitting(self) -> dict[int, int]:
        """Get the LEDs that really give light: the lit ones that are not dead."""
        return {led: level for led, level in self.lit.items() if led not in self.dead_leds}

    @property
    def ready(self) -> bool:
        """Get whether the firmware has finished booting."""
        return self._ready_at is None

    def boot(self, *, now: float) -> bytes | None:
        """Power up or reboot: LEDs off, settings back to defaults; the banner follows boot_s."""
        self.lit.clear()
        self.shots = 0
        self.watchdog_ms = DEFAULT_WATCHDOG_MS
        self._cache = None
        self._booted_at = now
        self._last_rx = now
        self._ready_at = now + self.boot_s
        self.boots += 1
        return self.poll(now=now)

    def poll(self, *, now: float) -> bytes | None:
        """Advance time: finish booting (return the banner) and run the watchdog."""
        if self._ready_at is not None:
            if now < self._ready_at:
                return None
            self._ready_at = None
            self._last_rx = now
            return self.codec.encode_banner(self.info)
        if self.lit and (now - self._last_rx) * 1000 > self.watchdog_ms:
            self.lit.clear()
            self.trips += 1
        return None

    def handle(self, line: bytes, *, now: float) -> tuple[bytes, float] | None:
        """Process one host line; return ``(reply, delay_s)`` or None while booting."""
        banner = self.poll(now=now)
        if banner is not None or not self.ready:
            return None  # bytes that arrive while booting are lost, as on a real MCU
        self._last_rx = now
        if self._cache is not None and self._cache[0] == line:
            return self._cache[1], 0.0
        if len(line) > self.codec.max_line:
            return self.codec.encode_reply(Reply(0, False, code=13, text="line too long")), 0.0
        try:
            request = self.codec.decode_request(line)
        except DomeProtocolError as exc:
            reply = Reply(getattr(exc, "rid", 0), False, code=getattr(exc, "code", 12), text=str(exc))
            return self.codec.encode_reply(reply), 0.0
        reply, delay = self._execute(request, now)
        data = self.codec.encode_reply(reply)
        self._cache = (line, data)
        return data, delay

    def _execute(self, req: Request, now: float) -> tuple[Reply, float]:
        rid, verb, args = req.rid, req.verb, req.args
        n = self.info.n_leds

        def err(code: int, text: str) -> tuple[Reply, float]:
            return Reply(rid, False, code=code, text=text), 0.0

        if verb in ("ON", "OFF") and not 1 <= args[0] <= n:
            return err(20, f"led {args[0]} out of range 1..{n}")
        if verb == "HELLO":
            i = self.info
            return Reply(rid, True, {"model": i.model, "fw": i.firmware, "leds": str(n),
                                     "proto": "1", "caps": ",".join(sorted(i.capabilities))}), 0.0
        if verb == "ON":
            level = args[1] if len(args) > 1 else 255
            if not 1 <= level <= 255:
                return err(21, f"level {level} out of range 1..255")
            self.lit[args[0]] = level
            return Reply(rid, True, {"led": str(args[0]), "level": str(level)}), 0.0
        if verb == "OFF":
            self.lit.pop(args[0], None)
            return Reply(rid, True, {"led": str(args[0])}), 0.0
        if verb == "ALLOFF":
            self.lit.clear()
            return Reply(rid, True), 0.0
        if verb == "SHUTTER":
            if not 1 <= args[0] <= 10_000:
                return err(22, f"pulse {args[0]} ms out of range 1..10000")
            self.shots += 1
            if self.on_shutter is not None:
                self.on_shutter(dict(self.emitting), args[0])
            return Reply(rid, True, {"shots": str(self.shots)}), args[0] / 1000
        if verb == "STATUS":
            on = ",".join(f"{k}:{v}" for k, v in sorted(self.lit.items())) or "-"
            return Reply(rid, True, {"on": on, "shots": str(self.shots),
                                     "watchdog_ms": str(self.watchdog_ms), "trips": str(self.trips),
                                     "uptime_ms": str(int((now - self._booted_at) * 1000))}), 0.0
        if verb == "PING":
            return Reply(rid, True), 0.0
        if verb == "WATCHDOG":
            if not 100 <= args[0] <= 600_000:
                return err(23, f"watchdog {args[0]} ms out of range 100..600000")
            self.watchdog_ms = args[0]
            return Reply(rid, True, {"watchdog_ms": str(args[0])}), 0.0
        if verb == "RESET":
            self._pending_reset = True
            return Reply(rid, True), 0.0
        return err(10, f"unknown command {verb}")  # pragma: no cover - decode_request filters

    # -- what the simulator asks of every dialect's firmware model --------------------------------
    #: A "drop-reply" fault loses the reply (False) or, in a dialect without replies, the command.
    drops_commands = False

    def split(self, buffer: bytes, *, idle_s: float, now: float) -> tuple[list[bytes], bytes]:
        """Cut the received bytes into commands: here, lines. Return ``(frames, rest)``.

        ``idle_s`` is how long the line has been silent (dialects framed by silence use it).
        """
        frames = []
        while b"\n" in buffer:
            line, _, buffer = buffer.partition(b"\n")
            frames.append(line + b"\n")
        return frames, buffer

    def fault_point(self, frame: bytes) -> bool:
        """Return whether a simulated fault may strike at this command (default: every one)."""
        return True

    def event(self, frame: bytes) -> str:
        """Name a command for the fault schedule: its text without the request id."""
        text = frame.decode("ascii", "backslashreplace").strip()
        head, _, rest = text.partition(" ")
        return rest if head.isdigit() else text

    def take_reset_request(self) -> bool:
        """Return True once after a RESET command was answered (the simulator then reboots)."""
        pending, self._pending_reset = self._pending_reset, False
        return pending
