"""Controller-driven runs: the dome shoots the whole sequence on its own timer, the host says "go".

Some controllers run the sequence themselves: the "RTI v1.0" sketch's ``<5,ms>`` lights LED
after LED and pulses the camera's release on its own clock (docs/dome-protocol.md §9.2). The
host then only has the camera's files, and nothing on them says which LED they show.
:class:`ControllerRun` makes such a run as trustworthy as an LED-by-LED capture:

1. **go** — ``<5,ms>`` is written once (a resend would queue a second run behind the first);
   the run's lines (start, one per shot, end) give the controller's own schedule, and every
   new file in the hot folder is taken with the time it came.
2. **match** — every file is verified (complete, readable, the session's size, not a byte
   copy) and matched to an LED by the light on the calibration spheres
   (:mod:`dome.highlights`, :mod:`dome.framematch`), the schedule breaking near ties — never by
   arrival order alone. A frame that shows an LED already given (a doubled shot) is an
   *extra*: moved to ``raw/rejected/``, journaled, never used; a dark frame or one that shows
   no LED of the dome is rejected the same way.
3. **reshoot** — each LED without a frame is shot on its own, ``<3,n>`` then ``<6>``, and its
   file must show that LED (the same image check) to count; up to ``max_shots`` tries.
4. **verdict** — one verified frame per LED (``complete``), or a one-line verdict naming the
   LEDs still missing (``incomplete``: ``--resume`` shoots them LED by LED).

The session folder, journal and frame records are those of :mod:`dome.sequencer`, so
developing, calibrating and resuming work the same. :func:`dome.autorun_sim.simulate_controller_run`
runs it on the simulated sketch and camera.

Examples
--------
See :func:`dome.autorun_sim.simulate_controller_run` for a whole run on the simulated dome.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from dome.driver import Dome
from dome.errors import CaptureError, DomeError
from dome.framematch import SphereModel, fit_model, light_offsets, match_frames, refine_near
from dome.frames import FrameError, inspect_frame
from dome.highlights import find_discs, frame_grey, locate_highlights
from dome.hotfolder import HotFolder
from dome.recovery import LinkRecovery
from dome.runwatch import CameraFile, RunWatch
from dome.session import RAW_DIR, Journal, frame_name, load_session, store_frame, update_session
from dome.settings import CaptureResult, CaptureSettings

__all__ = ["ControllerRun", "verdict"]

#: A frame whose highlights are weaker than this fraction of the run's median is dark.
DARK_CONTRAST = 0.25
Progress = Callable[[int, int], None]


def verdict(result: CaptureResult) -> str:
    """Return the one-line verdict of a controller run.

    Examples
    --------
    >>> r = CaptureResult(Path("s"), "complete", [1, 2], {1: "a", 2: "b"}, [], [], None,
    ...                   {"reshoots": 1, "extras": 1})
    >>> verdict(r)
    'controller run: 2 of 2 LEDs verified (1 reshot one by one, 1 extra frame not used)'
    """
    total = len(result.frames) + len(result.missing) + len(result.dead)
    extras = result.counts.get("extras", 0)
    text = (f"controller run: {len(result.frames)} of {total} LEDs verified "
            f"({result.counts.get('reshoots', 0)} reshot one by one, {extras} extra frame"
            f"{'' if extras == 1 else 's'} not used)")
    if result.missing:
        text += f"; NOT verified: LEDs {', '.join(map(str, result.missing))} (use --resume)"
    return text


class ControllerRun(RunWatch, LinkRecovery):
    """One controller-driven run into a session folder.

    Parameters
    ----------
    dome : Dome
        An open, handshaken ``rti-v1`` dome (its codec must know ``RUN``).
    hot_folder : HotFolder or path
        Where the camera's files appear.
    session_dir : path
        A folder made by :func:`dome.session.new_session`; its LEDs are the dome's 1..N in order.
    directions : mapping of int to (x, y, z)
        Each LED's direction (or position in mm) in the dome frame: the dome profile's.
    exposure_ms : int
        The ``ms`` of ``<5,ms>``: the sketch's wait after each shot.
    period_s : float
        Time from one shot of the controller's run to the next (for rti-v1
        :func:`dome.dialects.rtiv1.run_period_s`).
    settings : CaptureSettings, optional
        Timeouts of the reshoots and the link (``frame_timeout_s``, ``drain_s``,
        ``max_shots``...).
    run_slots : int, optional
        Shots of the controller's run, LED 1 first (default: the session's LEDs, rounded up to
        a row of 8; the sketch's own loop is 64). A slot without an LED gives a dark frame.
    """

    def __init__(self, dome: Dome, hot_folder, session_dir, *, directions: Mapping,
                 exposure_ms: int, period_s: float, settings: CaptureSettings | None = None,
                 run_slots: int | None = None) -> None:
        if "RUN" not in dome.codec.verbs:
            raise CaptureError(f"the {dome.codec.name} dome on {dome.port} cannot run the "
                               f"sequence itself (no controller run in its dialect)")
        self.dome = dome
        self.hot = hot_folder if isinstance(hot_folder, HotFolder) else HotFolder(hot_folder)
        self.session_dir = Path(session_dir)
        data = load_session(self.session_dir)
        self.leds = list(data["leds"])
        missing = [i for i in self.leds if i not in directions]
        if missing:
            raise CaptureError(f"no light direction for LEDs {missing[:8]} (dome profile?)")
        self.directions = {int(k): tuple(float(v) for v in directions[k]) for k in self.leds}
        self.exposure_ms, self.period_s = int(exposure_ms), float(period_s)
        self.settings = settings or CaptureSettings()
        self.counts = dict.fromkeys(("shots", "reshoots", "duplicates", "rejected", "extras",
                                     "dark", "recoveries", "reordered"), 0)
        self._journal: Journal | None = None
        self._known: set[str] = set()
        self._frames: dict[int, dict] = {}
        self._captured: list[int] = []
        self._size = self.settings.expected_size
        self._model: SphereModel | None = None
        self._discs = []
        self._tolerance = 0.0
        self._lit_led: int | None = None
        self._offsets = light_offsets([self.directions[i] for i in self.leds])
        self.run_slots = int(run_slots or -(-max(self.leds) // 8) * 8)
        if self.run_slots < max(self.leds):
            raise ValueError(f"run_slots must cover LED {max(self.leds)}, got {self.run_slots}")

    # -- the run ---------------------------------------------------------------------------------
    def run(self, *, progress: Progress | None = None) -> CaptureResult:
        """Go, collect, match, reshoot; return the :class:`~dome.settings.CaptureResult`."""
        folder = self.session_dir
        self._journal = Journal(folder)
        previous_hook, self.dome.on_exchange = self.dome.on_exchange, self._on_exchange
        data = load_session(folder)
        update_session(folder, state="capturing", runs=int(data.get("runs", 0)) + 1)
        self._journal.append("run-start", mode="controller-run", exposure_ms=self.exposure_ms,
                             period_s=self.period_s, leds=self.leds, port=self.dome.port,
                             pid=os.getpid())
        self.hot.snapshot()
        state, error = "interrupted", None
        try:
            self._guard(self.dome.all_off)
            files, slots = self._go()
            self._guard(self.dome.all_off)  # the sketch lights every LED when its run ends
            self._match(files, slots)
            if progress:
                progress(len(self._frames), len(self.leds))
            for led in self.leds:
                if led in self._frames:  # matched already, or a late file of the run came meanwhile
                    continue
                self._reshoot(led)
                if progress:
                    progress(len(self._frames), len(self.leds))
            missing = [i for i in self.leds if i not in self._frames]
            state = "complete" if not missing else "incomplete"
        except DomeError as exc:
            error = exc
            exc.session_dir = folder
            raise
        finally:
            try:
                self._guard(self.dome.all_off, recover=False)
            except DomeError:
                pass
            self.dome.on_exchange = previous_hook
            result = self._finish(state, error)
            self._journal.close()
        return result

    # -- matching --------------------------------------------------------------------------------
    def _verify(self, item: CameraFile) -> bool:
        """Read and check one file; False (journaled, quarantined) when it cannot be a frame."""
        try:
            item.data = item.path.read_bytes()
            item.info = inspect_frame(item.path, expected_size=self._size, data=item.data)
        except (FrameError, OSError) as exc:
            self.counts["rejected"] += 1
            self._journal.append("file-rejected", source=str(item.path),
                                 reason=getattr(exc, "reason", "unreadable"), message=str(exc))
            return False
        if item.info.sha256 in self._known:
            self.counts["duplicates"] += 1
            self._journal.append("file-duplicate", source=str(item.path), sha256=item.info.sha256)
            return False
        self._known.add(item.info.sha256)
        if self._size is None:
            self._size = (item.info.width, item.info.height)
        return True

    def _read_spots(self, item: CameraFile) -> None:
        spots = locate_highlights(frame_grey(item.path), self._discs)
        item.spots = np.array([s.position for s in spots])
        item.contrast = float(min(s.contrast for s in spots))

    def _match(self, files: list[CameraFile], slots: np.ndarray) -> None:
        good = [f for f in files if self._verify(f)]
        if not good:
            return
        greys = [frame_grey(f.path) for f in good[:: max(1, len(good) // 12)]]
        self._discs = find_discs(greys, max_discs=2)
        if not self._discs:
            raise CaptureError(f"no calibration sphere found in the frames of {self.session_dir}: "
                               f"the frames cannot be matched to LEDs")
        for item in good:
            self._read_spots(item)
        level = float(np.median([f.contrast for f in good]))
        lit = []
        for item in good:
            if item.contrast < DARK_CONTRAST * level:
                self.counts["dark"] += 1
                self._set_aside(item, "dark", None)
            else:
                lit.append(item)
        if not lit:
            return
        spots = np.stack([f.spots for f in lit])
        times = np.array([f.came for f in lit])
        self._model = fit_model(spots, self._offsets, starts=self._starts(times, slots))
        positions = np.array([self.directions[i] for i in self.leds])
        if np.median(np.linalg.norm(positions, axis=1)) > 2:  # positions in mm: near lights
            self._model, self._offsets = refine_near(spots, positions, self._size, self._model)
        result = match_frames(spots, self._offsets, times=times, slots=slots,
                              period_s=self.period_s, model=self._model)
        self._tolerance = result.tolerance_px
        order = np.argsort(times, kind="stable")
        by_arrival = {int(f): min(rank, len(self.leds) - 1) for rank, f in enumerate(order)}
        for f, item in enumerate(lit):
            given, best = result.leds[f], result.image_best[f]
            if given is not None and given != by_arrival[f]:
                self.counts["reordered"] += 1
            if given is None:
                kind = "extra" if result.model.errors(spots[f:f + 1], self._offsets)[0, best] \
                    <= result.tolerance_px else "no-led"
                self.counts["extras" if kind == "extra" else "rejected"] += 1
                self._set_aside(item, kind, self.leds[best],
                                error_px=round(float(result.errors_px[f]), 3))
                continue
            led = self.leds[given]
            self._keep(led, item, matched="image+timing", error_px=round(float(result.errors_px[f]), 3),
                       slot=given, arrival=int(np.where(order == f)[0][0]),
                       came_s=round(float(item.came - slots[0]), 3))

    def _starts(self, times: np.ndarray, slots: np.ndarray) -> list:
        """Starting points of the model fit beyond the highlights' spread (many frames missing).

        The spheres' dark discs give each centre and roughly its radius (the rim mirrors the
        table, so the true radius is larger: several are tried); the timing gives pairs: each
        frame for the shot nearest to its time less the camera's usual delay.
        """
        starts: list = []
        if self._discs:
            centers = np.array([d.center for d in self._discs])
            for scale in (1.0, 1.2, 1.4, 1.6, 1.8):
                starts.append(SphereModel(centers, scale * np.array([d.radius for d in self._discs])))
        period = max(self.period_s, 1e-3)
        lag = float(np.median((times - slots.min()) % period))
        slot_of = {round((t - lag) / period, 6): k for k, t in enumerate(slots - slots.min())}
        pairs, taken = [], set()
        for f, t in enumerate(times):
            n = round((t - slots.min() - lag) / period)
            k = min(slot_of.items(), key=lambda kv: abs(kv[0] - n))[1]
            if k not in taken:
                taken.add(k)
                pairs.append((f, k))
        starts.append(pairs)
        return starts

    def _shows(self, item: CameraFile, led: int) -> bool:
        """Return whether a reshot frame shows ``led`` (its best light, within the tolerance)."""
        if self._model is None or item.spots is None:
            return True  # no model (no run frame was lit): its brightness was checked
        errors = self._model.errors(item.spots[None], self._offsets)[0]
        k = self.leds.index(led)
        return int(errors.argmin()) == k and errors[k] <= max(self._tolerance, 1.5)

    # -- reshooting ------------------------------------------------------------------------------
    def _reshoot(self, led: int) -> None:
        """Shoot ``led`` alone (``<3,n>`` + ``<6>``) until a file that shows it comes."""
        s = self.settings
        for shot in range(1, s.max_shots + 1):
            self.counts["reshoots"] += 1
            self.counts["shots"] += 1
            self._journal.append("shot", led=led, attempt=shot, mode="reshoot")
            self._lit_led = led
            self._guard(lambda: self.dome.led_on(led))
            fired = time.monotonic()
            self._guard(lambda: self.dome.shutter(pulse_ms=s.pulse_ms))
            deadline = fired + s.frame_timeout_s
            while (left := deadline - time.monotonic()) > 0 and led not in self._frames:
                for path in self.hot.wait(timeout=left):
                    item = CameraFile(path, time.monotonic())
                    if not self._verify(item):
                        continue
                    if self._discs:
                        self._read_spots(item)
                    if self._shows(item, led):
                        self._keep(led, item, matched="reshoot", shots=shot)
                        break
                    self._claim_late(item)
            self._lit_led = None
            self._guard(lambda: self.dome.led_off(led))
            if led in self._frames:
                return
        self._journal.append("led-failed", led=led, shots=s.max_shots)

    def _claim_late(self, item: CameraFile) -> None:
        """A file that came during a reshoot and shows another LED: a late one of the run."""
        errors = self._model.errors(item.spots[None], self._offsets)[0] if self._model else None
        if errors is not None:
            k = int(errors.argmin())
            other = self.leds[k]
            if errors[k] <= self._tolerance and other not in self._frames:
                self._keep(other, item, matched="image (late)")
                return
        self.counts["extras"] += 1
        self._set_aside(item, "extra", self.leds[int(errors.argmin())] if errors is not None else None)

    # -- keeping and setting aside ---------------------------------------------------------------
    def _keep(self, led: int, item: CameraFile, **extra) -> None:
        info = item.info
        path = store_frame(self.session_dir, frame_name(led, info.path.suffix), item.data)
        rel = path.relative_to(self.session_dir).as_posix()
        self._frames[led] = self._journal.append(
            "frame", led=led, file=rel, source=str(info.path), sha256=info.sha256,
            bytes=info.nbytes, size=[info.width, info.height], signal=round(info.signal, 6),
            clipped=info.clipped, shots=extra.pop("shots", 1), **extra)
        self._captured.append(led)

    def _set_aside(self, item: CameraFile, kind: str, led: int | None, **extra) -> None:
        """Move a file that is no LED's frame to ``raw/rejected/`` and journal it."""
        quarantine = self.session_dir / RAW_DIR / "rejected"
        quarantine.mkdir(exist_ok=True)
        tag = f"led-{led:03d}" if led is not None else "run"
        target = quarantine / f"{tag}.{kind}-{item.path.name}"
        n = 1
        while target.exists():
            n += 1
            target = quarantine / f"{tag}.{kind}{n}-{item.path.name}"
        try:
            os.replace(item.path, target)
            where = target.relative_to(self.session_dir).as_posix()
        except OSError:
            where = None
        self._journal.append("file-extra" if kind == "extra" else "file-rejected",
                             source=str(item.path), led=led, reason=kind, quarantined=where,
                             sha256=item.info.sha256 if item.info else None, **extra)

    def _finish(self, state: str, error: Exception | None) -> CaptureResult:
        frames = {led: rec["file"] for led, rec in sorted(self._frames.items())}
        missing = [i for i in self.leds if i not in frames]
        result = CaptureResult(self.session_dir, state, list(self._captured), frames, [], missing,
                               None, dict(self.counts))
        self._journal.append("run-end", state=state, error=str(error) if error else None,
                             captured=self._captured, missing=missing, counts=self.counts,
                             verdict=verdict(result))
        update_session(self.session_dir, state=state, dead_leds=[], dark_frame=None,
                       frames=[{"led": led, "file": rec["file"], "sha256": rec["sha256"],
                                "signal": rec.get("signal"), "clipped": rec.get("clipped")}
                               for led, rec in sorted(self._frames.items())],
                       summary={"frames": len(frames), "dead": [], "missing": missing,
                                "counts": self.counts, "error": str(error) if error else None,
                                "verdict": verdict(result)})
        return result
