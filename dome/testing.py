"""Test helpers: scripted byte exchanges, and a checker of simulated sessions' frames.

Scripted exchanges follow the idea of pymeasure's ``expected_protocol``:

:func:`expected_exchange` hands out a :class:`~dome.driver.Dome` on a :class:`ScriptedTransport`
that checks every byte the driver writes against a script of ``(sent, received)`` pairs and
fails, at the end of the block, if any pair was left unused or any reply left unread. A pair
with ``sent=None`` is a line the dome sends on its own (a ready banner); ``received=None`` is a
reply that never comes (the driver then times out at once: a script never sleeps).

Examples
--------
>>> script = [(b"1 HELLO\\n", b"1 OK model=X fw=2 leds=4 proto=1\\n"),
...           (b"2 SHUTTER 50\\n", None),              # reply lost ...
...           (b"2 SHUTTER 50\\n", b"2 OK shots=1\\n")] # ... same request id resent
>>> with expected_exchange(script) as dome:
...     dome.hello().n_leds, dome.shutter(pulse_ms=50)
(4, 1)
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from dome.driver import Dome
from dome.transport import Transport

__all__ = ["FrameCheck", "ScriptedTransport", "check_simulated_session", "expected_exchange",
           "find_highlights", "wait_until"]

Pair = tuple[bytes | None, bytes | None]


def wait_until(condition, *, what: str, timeout: float = 60.0, poll_s: float = 0.005):
    """Return ``condition()``'s first true value; fail loudly if none comes within ``timeout``.

    For tests that wait for an event (a file appears, a thread has done something), never for a
    fixed time: ``timeout`` is a generous upper bound, the wait ends as soon as it is true.

    Examples
    --------
    >>> wait_until(lambda: 42, what="the answer")
    42
    >>> wait_until(lambda: False, what="never", timeout=0.01)
    Traceback (most recent call last):
    ...
    AssertionError: waited 0.01 s for never
    """
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() >= deadline:
            raise AssertionError(f"waited {timeout:g} s for {what}")
        time.sleep(poll_s)


class ScriptedTransport(Transport):
    """A transport that plays a script of ``(sent, received)`` byte pairs, strictly in order."""

    def __init__(self, pairs: Sequence[Pair]) -> None:
        super().__init__()
        self._pairs = list(pairs)
        self._index = 0
        self._rx = bytearray()
        self._queue_unsolicited()

    @property
    def name(self) -> str:
        """Get the name of this link ('script')."""
        return "script"

    def _queue_unsolicited(self) -> None:
        while self._index < len(self._pairs) and self._pairs[self._index][0] is None:
            self._rx.extend(self._pairs[self._index][1] or b"")
            self._index += 1

    def _write(self, data: bytes) -> None:
        if self._index >= len(self._pairs):
            raise AssertionError(f"unexpected write {data!r}: the script has no pairs left")
        sent, received = self._pairs[self._index]
        if data != sent:
            raise AssertionError(f"pair {self._index}: driver wrote {data!r}, script expects {sent!r}")
        self._index += 1
        self._rx.extend(received or b"")
        self._queue_unsolicited()

    def _read_some(self, timeout: float) -> bytes:
        data, self._rx = bytes(self._rx), bytearray()
        return data

    def _nothing_coming(self) -> bool:
        return not self._rx

    def check_done(self) -> None:
        """Raise AssertionError if pairs are left or received bytes were never read."""
        if self._index != len(self._pairs):
            raise AssertionError(f"unprocessed script pairs remain from {self._index}: "
                                 f"{self._pairs[self._index:]!r} (a command was never sent?)")
        unread = bytes(self._rx) + bytes(self._buffer)
        if unread:
            raise AssertionError(f"the driver never read {unread!r} (a reply was not awaited?)")


@contextlib.contextmanager
def expected_exchange(pairs: Sequence[Pair], *, first_rid: int = 1, **dome_options) -> Iterator[Dome]:
    """Yield a :class:`Dome` on a scripted link; on a clean exit, check the script was used up.

    Parameters
    ----------
    pairs : sequence of (bytes or None, bytes or None)
        The script, as the wire carries it (terminators included).
    first_rid : int
        First request id the driver uses (default 1, so scripts are readable).
    **dome_options
        Passed on to :class:`Dome` (``n_leds``, ``codec``, ``timeout``, ``retries``...).
    """
    transport = ScriptedTransport(pairs)
    dome_options.setdefault("timeout", 0.05)
    dome = Dome(transport, first_rid=first_rid, **dome_options)
    yield dome
    transport.check_done()


# -- checking the frames of a simulated session ---------------------------------------------------


@dataclasses.dataclass(frozen=True)
class FrameCheck:
    """One frame of a simulated session against the ground truth.

    Attributes
    ----------
    led : int
        The LED its file name says.
    identified : int
        The LED whose predicted sphere highlights are nearest to the frame's brightest spots.
    error_px : float
        Largest distance, over the spheres, between found and predicted highlight for ``led``.
    """

    led: int
    identified: int
    error_px: float


def _truth_scene(truth: dict):
    from dome import scene as _scene

    width, height = truth["image_size"]
    spheres = tuple(_scene.SphereSpec(tuple(s["center_rc"]), s["radius_px"], s.get("material", "chrome"))
                    for s in truth["spheres"])
    return _scene.Scene(width, height, spheres, pixel_size_mm=truth["pixel_size_mm"],
                        dome_radius_mm=truth["dome_radius_mm"])


def find_highlights(path, truth: dict) -> np.ndarray:
    """Return the ``(row, col)`` of the brightest spot inside each sphere of a RAW frame.

    The raw mosaic is black-subtracted and white-balanced per site (a white highlight is then
    equally bright on every site), box-filtered 3x3 and searched within 65 % of each sphere's
    radius: a light above 20° elevation is mirrored inside 57 % of the radius, and beyond 71 %
    a chrome sphere mirrors the lit table.
    """
    import cv2
    import rawpy

    with rawpy.imread(str(path)) as raw:
        visible = raw.raw_image_visible.astype(np.float32)
        colors = raw.raw_colors_visible.copy()
        black = np.asarray(raw.black_level_per_channel, np.float32)[colors]
        wb = np.asarray(raw.camera_whitebalance, np.float32)
        wb[3] = wb[3] or wb[1]
    grey = cv2.blur((visible - black) * wb[colors], (3, 3))
    rows, cols = np.mgrid[: grey.shape[0], : grey.shape[1]]
    found = []
    for sphere in truth["spheres"]:
        r0, c0 = sphere["center_rc"]
        inside = (rows - r0) ** 2 + (cols - c0) ** 2 <= (0.65 * sphere["radius_px"]) ** 2
        masked = np.where(inside, grey, -np.inf)
        found.append(np.unravel_index(int(np.argmax(masked)), masked.shape))
    return np.asarray(found, float)


def check_simulated_session(session_dir) -> list[FrameCheck]:
    """Check every ``raw/led-NNN.dng`` of a simulated session against ``simulator.json``.

    For each frame the sphere highlights are found (:func:`find_highlights`) and compared with
    where :func:`dome.scene.highlight_truth` puts them for every LED of the dome: the frame is
    correct when the nearest LED is the one in its name and the error is about a pixel.
    """
    from dome import scene as _scene

    folder = Path(session_dir)
    truth = json.loads((folder / "simulator.json").read_text())
    scene = _truth_scene(truth)
    predicted = {
        led["index"]: np.asarray([h.position for h in _scene.highlight_truth(
            scene, led["position_mm"], kind="point")]) for led in truth["leds"]}
    checks = []
    for path in sorted((folder / "raw").glob("led-*.dng")):
        led = int(path.stem.split("-")[1])
        spots = find_highlights(path, truth)
        errors = {i: float(np.linalg.norm(spots - p, axis=1).max()) for i, p in predicted.items()}
        checks.append(FrameCheck(led, min(errors, key=errors.get), errors[led]))
    return checks
