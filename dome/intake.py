"""Taking the camera's files during a capture: timing, verification, late files.

:class:`FrameIntake` is the part of :class:`dome.sequencer.CaptureSequencer` that deals with
what arrives in the hot folder after a shot:

* camera timing — each file is taken for the oldest shot still waiting for one; the observed
  shot-to-file delay stretches the frame timeout (:meth:`FrameIntake.frame_timeout`) and the
  silence awaited before a shot's file counts as lost;
* verification — a file counts only when it is complete, readable, of the session's size, not
  a duplicate (sha256) and lit (a dark one raises :class:`_Dark` for the sequencer to judge);
* late files — after a reshoot the stragglers are drained into ``raw/rejected/`` and journaled
  as extras, never kept.

It is a mixin: the host sets ``settings`` (:class:`~dome.settings.CaptureSettings`), ``hot``
(:class:`~dome.hotfolder.HotFolder`), ``session_dir``, ``counts``, ``_journal``, ``_known``,
``_size``, ``_dark_signal``, ``_last_shot``, ``_last_check``, ``_inflight`` and ``_latencies``,
and provides ``_keepalive`` and ``_tick_every`` (:class:`dome.recovery.LinkRecovery`).

Examples
--------
>>> from dome.hotfolder import HotFolder
>>> from dome.settings import CaptureSettings
>>> class Host(FrameIntake):
...     def __init__(self):
...         self.settings = CaptureSettings(frame_timeout_s=2.0, drain_s=0.5)
...         self.hot = HotFolder(".", settle_s=0.1)
...         self._inflight, self._latencies = [], []
>>> host = Host()
>>> host.latency_s, host.frame_timeout()
(None, 2.0)
>>> host._latencies = [1.0, 3.0]  # a slow camera: wait 1.5 times its delay (+ settle time)
>>> host.latency_s, round(host.frame_timeout(), 2), round(host._quiet_s(), 2)
(3.0, 4.6, 4.6)
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from dome.frames import FrameError, FrameInfo, inspect_frame
from dome.session import RAW_DIR

__all__ = ["FrameIntake"]


class _Dark(Exception):
    def __init__(self, info: FrameInfo, data: bytes):
        self.info, self.data = info, data


class FrameIntake:
    """Camera timing, file verification and late-file draining for a capture run (a mixin)."""

    @property
    def latency_s(self) -> float | None:
        """Get the longest shot-to-file delay the camera showed lately (None before any file)."""
        return max(self._latencies) if self._latencies else None

    def frame_timeout(self) -> float:
        """Return how long to wait for a shot's file: the setting, or longer for a slow camera.

        The camera's delay is learnt from the files it delivers (each file is taken for the
        oldest shot still waiting for one, which over- rather than under-estimates it); the
        wait is then at least 1.5 times the longest recent delay.
        """
        latency = self.latency_s
        base = self.settings.frame_timeout_s
        return base if latency is None else max(base, 1.5 * latency + self.hot.settle_s)

    def _quiet_s(self) -> float:
        """Return how long the camera must stay silent before a shot's file is taken as lost."""
        latency = self.latency_s or 0.0
        return max(self.settings.drain_s, 1.5 * latency + self.hot.settle_s)

    def _arrived(self) -> None:
        """A file came: it is the oldest in-flight shot's (a camera delivers in order)."""
        if self._inflight:
            shot, certain = self._inflight.pop(0)
            if certain:  # a SHUTTER whose reply was lost may never have fired: no delay to learn
                self._latencies = (self._latencies + [time.monotonic() - shot])[-8:]

    def _await_frame(self, timeout: float) -> tuple[FrameInfo, bytes] | str | None:
        """Return the first good new frame within ``timeout``; raise _Dark for a black one.

        Returns None on timeout, and ``"rejected"`` as soon as a broken file (truncated, wrong
        size...) came instead of a good one: the LED is then shot again at once.
        """
        deadline = time.monotonic() + timeout
        extensions = 0
        while (left := deadline - time.monotonic()) > 0 or (self.hot.pending() and extensions < 20):
            if left <= 0:  # a file is being written right now: let it finish, do not reshoot
                extensions += 1
                deadline = time.monotonic() + max(self.hot.settle_s, 0.05)
                left = deadline - time.monotonic()
            rejected = False
            for path in self.hot.wait(timeout=left, tick=self._keepalive,
                                      tick_every=self._tick_every()):
                checked = self._check_file(path)
                if self._last_check != "duplicate":
                    self._arrived()
                if checked is None:
                    rejected = rejected or self._last_check == "rejected"
                    continue
                info, data = checked
                if info.signal < self._dark_limit():
                    raise _Dark(info, data)
                return checked
            if rejected:
                return "rejected"
        return None

    def _check_file(self, path: Path) -> tuple[FrameInfo, bytes] | None:
        try:
            data = path.read_bytes()
            info = inspect_frame(path, expected_size=self._size, data=data)
        except (FrameError, OSError) as exc:
            self._last_check = "rejected"
            self.counts["rejected"] += 1
            self._journal.append("file-rejected", source=str(path),
                                 reason=getattr(exc, "reason", "unreadable"), message=str(exc))
            return None
        if info.sha256 in self._known:
            self._last_check = "duplicate"
            self.counts["duplicates"] += 1
            self._journal.append("file-duplicate", source=str(path), sha256=info.sha256)
            return None
        self._last_check = "ok"
        self._known.add(info.sha256)
        if self._size is None:
            self._size = (info.width, info.height)
        return info, data

    def _dark_limit(self) -> float:
        base = self._dark_signal if self._dark_signal is not None else 0.0
        return base + self.settings.min_signal

    def _drain(self, outstanding: int, led: int | None) -> None:
        """Wait for the files of shots still in flight, before another LED is lit.

        Such a file shows ``led`` but is not its frame: it is moved to ``raw/rejected/`` and
        journaled (``file-extra``), never kept. The wait lasts until the camera has been silent
        for :meth:`_quiet_s` (at least ``drain_s``, after the last shot), so a slow camera's late
        file cannot arrive while the next LED is lit; shots still without a file then are
        journaled as lost (``shots-lost``).
        """
        quiet = self._quiet_s()
        deadline = max(self._last_shot + quiet, time.monotonic() + quiet / 2)
        while outstanding > 0 and (left := deadline - time.monotonic()) > 0:
            for path in self.hot.wait(timeout=left, tick=self._keepalive,
                                      tick_every=self._tick_every()):
                deadline = max(deadline, time.monotonic() + quiet)
                try:
                    data = path.read_bytes()
                    info = inspect_frame(path, data=data)
                except (FrameError, OSError):
                    outstanding -= 1
                    self._arrived()
                    self._journal.append("file-extra", source=str(path), led=led, valid=False,
                                         quarantined=self._quarantine(path, led))
                    continue
                if info.sha256 in self._known:
                    self._journal.append("file-duplicate", source=str(path), sha256=info.sha256)
                    continue
                self._known.add(info.sha256)
                outstanding -= 1
                self._arrived()
                self.counts["extras"] += 1
                self._journal.append("file-extra", source=str(path), led=led, valid=True,
                                     sha256=info.sha256, quarantined=self._quarantine(path, led))
        if outstanding > 0:
            self._journal.append("shots-lost", led=led, shots=outstanding,
                                 waited_s=round(quiet, 3))
        self._inflight.clear()

    def _quarantine(self, path: Path, led: int | None) -> str | None:
        """Move a camera file that is no LED's frame to ``raw/rejected/``; return where to."""
        folder = self.session_dir / RAW_DIR / "rejected"
        folder.mkdir(exist_ok=True)
        tag = "dark" if led is None else f"led-{led:03d}"
        target = folder / f"{tag}.late-{path.name}"
        n = 1
        while target.exists():
            n += 1
            target = folder / f"{tag}.late{n}-{path.name}"
        try:
            os.replace(path, target)
        except OSError:
            return None
        return target.relative_to(self.session_dir).as_posix()
