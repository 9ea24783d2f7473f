"""What the firmware models of the dialects share: LEDs, boot, busy delays, the simulator's calls.

A model is a state machine with time passed in, like :class:`dome.firmware.Firmware`:
:class:`~dome.simulator.Simulator` feeds it bytes (:meth:`DialectFirmware.split` cuts them into
the commands the real firmware would see) and the time, and sends what it returns.

Examples
--------
>>> fw = DialectFirmware(n_leds=4, boot_s=0.5)
>>> fw.boot(now=0.0), fw.ready, fw.poll(now=1.0), fw.ready
(None, False, None, True)
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

from dome.protocol import Codec

__all__ = ["DialectFirmware"]


class DialectFirmware:
    """The common part of a dialect's firmware model.

    Parameters
    ----------
    n_leds : int
        LEDs wired to the controller (1-based).
    dead_leds : iterable of int
        LEDs that take commands but give no light.
    on_shutter : callable, optional
        ``on_shutter(emitting, pulse_ms)`` when the firmware fires the camera.
    boot_s : float
        Time from power-up or reset until the firmware reads the line (the Arduino bootloader).
    """

    codec: Codec
    #: A "drop-reply" fault loses the command itself (a dialect without replies to lose).
    drops_commands = True

    def __init__(self, *, n_leds: int, dead_leds: Iterable[int] = (),
                 on_shutter: Callable[[dict[int, int], int], None] | None = None,
                 boot_s: float = 0.2) -> None:
        if not isinstance(n_leds, int) or n_leds < 1:
            raise ValueError(f"n_leds must be a positive integer, got {n_leds!r}")
        self.n_leds = n_leds
        self.dead_leds = frozenset(int(i) for i in dead_leds)
        self.on_shutter = on_shutter
        self.boot_s = float(boot_s)
        self.lit: dict[int, int] = {}
        self.shots = 0
        self.boots = 0
        self.busy_until = 0.0
        self._ready_at: float | None = None

    @property
    def emitting(self) -> dict[int, int]:
        """Get the LEDs that really give light: the lit ones that are not dead."""
        return {led: level for led, level in self.lit.items() if led not in self.dead_leds}

    @property
    def ready(self) -> bool:
        """Get whether the firmware has finished booting."""
        return self._ready_at is None

    def boot(self, *, now: float) -> bytes | None:
        """Power up or reboot: every LED off; the firmware reads again after ``boot_s``."""
        self.lit.clear()
        self.shots = 0
        self.busy_until = 0.0
        self._ready_at = now + self.boot_s
        self.boots += 1
        return self.poll(now=now)

    def poll(self, *, now: float) -> bytes | None:
        """Advance time: finish booting (return what the firmware prints then) and delays."""
        if self._ready_at is not None:
            if now < self._ready_at:
                return None
            self._ready_at = None
            return self.on_ready(now)
        return self.tick(now)

    def on_ready(self, now: float) -> bytes | None:
        """What the firmware does and prints at the end of its boot (default: nothing)."""
        return None

    def tick(self, now: float) -> bytes | None:
        """What happens as time passes (a delay ends, an LED goes off); default nothing."""
        return None

    def busy(self, now: float) -> bool:
        """Return whether the firmware is inside a delay (it reads nothing then)."""
        return not self.ready or now < self.busy_until

    def fire(self, pulse_ms: int) -> None:
        """Pulse the camera's release: the camera sees the LEDs that emit now."""
        self.shots += 1
        if self.on_shutter is not None:
            self.on_shutter(dict(self.emitting), pulse_ms)

    def fault_point(self, frame: bytes) -> bool:
        """Return whether a simulated fault may strike at this command (default: every one)."""
        return True

    def event(self, frame: bytes) -> str:
        """Name a command for the fault schedule (its bytes, readable)."""
        return frame.decode("ascii", "backslashreplace").strip()

    def take_reset_request(self) -> bool:
        """No dialect here reboots on command."""
        return False
