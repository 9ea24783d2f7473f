"""The simulated camera: on each shutter pulse, a real DNG of the scene lit by the dome.

:class:`SimulatedCamera` is wired to the dome's shutter cable (pass its :meth:`trigger` as the
simulator's ``on_shutter``). For each pulse it renders, with :mod:`dome.scene`, the scene lit by
the LEDs that really emit (near point lights at their dome positions, plus a faint ambient),
applies the sensor (as-shot neutral colour response, exposure, shot and read noise, 12-bit
levels), mosaics to RGGB and writes an uncompressed DNG into the hot folder after a realistic
delay, in two chunks as tethering software does, named by its own counter (``IMG_0001.DNG``).

Faults (``faults=``), drawn per shot by a :class:`~dome.schedule.FaultSchedule` keyed by the
LEDs lit and how often they were shot (the same seed gives the same fault to the same shot):

===========  ======================================================================
missed-shot  the camera does not fire: no file
duplicate    the file appears twice (``IMG_0007.DNG`` and ``IMG_0007_1.DNG``)
late-file    the file comes ``late_s`` late
truncated    the file stops part-way and is never finished
===========  ======================================================================

Examples
--------
>>> import tempfile, rawpy
>>> leds = simulated_leds(4)
>>> with tempfile.TemporaryDirectory() as hot, SimulatedCamera(hot, leds=leds, size=(64, 48)) as cam:
...     cam.trigger({2: 255}, 10)
...     path = cam.wait_idle(timeout=10)[-1]
...     with rawpy.imread(str(path)) as raw:
...         raw.raw_image_visible.shape, raw.white_level
((48, 64), 4095)
"""

from __future__ import annotations

import dataclasses
import logging
import queue
import random
import re
import threading
import time
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from dome import scene as _scene
from dome.dng import encode_dng, mosaic_rggb
from dome.kinds import CAMERA_FAULTS, MAX_SIMULATED_PIXELS, MAX_SIMULATED_SIDE, check_simulated_size
from dome.schedule import FaultSchedule
from formats.durable import write_json

__all__ = ["CAMERA_FAULTS", "DEFAULT_CAMERA_RATES", "MAX_SIMULATED_PIXELS", "MAX_SIMULATED_SIDE",
           "SimulatedCamera", "check_simulated_size", "simulated_leds", "simulated_scene"]

log = logging.getLogger(__name__)

DEFAULT_CAMERA_RATES = {"missed-shot": 0.08, "duplicate": 0.08, "late-file": 0.06,
                        "truncated": 0.06}


def simulated_leds(count: int, *, radius_mm: float = 250.0,
                   min_elevation_deg: float = 20.0) -> dict[int, tuple[float, float, float]]:
    """Return LED index (1-based) → position in mm of a simulated dome of ``count`` LEDs.

    The LEDs sit on a hemisphere of ``radius_mm`` around the image centre, spread evenly
    (:func:`dome.scene.hemisphere_directions`) from the zenith down to ``min_elevation_deg``.

    Examples
    --------
    >>> import numpy as np
    >>> leds = simulated_leds(3, radius_mm=100.0)
    >>> sorted(leds), [round(float(np.linalg.norm(p)), 6) for p in leds.values()]
    ([1, 2, 3], [100.0, 100.0, 100.0])
    """
    if not isinstance(count, int) or count < 1:
        raise ValueError(f"count must be a positive integer, got {count!r}")
    if radius_mm <= 0:
        raise ValueError(f"radius_mm must be > 0, got {radius_mm}")
    dirs = _scene.hemisphere_directions(count, min_elevation_deg=min_elevation_deg)
    return {i + 1: tuple(float(v) * radius_mm for v in d) for i, d in enumerate(dirs)}


def simulated_scene(width: int, height: int, *, seed: int = 0, field_mm: float = 100.0,
                    dome_radius_mm: float = 250.0) -> _scene.Scene:
    """Return the simulated camera's scene: a relief, two chrome spheres, a white patch.

    The image spans ``field_mm`` across; the spheres (radius 15 % of the short side) sit
    upper-left and lower-right so they never hide the relief or the white patch.
    """
    base = _scene.default_scene(width, height, seed=seed, pixel_size_mm=field_mm / width,
                                dome_radius_mm=dome_radius_mm, light_size_deg=4.0)
    radius = round(0.15 * min(width, height), 1)
    spheres = (_scene.SphereSpec((round(0.3 * height, 1), round(0.15 * width, 1)), radius, "chrome"),
               _scene.SphereSpec((round(0.7 * height, 1), round(0.85 * width, 1)), radius, "chrome"))
    return dataclasses.replace(base, spheres=spheres)


class SimulatedCamera:
    """A camera on the dome's shutter cable that writes DNGs into a hot folder.

    Parameters
    ----------
    hot_folder : path
        Where files appear (created if missing).
    leds : mapping of int to (x, y, z)
        LED positions in mm, dome frame (see :func:`simulated_leds`).
    size : (int, int)
        Image ``(width, height)``, both even, at least 32.
    scene : dome.scene.Scene, optional
        Default :func:`simulated_scene` of that size.
    faults : iterable of str
        Kinds from :data:`CAMERA_FAULTS`.
    rates : dict, optional
        Per-shot probability of each enabled fault (default :data:`DEFAULT_CAMERA_RATES`).
    seed : int
        Seed of the fault draws and of the sensor noise.
    delay_s : (float, float)
        Range of the delay from the end of the pulse to the file.
    late_s : float
        Extra delay of a late file.
    exposure : float
        Raw level (fraction of the white level) of a radiance of 1 on the green channel.
    neutral : (float, float, float)
        The sensor's response to white light (AsShotNeutral).
    noise : bool
        Add shot and read noise.
    ambient : float
        Brightness of the stray light that is there with every LED off.
    led_gains : mapping of int to float, optional
        Brightness of each LED (default 1).
    """

    black, white = 256, 4095

    def __init__(self, hot_folder, *, leds: Mapping[int, Iterable[float]],
                 size: tuple[int, int] = (160, 120), scene: _scene.Scene | None = None,
                 faults: Iterable[str] = (), rates: dict[str, float] | None = None, seed: int = 0,
                 delay_s: tuple[float, float] = (0.05, 0.15), late_s: float = 1.5,
                 exposure: float = 0.85, neutral: tuple[float, float, float] = (0.55, 1.0, 0.75),
                 noise: bool = True, ambient: float = 0.004,
                 led_gains: Mapping[int, float] | None = None) -> None:
        faults = tuple(faults)
        unknown = sorted(set(faults) - set(CAMERA_FAULTS))
        if unknown:
            raise ValueError(f"faults must be among {CAMERA_FAULTS}, got {unknown}")
        width, height = check_simulated_size(tuple(int(v) for v in size))
        if not leds:
            raise ValueError("leds must give at least one LED position")
        if not 0 < exposure <= 4:
            raise ValueError(f"exposure must be in (0, 4], got {exposure}")
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        if not (0 <= delay_s[0] <= delay_s[1] <= 600 and 0 <= late_s <= 600):
            raise ValueError(f"delay_s must be 0 <= low <= high <= 600 and late_s in [0, 600], "
                             f"got {delay_s}, {late_s}")
        self.hot_folder = Path(hot_folder)
        self.hot_folder.mkdir(parents=True, exist_ok=True)
        self.leds = {int(k): np.asarray(v, float) for k, v in leds.items()}
        self.size = (width, height)
        self.scene = scene if scene is not None else simulated_scene(width, height, seed=seed)
        if (self.scene.width, self.scene.height) != (width, height):
            raise ValueError(f"scene is {self.scene.width}x{self.scene.height}, size is {size}")
        self.faults = faults
        self.rates = {k: v for k, v in {**DEFAULT_CAMERA_RATES, **(rates or {})}.items() if k in faults}
        self.seed = int(seed)
        self.delay_s = (float(delay_s[0]), float(delay_s[1]))
        self.late_s = float(late_s)
        self.exposure = float(exposure)
        self.neutral = tuple(float(v) for v in neutral)
        self.noise = bool(noise)
        self.ambient = float(ambient)
        self.led_gains = {int(k): float(v) for k, v in (led_gains or {}).items()}
        self._rng = random.Random(seed)  # timings only: the faults come from the schedule
        self._schedule = FaultSchedule(seed, self.rates)
        self._queue: queue.Queue = queue.Queue()
        self._thread: threading.Thread | None = None
        self._stopping = threading.Event()
        self._idle = threading.Condition()
        self._pending = 0  # shots triggered and not yet written (or dropped)
        self._ambient_image: np.ndarray | None = None
        self.shots = 0
        self.files: list[Path] = []
        self.fault_log: list[dict] = []
        self._counter = self._last_number()

    # -- lifecycle -------------------------------------------------------------------------------
    def start(self) -> SimulatedCamera:
        """Start the camera's worker thread."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="rtiflow-camera-sim", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the worker; shots still in the camera are dropped."""
        self._stopping.set()
        self._queue.put(None)
        if self._thread is not None:
            self._thread.join(timeout=10)
            self._thread = None
        with self._idle:  # the shots still queued are dropped
            self._pending = 0
            self._idle.notify_all()

    def __enter__(self) -> SimulatedCamera:
        return self.start()

    def __exit__(self, *exc_info) -> None:
        self.stop()

    def wait_idle(self, *, timeout: float = 10.0) -> list[Path]:
        """Wait until every triggered shot is written (or dropped); return all files so far.

        ``timeout`` is an upper bound: it returns as soon as the last shot is done.
        """
        with self._idle:
            self._idle.wait_for(lambda: self._pending == 0, timeout=timeout)
        return list(self.files)

    # -- the shutter cable -----------------------------------------------------------------------
    def trigger(self, emitting: Mapping[int, int], pulse_ms: int = 100) -> None:
        """Take a picture of the scene lit by ``emitting`` ``{led: level}`` (returns at once)."""
        self.shots += 1
        with self._idle:
            self._pending += 1
        self._queue.put((time.monotonic() + pulse_ms / 1000, dict(emitting), self.shots))

    # -- the picture -----------------------------------------------------------------------------
    def radiance(self, emitting: Mapping[int, int]) -> np.ndarray:
        """Return the linear scene radiance ``(H, W, 3)`` under ``emitting`` plus the ambient."""
        if self._ambient_image is None:
            self._ambient_image = _scene.render(self.scene, (0.0, 0.0, 1.0)) * self.ambient
        image = self._ambient_image.copy()
        for led, level in emitting.items():
            if led not in self.leds:
                raise ValueError(f"led {led} has no position in this camera's dome")
            intensity = level / 255 * self.led_gains.get(led, 1.0)
            image += _scene.render(self.scene, self.leds[led], kind="point", intensity=intensity)
        return image

    def render_raw(self, emitting: Mapping[int, int], *, shot: int = 0) -> np.ndarray:
        """Return the uint16 RGGB mosaic the sensor records under ``emitting``."""
        signal = self.radiance(emitting) * (np.asarray(self.neutral, np.float32) * self.exposure)
        dn = mosaic_rggb(signal) * (self.white - self.black)
        if self.noise:
            rng = np.random.default_rng([self.seed, shot])
            sigma = np.sqrt(1.5**2 + np.maximum(dn, 0) / 4.0)
            dn = dn + rng.standard_normal(dn.shape) * sigma
        return np.clip(np.rint(dn + self.black), 0, self.white).astype(np.uint16)

    def measure_render_s(self) -> float:
        """Render and encode one frame now (one LED lit); return how many seconds it took.

        The time the camera itself needs per frame, on this machine: a capture's frame timeout
        must leave room for it (shots queue up behind a frame being rendered).
        """
        self.radiance({})  # the ambient image, made once
        start = time.perf_counter()
        raw = self.render_raw({min(self.leds): 255})
        encode_dng(raw, black=self.black, white=self.white, neutral=self.neutral)
        return time.perf_counter() - start

    def ground_truth(self) -> dict:
        """Return what a calibration should find: image size, dome radius, LEDs, spheres."""
        sc = self.scene
        return {
            "image_size": [sc.width, sc.height],
            "dome_radius_mm": float(sc.dome_radius_mm),
            "pixel_size_mm": float(sc.pixel_size_mm),
            "camera": "orthographic",
            "leds": [{"index": i, "position_mm": [round(float(v), 6) for v in p]}
                     for i, p in sorted(self.leds.items())],
            "spheres": [{"center_px": [s.center[1], s.center[0]], "center_rc": list(s.center),
                         "radius_px": s.radius, "material": s.material} for s in sc.spheres],
            "white_patch_rc": list(sc.white_patch) if sc.white_patch else None,
            "black_level": self.black, "white_level": self.white,
            "as_shot_neutral": list(self.neutral), "exposure": self.exposure,
            "faults": list(self.faults), "seed": self.seed,
        }

    def write_ground_truth(self, folder, **extra) -> Path:
        """Write :meth:`ground_truth` (plus ``extra`` keys) to ``folder/simulator.json``."""
        return write_json(Path(folder) / "simulator.json", {**self.ground_truth(), **extra},
                          indent=1)

    # -- the worker ------------------------------------------------------------------------------
    def _last_number(self) -> int:
        numbers = [int(m.group(1)) for p in self.hot_folder.glob("IMG_*")
                   if (m := re.match(r"IMG_(\d+)", p.name))]
        return max(numbers, default=0)

    def _draw(self, emitting: Mapping[int, int]) -> str | None:
        # keyed by the light of the shot and how often it was shot: the same seed gives the same
        # fault to the n-th shot of an LED, whatever came before it
        lit = ",".join(f"{k}:{v}" for k, v in sorted(emitting.items()))
        return self._schedule.draw(f"shot|lit={lit}")

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is None or self._stopping.is_set():
                return
            try:
                self._shoot(*item)
            except Exception:  # a camera thread must never die silently mid-session
                log.exception("simulated camera failed on a shot")
            finally:
                with self._idle:
                    self._pending -= 1
                    self._idle.notify_all()

    def _sleep_until(self, when: float) -> bool:
        while (left := when - time.monotonic()) > 0:
            if self._stopping.wait(min(left, 0.05)):
                return False
        return True

    def _shoot(self, t_exposed: float, emitting: dict[int, int], shot: int) -> None:
        kind = self._draw(emitting)
        if kind == "missed-shot":
            self.fault_log.append({"fault": kind, "shot": shot})
            return
        self._counter += 1
        name = f"IMG_{self._counter:04d}.DNG"
        data = encode_dng(self.render_raw(emitting, shot=shot), black=self.black, white=self.white,
                          neutral=self.neutral, description=f"shot {shot}")
        when = t_exposed + self._rng.uniform(*self.delay_s)
        if kind == "late-file":
            when += self.late_s
        if not self._sleep_until(when):
            return
        path = self.hot_folder / name
        cut = len(data) // 2 if kind != "truncated" else int(len(data) * self._rng.uniform(0.3, 0.9))
        with open(path, "wb") as f:  # written in place, in two parts, like a tethering copy
            f.write(data[:cut])
            f.flush()
            if kind != "truncated":
                time.sleep(0.02)
                f.write(data[cut:])
        self.files.append(path)
        if kind:
            self.fault_log.append({"fault": kind, "shot": shot, "file": name})
        if kind == "duplicate":
            time.sleep(0.03)
            copy = path.with_name(f"{path.stem}_1{path.suffix}")
            copy.write_bytes(data)
            self.files.append(copy)
