"""A controller-driven run on the simulated "RTI v1.0" sketch and camera, with faults.

:func:`simulate_controller_run` is :func:`dome.capture.simulate_capture` for the pattern where
the dome runs the sequence itself (:mod:`dome.autorun`): the sketch's model on a pty runs
``<5,ms>`` on its own timer and pulses the simulated camera, whose files land in the session's
hot folder. The faults are reproducible from the seed (:class:`dome.schedule.FaultSchedule`
and :func:`dome.schedule.uniform`, keyed by the shot, never by the order of events):

* ``missed-shot``, ``duplicate`` (a byte copy), ``late-file``, ``truncated`` — the camera's own
  (:mod:`dome.camera`), and every link fault of the dome;
* the run's own (:data:`RUN_FAULTS`): ``double-shot`` — the release contact bounces, the
  camera takes the shot twice: an extra frame of the same LED with its own noise (rate per
  shot, default 0.1); ``jitter`` — each of the controller's waits is up to
  :data:`JITTER_S` longer; ``reorder`` — the files reach the hot folder through a transfer
  that reorders them (a tethering or card-reader copy): each is held back a seeded while, so
  they arrive out of order, with the time of their arrival.

The LEDs' directions the matcher gets are the simulated dome's geometry (what its dome profile
would say); the scene itself stays on the camera's side.

Examples
--------
>>> import tempfile
>>> with tempfile.TemporaryDirectory() as captures:
...     result = simulate_controller_run(captures, leds=8, size=(96, 72), seed=2, exposure_ms=20)
...     result.state, sorted(result.frames)
('complete', [1, 2, 3, 4, 5, 6, 7, 8])
"""

from __future__ import annotations

import dataclasses
import os
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from dome.autorun import ControllerRun
from dome.camera import CAMERA_FAULTS, SimulatedCamera, simulated_leds, simulated_scene
from dome.capture import SimulationConfig, check_simulation
from dome.dialects.rtiv1 import RUN_FAULTS, run_period_s
from dome.driver import Dome
from dome.hotfolder import HotFolder
from dome.schedule import uniform
from dome.session import load_session, new_session, update_session
from dome.settings import CaptureResult
from dome.simulator import DOME_FAULTS, Simulator

__all__ = ["Courier", "JITTER_S", "RUN_FAULTS", "simulate_controller_run"]

#: The most a jittered wait of the controller is lengthened, in seconds.
JITTER_S = 0.15
#: Probability per shot of a doubled shot, unless ``rates`` says otherwise.
DOUBLE_RATE = 0.1

#: The camera folder inside the hot folder when files are reordered (hidden: not watched).
STAGING = ".camera"


class Courier:
    """Carry the camera's files into the hot folder out of order (a reordering transfer).

    Each complete file in ``source`` is held back ``hold_s`` times a number drawn from the seed
    and its name, then copied (a new file, a new time) into ``target``.
    """

    def __init__(self, source, target, *, seed: int, hold_s: float = 1.5) -> None:
        self.source, self.target = Path(source), Path(target)
        self.seed, self.hold_s = int(seed), float(hold_s)
        self._watch = HotFolder(self.source, settle_s=0.05, poll_s=0.02)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.delivered: list[str] = []

    def __enter__(self) -> Courier:
        self._watch.snapshot()
        self._thread = threading.Thread(target=self._run, name="rtiflow-courier-sim", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc_info) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)

    def _run(self) -> None:
        held: list[tuple[float, Path]] = []
        while not self._stop.is_set():
            now = time.monotonic()
            for path in self._watch.poll():
                held.append((now + self.hold_s * uniform(self.seed, "courier", path.name), path))
            for item in sorted(held):
                if item[0] > now:
                    break
                held.remove(item)
                data = item[1].read_bytes()
                tmp = self.target / f".{item[1].name}.part"
                tmp.write_bytes(data)
                os.replace(tmp, self.target / item[1].name)
                self.delivered.append(item[1].name)
            self._stop.wait(0.02)


def simulate_controller_run(captures_dir, *, leds: int = 8, size: tuple[int, int] = (160, 120),
                            faults: Sequence[str] = (), seed: int = 0,
                            rates: dict[str, float] | None = None, exposure_ms: int = 100,
                            config: SimulationConfig | None = None,
                            session_id: str | None = None,
                            progress: Callable[[int, int], None] | None = None,
                            on_session: Callable[[Path], None] | None = None) -> CaptureResult:
    """Run a whole controller-driven session on the simulated rti-v1 dome; return the result.

    Parameters
    ----------
    captures_dir : path
        Where the new session folder goes.
    leds : int
        LEDs of the simulated dome (at most 64); its run steps through them, 8 a row.
    faults : sequence of str
        Any of :data:`dome.kinds.ALL_FAULTS` and :data:`RUN_FAULTS`.
    rates : dict, optional
        Probability per command, shot (``double-shot``) or file of each fault kind.
    size, seed, config
        As :func:`dome.capture.simulate_capture`.
    exposure_ms : int
        The ``ms`` of ``<5,ms>``.
    """
    faults = list(faults)
    rates = dict(rates or {})
    run_faults = {f for f in faults if f in RUN_FAULTS}
    others = [f for f in faults if f not in RUN_FAULTS]
    size = check_simulation(leds=leds, size=tuple(size), faults=others, seed=seed,
                            rates={k: v for k, v in rates.items() if k not in RUN_FAULTS},
                            dialect="rti-v1")
    double_rate = float(rates.get("double-shot", DOUBLE_RATE)) if "double-shot" in run_faults else 0.0
    if not 0 <= double_rate <= 1:
        raise ValueError(f"rates must map fault kinds to probabilities in [0, 1], got "
                         f"'double-shot': {double_rate!r}")
    jitter_s = JITTER_S if "jitter" in run_faults else 0.0
    shuffle = "reorder" in run_faults
    if not isinstance(exposure_ms, int) or not 0 <= exposure_ms <= 32767:
        raise ValueError(f"exposure_ms must be an integer in 0..32767, got {exposure_ms!r}")
    config = config or SimulationConfig()
    rows = -(-leds // 8)
    options = {"run_rows": rows, "run_seed": seed, "run_jitter_s": float(jitter_s),
               "run_double_rate": float(double_rate)}
    folder = new_session(captures_dir, leds=list(range(1, leds + 1)), session_id=session_id,
                         object_name="simulated scene",
                         settings={"simulate": {"leds": leds, "size": list(size),
                                                "faults": others, "seed": seed,
                                                "rates": {k: v for k, v in rates.items()
                                                          if k not in RUN_FAULTS},
                                                "dialect": "rti-v1",
                                                "dialect_options": options,
                                                "config": dataclasses.asdict(config)},
                                   "controller_run": {"exposure_ms": exposure_ms,
                                                      "faults": sorted(run_faults)},
                                   "capture": None, "hot_folder": "hot"})
    if on_session is not None:
        on_session(folder)
    hot = folder / "hot"
    hot.mkdir(exist_ok=True)
    camera_dir = hot / STAGING if shuffle else hot
    camera_dir.mkdir(exist_ok=True)
    positions = simulated_leds(leds)
    camera = SimulatedCamera(camera_dir, leds=positions, size=size, seed=seed,
                             scene=simulated_scene(*size, seed=seed),
                             faults=[f for f in others if f in CAMERA_FAULTS], rates=rates,
                             delay_s=config.camera_delay_s, late_s=config.late_s)
    simulator = Simulator(leds=leds, faults=[f for f in others if f in DOME_FAULTS], seed=seed,
                          rates={k: v for k, v in rates.items() if k in DOME_FAULTS}, on_shutter=camera.trigger, boot_s=config.boot_s,
                          slow_s=config.slow_s, unplug_s=config.unplug_s, dialect="rti-v1",
                          dialect_options=options)
    camera.write_ground_truth(folder, dead_leds=list(simulator.dead_leds))
    render_s = camera.measure_render_s()
    settings = config.capture_settings(render_s, expected_size=tuple(size))
    if shuffle:  # the transfer's hold counts as camera delay for the waits
        settings = dataclasses.replace(settings, drain_s=settings.drain_s + 1.5,
                                       frame_timeout_s=settings.frame_timeout_s + 1.5)
    update_session(folder, settings={**load_session(folder)["settings"],
                                     "capture": settings.to_json(), "render_s": round(render_s, 3)})
    courier = Courier(camera_dir, hot, seed=seed) if shuffle else None
    with camera, simulator as path:
        if courier is not None:
            courier.__enter__()
        try:
            with Dome.open(path, codec="rti-v1", timeout=config.reply_timeout_s,
                           ready_timeout=5.0) as dome:
                run = ControllerRun(dome, HotFolder(hot, settle_s=config.settle_s), folder,
                                    directions=positions, exposure_ms=exposure_ms,
                                    period_s=run_period_s(exposure_ms), settings=settings,
                                    run_slots=rows * 8)
                result = run.run(progress=progress)
        finally:
            if courier is not None:
                courier.__exit__(None, None, None)
    result.counts.update({f"fault:{k}": v for k, v in simulator.counts().items()})
    for entry in camera.fault_log:
        key = f"fault:{entry['fault']}"
        result.counts[key] = result.counts.get(key, 0) + 1
    doubled = sum(e["doubled"] for e in simulator.firmware.run_log)
    if doubled:
        result.counts["fault:double-shot"] = doubled
    return result
