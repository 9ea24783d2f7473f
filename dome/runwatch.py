"""Watching a controller's own run: "go" sent once, its lines and the camera's files collected.

:class:`RunWatch` is the part of :class:`dome.autorun.ControllerRun` that talks to the dome
while it runs the sequence itself (docs/dome-protocol.md §10): ``<5,ms>`` is written once (a
resend would queue a second run behind the first, the sketch reads nothing meanwhile), the
run's lines are read for its schedule (each "<Shutter triggered.>" comes 550 ms after its
pulse) and every new file of the hot folder is taken with the time it came, until the run has
ended and the camera has been silent long enough. A run with no sign of life at all (no line,
no file; or a reboot banner) is sent again, at most three times.

It is a mixin: the host sets ``dome`` (:class:`~dome.driver.Dome`), ``hot``
(:class:`~dome.hotfolder.HotFolder`), ``settings`` (:class:`~dome.settings.CaptureSettings`),
``counts``, ``_journal``, ``leds``, ``exposure_ms``, ``period_s`` and ``run_slots``, and
provides ``_recover`` and ``_guard`` (:class:`dome.recovery.LinkRecovery`).

Examples
--------
>>> from types import SimpleNamespace
>>> class Host(RunWatch):
...     hot = SimpleNamespace(settle_s=0.1)
>>> files = [CameraFile(None, t) for t in (0.2, 0.9, 1.6)]
>>> round(Host()._quiet_after(files, [0.0, 0.65, 1.3], limit=5.0), 2)  # 3 x its 0.25 s delay
1.05
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from dome.errors import CaptureError, DomeConnectionError, DomeProtocolError
from dome.frames import FrameInfo
from dome.protocol import Banner, Request

__all__ = ["CameraFile", "RunWatch"]


@dataclasses.dataclass
class CameraFile:
    """A file of the camera: where, when it came, and what the checks found in it."""

    path: Path
    came: float  # monotonic time the hot folder reported it
    info: FrameInfo | None = None
    data: bytes = b""
    spots: np.ndarray | None = None  # (D, 2): its highlight on each sphere
    contrast: float = 0.0


class RunWatch:
    """Send the controller's "go" once and collect its run (a mixin)."""

    def _go(self) -> tuple[list[CameraFile], np.ndarray]:
        """Send ``<5,ms>`` once; collect the run's lines and files until it is over."""
        codec, transport = self.dome.codec, self.dome._transport  # the driver's own link
        n_slots = self.run_slots
        request = Request(0, "RUN", (self.exposure_ms,))
        files: list[CameraFile] = []
        for attempt in range(3):
            sent = time.monotonic()
            self._journal.append("cmd", kind="sent", line=codec.encode(request).decode())
            try:
                transport.write(codec.encode(request))
            except DomeConnectionError as exc:
                self._recover(exc)
                continue
            started, shots, ended, rebooted = None, [], None, False
            quiet = max(self.settings.drain_s, 3 * self.hot.settle_s)
            deadline = sent + n_slots * self.period_s + quiet + 2.0
            last_file = sent
            while time.monotonic() < deadline:
                for path in self.hot.poll():
                    last_file = time.monotonic()
                    files.append(CameraFile(path, last_file))
                    deadline = max(deadline, last_file + quiet)
                try:
                    line = transport.read_line(codec.terminators, timeout=0.03,
                                               max_len=codec.max_line)
                except DomeConnectionError as exc:
                    self._recover(exc)
                    rebooted = True
                    break
                if line is None:
                    if ended is not None and time.monotonic() > max(ended, last_file) + \
                            self._quiet_after(files, shots, quiet):
                        break
                    if started is None and not files and not shots and \
                            time.monotonic() > sent + self.settings.frame_timeout_s + self.period_s:
                        break  # nothing at all: the go was lost
                    continue
                now = time.monotonic()
                try:
                    message = codec.decode(line)
                except DomeProtocolError:
                    self._journal.append("cmd", kind="garbage", line=line.decode("latin-1")[:80])
                    continue
                if isinstance(message, Banner):
                    self._journal.append("cmd", kind="banner", line=line.decode("latin-1")[:80])
                    rebooted = True
                    break
                text = message.fields.get("text", "")
                self._journal.append("cmd", kind="run", line=text[:80])
                if text == "RTI Capture Initialised":
                    started = now
                elif text == "Shutter triggered.":
                    shots.append(now - 0.55)  # the line comes after the pulse and 500 ms
                elif text == "RTI Capture Completed":
                    ended = now
                    deadline = max(deadline, now + quiet)
            if rebooted and not files:
                self._guard(self.dome.recover)
                self._guard(self.dome.all_off)
                continue
            if started is None and not shots and not files:
                self._journal.append("run-not-started", attempt=attempt + 1)
                self._guard(self.dome.recover)
                continue
            self.counts["shots"] += n_slots
            anchor = shots[0] if shots else (started if started is not None else sent)
            slots = anchor + self.period_s * np.arange(n_slots)
            if len(shots) == n_slots:
                slots = np.asarray(shots)  # every shot heard: the controller's real times
            slots = slots[[led - 1 for led in self.leds]]
            self._journal.append("run-end-heard", shots_heard=len(shots), files=len(files),
                                 completed=ended is not None)
            return files, slots
        raise CaptureError(f"the dome on {self.dome.port} did not start its run (<5,"
                           f"{self.exposure_ms}>) after 3 tries")

    def _quiet_after(self, files: list[CameraFile], shots: list[float], limit: float) -> float:
        """How long the camera must stay silent after the run's end: three times its usual delay.

        The delay is learnt from the run (each file after the latest shot heard before it), at
        most ``limit`` (the settings' drain). A file later still is not lost: it is matched by
        its image when it comes during a reshoot.
        """
        lags = [f.came - max((t for t in shots if t <= f.came), default=f.came) for f in files]
        if len(lags) < 3:
            return limit
        return min(limit, max(1.0, 3 * float(np.median(lags)) + 3 * self.hot.settle_s))

