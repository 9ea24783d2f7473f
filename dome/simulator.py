"""The firmware simulator: :class:`~dome.firmware.Firmware` served on a real pseudo-terminal.

:class:`Simulator` opens a pty (``os.openpty``) and runs the firmware in a thread on its master
side; the driver opens the slave side like any serial device. The device path it hands out is
a stable symlink (like ``/dev/serial/by-id/...``), so a simulated cable pull — the pty closes
and a new one appears after a while — looks to the host exactly like a real one: I/O errors,
then the same path works again.

Faults (``faults=``) are drawn per received line by a :class:`~dome.schedule.FaultSchedule`:
the same seed gives the same fault to the same command (its text without the request id, the
LEDs lit when it came, which try it is), however many keepalives came before it:

=============  ==================================================================================
drop-reply     the command is executed, its reply is lost
garbage        line noise: a junk line before the reply, instead of it, or glued to it
slow-reply     the reply comes ``slow_s`` late (after the host's timeout)
reset          the firmware reboots on receiving the line (command lost, LEDs off, banner later)
unplug         the port disappears for ``unplug_s`` (the dome is power-cycled, banner on return)
dead-led       one LED (seeded choice, or ``dead_leds=``) takes commands but gives no light
=============  ==================================================================================

Examples
--------
>>> from dome.driver import Dome
>>> with Simulator(leds=16) as path:
...     with Dome.open(path) as dome:
...         dome.led_on(5, level=128)
...         dome.status().lit
{5: 128}
"""

from __future__ import annotations

import heapq
import itertools
import logging
import os
import random
import select
import shutil
import tempfile
import threading
import time
import tty
from collections.abc import Callable, Iterable
from pathlib import Path

from dome.firmware import Firmware
from dome.kinds import DOME_FAULTS
from dome.schedule import FaultSchedule

__all__ = ["DOME_FAULTS", "DEFAULT_RATES", "Simulator"]

log = logging.getLogger(__name__)

#: Probability per received line of each fault, when enabled.
DEFAULT_RATES = {"drop-reply": 0.06, "garbage": 0.06, "slow-reply": 0.05, "reset": 0.02,
                 "unplug": 0.015}
#: At most this many of a kind per simulator lifetime (so a session always ends).
DEFAULT_LIMITS = {"reset": 3, "unplug": 2}

#: Device folders of the simulators of this process that are started and not yet stopped.
RUNNING: set[str] = set()


def _remove_stale_links() -> None:
    """Remove device folders left by simulators whose process died (kill -9)."""
    for folder in Path(tempfile.gettempdir()).glob("rtiflow-dome-*"):
        try:
            pid = int((folder / "owner.pid").read_text())
            os.kill(pid, 0)
        except ProcessLookupError:
            shutil.rmtree(folder, ignore_errors=True)
        except (OSError, ValueError):  # no owner file, or not ours to judge
            continue


class Simulator:
    """A simulated dome on a pty, as a context manager returning the device path.

    Parameters
    ----------
    leds : int
        LED count.
    faults : iterable of str
        Fault kinds to inject (see the module docstring).
    seed : int
        Seed of the fault draws and of the dead LED.
    rates, limits : dict, optional
        Override :data:`DEFAULT_RATES` / :data:`DEFAULT_LIMITS` per kind.
    dead_leds : iterable of int, optional
        Dead LEDs (default: one seeded choice when ``"dead-led"`` is in ``faults``).
    on_shutter : callable, optional
        ``on_shutter(emitting, pulse_ms)`` on every shutter pulse (e.g.
        :meth:`dome.camera.SimulatedCamera.trigger`).
    boot_s, slow_s, unplug_s : float
        Boot time before the banner, lateness of a slow reply, time a pulled cable stays out.
    dialect : str
        The firmware to simulate: ``rtidome`` or one of :data:`dome.dialects.DIALECTS`.
    dialect_options : dict, optional
        Keyword arguments of that dialect's firmware model (:func:`dome.dialects.make_firmware`).
    """

    def __init__(self, *, leds: int = 48, faults: Iterable[str] = (), seed: int = 0,
                 rates: dict[str, float] | None = None, limits: dict[str, int] | None = None,
                 dead_leds: Iterable[int] | None = None,
                 on_shutter: Callable[[dict[int, int], int], None] | None = None,
                 boot_s: float = 0.2, slow_s: float = 0.8, unplug_s: float = 0.6,
                 model: str = "RTIDOME-SIM", version: str = "1.0.0", dialect: str = "rtidome",
                 dialect_options: dict | None = None) -> None:
        faults = tuple(faults)
        unknown = sorted(set(faults) - set(DOME_FAULTS))
        if unknown:
            raise ValueError(f"faults must be among {DOME_FAULTS}, got {unknown}")
        if not isinstance(leds, int) or not 1 <= leds <= 9999:
            raise ValueError(f"leds must be an integer in 1..9999, got {leds!r}")
        self._rng = random.Random(seed)
        if dead_leds is None:
            dead_leds = [self._rng.randint(1, leds)] if "dead-led" in faults else []
        self.dead_leds = tuple(sorted(int(i) for i in dead_leds))
        bad = [i for i in self.dead_leds if not 1 <= i <= leds]
        if bad:
            raise ValueError(f"dead_leds must be in 1..{leds}, got {bad}")
        self.faults = faults
        self.rates = {k: v for k, v in {**DEFAULT_RATES, **(rates or {})}.items() if k in faults}
        self.limits = {**DEFAULT_LIMITS, **(limits or {})}
        self.schedule = FaultSchedule(seed, self.rates, self.limits)
        self._last_line, self._tries = b"", 0
        self.slow_s, self.unplug_s = float(slow_s), float(unplug_s)
        if dialect == "rtidome":
            self.firmware = Firmware(n_leds=leds, model=model, version=version,
                                     dead_leds=self.dead_leds, on_shutter=on_shutter, boot_s=boot_s)
        else:
            from dome.dialects import make_firmware
            self.firmware = make_firmware(dialect, n_leds=leds, dead_leds=self.dead_leds,
                                          on_shutter=on_shutter, boot_s=boot_s,
                                          **(dialect_options or {}))
        self.dialect = dialect
        self.fault_log: list[dict] = []
        self._forced: list[str] = []
        self._actions: list[tuple[str, float]] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._dir: Path | None = None
        self._master = self._slave = -1
        self._replug_at: float | None = None
        self._outbox: list[tuple[float, int, bytes]] = []
        self._seq = itertools.count()

    # -- lifecycle -------------------------------------------------------------------------------
    @property
    def path(self) -> str:
        """Get the device path to open (a symlink to the current pty)."""
        if self._dir is None:
            raise RuntimeError("simulator not started")
        return str(self._dir / "dome")

    def start(self) -> str:
        """Open the pty, boot the firmware in a thread and return the device path."""
        if self._thread is not None:
            raise RuntimeError("simulator already started")
        _remove_stale_links()
        self._dir = Path(tempfile.mkdtemp(prefix="rtiflow-dome-"))
        (self._dir / "owner.pid").write_text(f"{os.getpid()}\n")
        RUNNING.add(str(self._dir))
        try:
            self._plug(time.monotonic())
            self._thread = threading.Thread(target=self._run, name="rtiflow-dome-sim", daemon=True)
            self._thread.start()
        except BaseException:
            self.stop()
            raise
        return self.path

    def stop(self) -> None:
        """Stop the thread, close the pty and remove the device link."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self._unplug_fds()
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)
            RUNNING.discard(str(self._dir))

    def __enter__(self) -> str:
        return self.start()

    def __exit__(self, *exc_info) -> None:
        self.stop()

    # -- manual fault triggers (tests) -----------------------------------------------------------
    def inject(self, kind: str) -> None:
        """Force fault ``kind`` (drop-reply, garbage, slow-reply, reset, unplug) on the next line.

        Faults forced one after the other strike the lines that follow, in turn; ``"none"``
        lets a line through, to place the next fault further on.
        """
        if (kind not in DOME_FAULTS or kind == "dead-led") and kind != "none":
            raise ValueError(f"kind must be one of {DOME_FAULTS[:-1]} or 'none', got {kind!r}")
        with self._lock:
            self._forced.append(kind)

    def unplug(self, seconds: float) -> None:
        """Pull the cable now, for ``seconds``."""
        with self._lock:
            self._actions.append(("unplug", float(seconds)))

    def replug(self) -> None:
        """Plug a pulled cable back in now, before the time :meth:`unplug` gave is up."""
        with self._lock:
            self._actions.append(("replug", 0.0))

    @property
    def plugged(self) -> bool:
        """Get whether the cable is in: the device path is there and leads to a pty."""
        return self._master >= 0

    def counts(self) -> dict[str, int]:
        """Return how many faults of each kind were injected so far."""
        out: dict[str, int] = {}
        for entry in list(self.fault_log):
            out[entry["fault"]] = out.get(entry["fault"], 0) + 1
        return out

    # -- the pty ---------------------------------------------------------------------------------
    def _plug(self, now: float) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no line discipline: a plain byte pipe like a USB CDC port
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        link, tmp = self._dir / "dome", self._dir / "dome.new"
        if tmp.is_symlink():
            tmp.unlink()
        os.symlink(os.ttyname(slave), tmp)
        os.replace(tmp, link)
        self._replug_at = None
        self._outbox.clear()
        banner = self.firmware.boot(now=now)
        if banner:
            self._send(now, banner)

    def _unplug_fds(self) -> None:
        for fd in (self._master, self._slave):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = -1

    def _pull(self, now: float, seconds: float) -> None:
        self._unplug_fds()
        if self._dir is not None:
            (self._dir / "dome").unlink(missing_ok=True)
        self._outbox.clear()
        self.firmware.lit.clear()  # no power, no light
        self._replug_at = now + seconds

    def _send(self, when: float, data: bytes) -> None:
        heapq.heappush(self._outbox, (when, next(self._seq), data))

    # -- the loop --------------------------------------------------------------------------------
    def _run(self) -> None:
        pending = b""
        last_rx = time.monotonic()
        fw = self.firmware
        while not self._stop.is_set():
            now = time.monotonic()
            with self._lock:
                actions, self._actions = self._actions, []
            for action, seconds in actions:
                if action == "unplug" and self._master >= 0:
                    self._log("unplug", "manual")
                    self._pull(now, seconds)
                elif action == "replug" and self._master < 0 and self._replug_at is not None:
                    self._replug_at = now
            if self._master < 0:
                if self._replug_at is not None and now >= self._replug_at:
                    self._plug(now)
                    pending = b""
                else:
                    time.sleep(0.01)
                continue
            try:
                ready, _, _ = select.select([self._master], [], [], 0.005)
                chunk = os.read(self._master, 4096) if ready else b""
            except OSError:  # nobody has the slave open any more: nothing to read
                chunk = b""
                time.sleep(0.005)
            if chunk:
                pending += chunk
                last_rx = now
            frames, pending = fw.split(pending, idle_s=now - last_rx, now=now)
            for frame in frames:
                if self._master < 0:
                    break
                self._on_line(frame, time.monotonic())
            if len(pending) > 4 * fw.codec.max_line:
                pending = b""
            now = time.monotonic()
            banner = fw.poll(now=now)
            if banner:
                self._send(now, banner)
            while self._outbox and self._outbox[0][0] <= now and self._master >= 0:
                _, _, data = heapq.heappop(self._outbox)
                try:
                    os.write(self._master, data)
                except OSError:
                    pass

    def _event(self, line: bytes) -> str:
        """Name a received line as the fault schedule sees it: no request id, the lit LEDs, the try.

        A resend of the same line (a lost reply) is the next try of the same event; the request id,
        which the driver picks at random, is left out so that it cannot change the schedule.
        """
        content = self.firmware.event(line)
        self._tries = self._tries + 1 if line == self._last_line else 0
        self._last_line = line
        lit = ",".join(map(str, sorted(self.firmware.lit)))
        return f"{content}|lit={lit}|try={self._tries}"

    def _draw(self, line: bytes) -> tuple[str | None, str]:
        event = self._event(line)
        with self._lock:
            if self._forced:
                kind = self._forced.pop(0)
                return (None if kind == "none" else kind), event
        return self.schedule.draw(event), event

    def _log(self, kind: str, detail: str, event: str = "") -> None:
        self.fault_log.append({"fault": kind, "detail": detail, "event": event,
                               "t": time.monotonic()})
        log.info("simulated fault %s (%s)", kind, detail)

    def _on_line(self, line: bytes, now: float) -> None:
        fw = self.firmware
        kind, event = self._draw(line) if fw.ready and fw.fault_point(line) else (None, "")
        text = line.decode("ascii", "replace").strip()
        if kind == "unplug":
            self._log(kind, text, event)
            self._pull(now, self.unplug_s)
            return
        if kind == "reset":
            self._log(kind, text, event)
            self._outbox.clear()
            fw.boot(now=now)
            return
        if kind == "drop-reply" and fw.drops_commands:  # no reply to lose: the command is lost
            self._log(kind, text, event)
            return
        result = fw.handle(line, now=now)
        if result is None:
            return
        reply, delay = result
        if fw.take_reset_request():
            self._send(now, reply)
            self._outbox_after_reset(now)
            return
        if kind == "drop-reply":
            self._log(kind, text, event)
            return
        if not reply:  # a command this dialect never answers
            if kind == "garbage":
                self._log(kind, text, event)
                self._send(now, self._noise(event, kind) + b"\r\n")
            return
        if kind == "garbage":
            self._log(kind, text, event)
            rng = self.schedule.rng(event, kind)
            noise = self._noise(event, kind)
            variant = rng.randrange(3)
            reply = (noise + b"\n" + reply, noise + b"\n", noise + reply)[variant]
        if kind == "slow-reply":
            self._log(kind, text, event)
            delay += self.slow_s
        self._send(now + delay, reply)

    def _noise(self, event: str, kind: str) -> bytes:
        rng = self.schedule.rng(event, kind + "-bytes")
        noise = bytes(rng.randrange(256) for _ in range(rng.randint(3, 24)))
        return noise.replace(b"\n", b"\xff")

    def emitting(self) -> dict[int, int]:
        """Return the LEDs that give light now ``{index: level}`` (what a tethered camera sees)."""
        return dict(self.firmware.emitting)

    def _outbox_after_reset(self, now: float) -> None:
        # flush the OK first, then reboot; the banner follows after boot_s
        while self._outbox and self._master >= 0:
            _, _, data = heapq.heappop(self._outbox)
            try:
                os.write(self._master, data)
            except OSError:
                pass
        self.firmware.boot(now=now)
