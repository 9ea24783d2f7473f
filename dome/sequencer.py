"""The capture sequencer: one verified frame per LED, journaled, resumable.

For each LED still missing from the session: LED on → shutter → wait for the camera's new file
→ verify it (complete, readable, the session's size, not a duplicate by sha256, lit) → keep it
as ``raw/led-NNN.<ext>`` → LED off, with every command and every file in the journal.

Invariants that make a lost reply, a reset, a pulled cable or a flaky camera harmless:

* The lit LED never changes while a shot of it may still be on its way. When a shot brings no
  file in ``frame_timeout_s`` the same LED is shot again, and any frame that then arrives —
  the late one or the new one — is a frame of that LED. After a reshoot the sequencer waits
  for the stragglers until the camera has been silent for ``drain_s`` (or 1.5 times its
  observed delay, if longer) before it moves on; they go to ``raw/rejected/``, journaled as
  extras, so a slow camera's late file is never taken for the next LED's frame.
* The frame timeout grows to 1.5 times the camera's observed shot-to-file delay when that is
  longer than ``frame_timeout_s`` (:meth:`CaptureSequencer.frame_timeout`).
* A file is verified before it counts: a half-written file, a truncated one, a duplicate copy
  and a file of the wrong size are journaled and skipped.
* A dark frame (no light above ``min_signal``, or above the dark frame) is never kept as the
  LED's frame. If the dome says the LED is on, the LED is shot once more; dark twice means a
  dead LED, named in session.json and the result.
* A link error (timeout, reset banner, disconnect) makes the driver recover (handshake, reopen
  the port) and the LED is switched on again before the next shot.
* A kept frame is never overwritten (``os.link`` refuses an existing name).
* A dome of another dialect (:mod:`dome.dialects`) changes only how the LEDs are asked: one
  without a shutter cable has the camera fired by ``trigger`` (the host), one whose LEDs go off
  by themselves has its LED switched on again before every shot, one without a status query
  has a dark frame taken as a lost ON (on again; three dark frames, not two, make it dead).
  In every dialect the frame counts only when the camera's verified file for the shot is in.

The camera's side (timing, verification, late files) is :class:`dome.intake.FrameIntake`, the
link's side (journaled commands, keepalives, recovery) :class:`dome.recovery.LinkRecovery`.

Examples
--------
See :func:`dome.capture.simulate_capture` for a whole session on the simulated dome.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from dome.driver import Dome
from dome.errors import CaptureError, DomeConnectionError, DomeError
from dome.frames import FrameError, FrameInfo, inspect_frame
from dome.hotfolder import HotFolder
from dome.intake import FrameIntake, _Dark
from dome.recovery import LinkRecovery
from dome.session import (RAW_DIR, Journal, frame_name, load_session, session_progress,
                          store_frame, update_session)
from dome.settings import CaptureResult, CaptureSettings

__all__ = ["CaptureResult", "CaptureSequencer", "CaptureSettings"]  # the result and settings: dome.settings

log = logging.getLogger(__name__)
Progress = Callable[[int, int], None]


class CaptureSequencer(FrameIntake, LinkRecovery):
    """Shoot the missing frames of a session folder.

    Parameters
    ----------
    dome : Dome
        An open, handshaken dome (its camera fires on :meth:`Dome.shutter`).
    hot_folder : HotFolder or path
        Where the camera's files appear.
    session_dir : path
        A folder made by :func:`dome.session.new_session` (or one to resume).
    leds : sequence of int, optional
        Must equal the session's LED list when given (default: the session's).
    settings : CaptureSettings, optional
        Default: the settings recorded in session.json under ``capture``, else the defaults.
    retry_dead : bool
        Shoot LEDs found dead in an earlier run again.
    trigger : callable, optional
        ``trigger(pulse_ms)`` fires the camera from the host (tethering), for a dome whose dialect
        has no shutter cable (no ``shutter`` capability); its files are then the only evidence.
    """

    def __init__(self, dome: Dome, hot_folder: HotFolder | str | os.PathLike, session_dir,
                 leds: Sequence[int] | None = None, *, settings: CaptureSettings | None = None,
                 retry_dead: bool = False, trigger: Callable[[int], None] | None = None) -> None:
        # a dome that has not said what it can (no handshake yet) is taken to have a shutter
        shutter = dome.info is None or "shutter" in dome.capabilities
        if not shutter and trigger is None:
            raise CaptureError(f"the dome on {dome.port} has no shutter cable "
                               f"({dome.codec.name} dialect): the camera needs a trigger")
        self.trigger = None if shutter else trigger
        self.session_dir = Path(session_dir)
        data = load_session(self.session_dir)
        if leds is not None and list(leds) != data["leds"]:
            raise ValueError(f"leds must equal the session's LED list {data['leds'][:8]}...")
        if settings is None:
            settings = CaptureSettings.from_json(data.get("settings", {}).get("capture", {}))
        self.dome = dome
        self.hot = hot_folder if isinstance(hot_folder, HotFolder) else HotFolder(hot_folder)
        self.settings = settings
        self.retry_dead = retry_dead
        self.leds = list(data["leds"])
        n = dome.n_leds
        if n is not None and max(self.leds) > n:
            raise CaptureError(f"session {self.session_dir} uses LED {max(self.leds)} but the dome "
                               f"on {dome.port} has {n} LEDs (wrong profile?)")
        self.counts = dict.fromkeys(("shots", "reshoots", "duplicates", "rejected", "extras",
                                     "recoveries", "dark_strikes"), 0)
        self._journal: Journal | None = None
        self._known: set[str] = set()
        self._size = settings.expected_size
        self._dark_signal: float | None = None
        self._frames: dict[int, dict] = {}
        self._dead: list[int] = []
        self._captured: list[int] = []
        self._last_shot = 0.0
        self._lit_led: int | None = None  # the LED being shot, switched on again after a recovery
        self._last_check = ""
        # (monotonic time, fired for sure) of each shot whose file has not come
        self._inflight: list[tuple[float, bool]] = []
        self._latencies: list[float] = []  # recent shot-to-file delays (oldest shot first)

    # -- the run ---------------------------------------------------------------------------------
    def run(self, *, progress: Progress | None = None) -> CaptureResult:
        """Shoot every missing frame; return the :class:`CaptureResult`.

        Raises
        ------
        DomeError
            The dome stayed unreachable or refused a command; the session is left resumable
            (state ``interrupted``) and the error names it.
        """
        folder = self.session_dir
        before = session_progress(folder, retry_dead=self.retry_dead)
        before.check_unchanged()  # a damaged or replaced frame is refused, never shot over
        self._frames = dict(before.done)
        self._dead = list(before.dead)
        self._known = {r["sha256"] for r in before.done.values()}
        if before.dark_record:
            self._known.add(before.dark_record["sha256"])
            self._dark_signal = before.dark_record.get("signal")
        if self._size is None and before.done:
            first = next(iter(before.done.values()))
            if first.get("size"):
                self._size = tuple(first["size"])
        total = len(self.leds) + (1 if before.dark_needed else 0)
        self._journal = Journal(folder)
        previous_hook = self.dome.on_exchange
        self.dome.on_exchange = self._on_exchange
        data = load_session(folder)
        update_session(folder, state="capturing", runs=int(data.get("runs", 0)) + 1)
        self._journal.append("run-start", resumed=bool(before.done or before.dark_done),
                             missing=before.missing, done=sorted(before.done), dead=before.dead,
                             dome=self.dome.info.model if self.dome.info else None,
                             port=self.dome.port, pid=os.getpid())
        self.hot.snapshot()
        for stale in (folder / RAW_DIR).glob(".*.tmp"):
            stale.unlink()
        state, error = "interrupted", None
        try:
            self._guard(lambda: self.dome.set_watchdog(self.settings.watchdog_ms))
            self._guard(self.dome.all_off)
            for led, path in before.unjournaled.items():
                self._adopt(led, path)
            done = len(self._frames) + len(self._dead) + (1 if before.dark_done else 0)
            if progress:
                progress(done, total)
            dark_frame = before.dark_record["file"] if before.dark_record else None
            if before.dark_needed and not before.dark_done:
                dark_frame = self._shoot_dark()
                done += 1
                if progress:
                    progress(done, total)
            failures = 0
            for led in self.leds:
                if led in self._frames or led in self._dead:
                    continue
                outcome = self._shoot_led(led)
                failures = failures + 1 if outcome == "failed" else 0
                if failures >= 2:
                    raise CaptureError(f"the camera delivered no usable frame for 2 LEDs in a row "
                                       f"(last: LED {led}); check the camera and the hot folder "
                                       f"{self.hot.folder}")
                done += outcome != "failed"
                if progress:
                    progress(done, total)
            missing = [i for i in self.leds if i not in self._frames and i not in self._dead]
            state = "complete" if not missing and (dark_frame or not before.dark_needed) else "incomplete"
        except DomeError as exc:
            error = exc
            exc.session_dir = folder  # so a caller can name the session to resume
            raise
        finally:
            try:
                self._guard(self.dome.all_off, recover=False)
            except DomeError:
                pass
            self.dome.on_exchange = previous_hook
            result = self._finish(state, error, before)
            self._journal.close()
        return result

    def _finish(self, state: str, error: Exception | None, before) -> CaptureResult:
        folder = self.session_dir
        progress = session_progress(folder)
        frames = {led: rec["file"] for led, rec in sorted(progress.done.items())}
        dead = sorted(set(self._dead))
        missing = [i for i in self.leds if i not in frames and i not in dead]
        dark = progress.dark_record["file"] if progress.dark_record else None
        self._journal.append("run-end", state=state, error=str(error) if error else None,
                             captured=self._captured, dead=dead, missing=missing, counts=self.counts)
        update_session(folder, state=state, dead_leds=dead, dark_frame=dark,
                       frames=[{"led": led, "file": rec["file"], "sha256": rec["sha256"],
                                "signal": rec.get("signal"), "clipped": rec.get("clipped")}
                               for led, rec in sorted(progress.done.items())],
                       summary={"frames": len(frames), "dead": dead, "missing": missing,
                                "counts": self.counts, "error": str(error) if error else None})
        return CaptureResult(folder, state, list(self._captured), frames, dead, missing, dark,
                             dict(self.counts))

    # -- one LED ---------------------------------------------------------------------------------
    def _shoot_led(self, led: int) -> str:
        s = self.settings
        fired = maybe_fired = received = strikes = 0  # maybe: a SHUTTER whose reply never came
        light_on = False
        evidence: list[tuple[FrameInfo, bytes]] = []
        outcome = "failed"
        while fired < s.max_shots:
            try:
                if not light_on:
                    self.dome.led_on(led, level=s.level)
                    light_on = True
                    self._lit_led = led  # a keepalive's recovery switches it on again
                maybe_fired += 1
                self._fire(led, fired)
                fired += 1
                if self.dome.codec.self_timed_leds:
                    light_on = False  # it goes off by itself: switched on again for a reshoot
                found = self._await_frame(self.frame_timeout())
            except _Dark as dark:
                received += 1
                lit = self._led_is_lit(led)
                if lit is False:
                    self._journal.append("led-found-off", led=led)
                    light_on = False
                    continue
                if lit is None:  # no status query: the ON may have been lost, send it again
                    light_on = False
                strikes += 1
                self.counts["dark_strikes"] += 1
                evidence.append((dark.info, dark.data))
                self._journal.append("dark-frame-for-led", led=led, source=str(dark.info.path),
                                     sha256=dark.info.sha256, signal=round(dark.info.signal, 6))
                if strikes >= (2 if lit else 3):
                    self._declare_dead(led, evidence)
                    outcome = "dead"
                    break
                continue
            except DomeConnectionError as exc:
                self._recover(exc)
                light_on = False
                continue
            if found is None or found == "rejected":
                # the LED stays on: whatever file comes now, late or new, shows this LED
                self._journal.append("no-frame", led=led, shot=fired,
                                     timeout_s=round(self.frame_timeout(), 3),
                                     reason="timeout" if found is None else "bad file")
                continue
            received += 1
            info, data = found
            self._keep(led, info, data, fired)
            outcome = "ok"
            break
        if outcome == "failed":
            self._journal.append("led-failed", led=led, shots=fired)
        self.counts["reshoots"] += max(0, fired - 1)
        self._lit_led = None
        self._guard(lambda: self.dome.led_off(led))
        if maybe_fired > received:
            self._drain(maybe_fired - received, led)
        return outcome

    def _fire(self, led: int | None, previous: int) -> None:
        self.counts["shots"] += 1
        self._journal.append("shot", led=led, attempt=previous + 1)
        self._last_shot = time.monotonic()
        self._inflight.append((self._last_shot, False))
        if self.trigger is not None:
            self.trigger(self.settings.pulse_ms)
        else:
            self.dome.shutter(pulse_ms=self.settings.pulse_ms)
        self._inflight[-1] = (self._last_shot, True)

    def _led_is_lit(self, led: int) -> bool | None:
        """Ask the dome whether ``led`` is on; None when its dialect has no status query."""
        if self.dome.info is not None and "status" not in self.dome.capabilities:
            return None
        return self._guard(lambda: led in self.dome.status().lit)

    # -- keeping frames --------------------------------------------------------------------------
    def _store(self, name: str, data: bytes) -> Path:
        return store_frame(self.session_dir, name, data)

    def _record(self, led: int, info: FrameInfo, path: Path, shots: int, **extra) -> dict:
        rel = path.relative_to(self.session_dir).as_posix()
        return self._journal.append(
            "frame", led=led, file=rel, source=str(info.path), sha256=info.sha256,
            bytes=info.nbytes, size=[info.width, info.height], signal=round(info.signal, 6),
            clipped=info.clipped, shots=shots, **extra)

    def _keep(self, led: int, info: FrameInfo, data: bytes, shots: int) -> None:
        path = self._store(frame_name(led, info.path.suffix), data)
        self._frames[led] = self._record(led, info, path, shots)
        self._captured.append(led)

    def _adopt(self, led: int, path: Path) -> None:
        """A frame in raw/ that the journal does not know (crash right after the rename)."""
        try:
            info = inspect_frame(path, expected_size=self._size)
        except FrameError as exc:
            quarantine = self.session_dir / RAW_DIR / "rejected"
            quarantine.mkdir(exist_ok=True)
            target = quarantine / f"{path.stem}.unjournaled{path.suffix}"
            os.rename(path, target)
            self._journal.append("frame-quarantined", led=led, file=str(target), message=str(exc))
            return
        if self._size is None:
            self._size = (info.width, info.height)
        self._known.add(info.sha256)
        self._frames[led] = self._record(led, info, path, 0, adopted=True)

    def _declare_dead(self, led: int, evidence: list[tuple[FrameInfo, bytes]]) -> None:
        quarantine = self.session_dir / RAW_DIR / "rejected"
        quarantine.mkdir(exist_ok=True)
        files = []
        for n, (info, data) in enumerate(evidence, 1):
            name = f"led-{led:03d}.dark-{n}{info.path.suffix.lower()}"
            if not (quarantine / name).exists():
                (quarantine / name).write_bytes(data)
            files.append(f"{RAW_DIR}/rejected/{name}")
        self._dead.append(led)
        self._journal.append("dead-led", led=led, evidence=files,
                             signal=[round(i.signal, 6) for i, _ in evidence],
                             limit=round(self._dark_limit(), 6))
        log.info("LED %d gives no light: declared dead", led)

    def _shoot_dark(self) -> str | None:
        s = self.settings
        fired = maybe_fired = received = 0
        kept = None
        while fired < s.max_shots and kept is None:
            try:
                self.dome.all_off()
                maybe_fired += 1
                self._fire(None, fired)
                fired += 1
                deadline = time.monotonic() + self.frame_timeout()
                while kept is None and (left := deadline - time.monotonic()) > 0:
                    for path in self.hot.wait(timeout=left, tick=self._keepalive,
                                              tick_every=self._tick_every()):
                        checked = self._check_file(path)
                        if self._last_check != "duplicate":
                            self._arrived()
                        if checked is not None:
                            received += 1
                            kept = checked
                            break
            except DomeConnectionError as exc:
                self._recover(exc)
        if maybe_fired > received:
            self._drain(maybe_fired - received, None)
        if kept is None:
            self._journal.append("dark-failed", shots=fired)
            return None
        info, data = kept
        path = self._store(f"dark{info.path.suffix.lower()}", data)
        rel = path.relative_to(self.session_dir).as_posix()
        self._journal.append("dark-frame", file=rel, source=str(info.path), sha256=info.sha256,
                             bytes=info.nbytes, size=[info.width, info.height],
                             signal=round(info.signal, 6), shots=fired)
        self._dark_signal = info.signal
        if info.signal >= s.min_signal:
            self._journal.append("warning", message=f"dark frame is not dark (level "
                                 f"{info.signal:.3f}): stray light in the room?")
        return rel
