"""Whole capture sessions: on a real dome, on the simulated one, and resumed after a crash.

These are the entry points the CLI and the Prefect flows call; each returns a
:class:`~dome.sequencer.CaptureResult` and leaves everything in the session folder.

* :func:`start_session` + :func:`capture` — a real dome on ``port``, frames from ``hot_folder``.
* :func:`simulate_capture` — the pty firmware simulator and the simulated camera, with faults.
* :func:`resume_session` — shoot what a session still misses, with its own recorded settings
  (a simulated session restarts its simulated dome and camera).

Examples
--------
>>> import tempfile
>>> with tempfile.TemporaryDirectory() as captures:
...     result = simulate_capture(captures, leds=4, size=(64, 48), seed=1)
...     result.state, sorted(result.frames)
('complete', [1, 2, 3, 4])
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
from collections.abc import Callable, Sequence
from pathlib import Path

from dome.camera import (CAMERA_FAULTS, SimulatedCamera, check_simulated_size, simulated_leds,
                         simulated_scene)
from dome.driver import Dome
from dome.errors import CaptureError, SessionError
from dome.hotfolder import HotFolder
from dome.kinds import ALL_FAULTS, MAX_SEED
from dome.sequencer import CaptureResult, CaptureSequencer, CaptureSettings
from dome.session import (MAX_LEDS, SESSION_FILE, load_session, new_session, session_progress,
                          update_session)
from dome.dialects import dialect_names
from dome.protocol import get_codec
from dome.simulator import DOME_FAULTS, Simulator

__all__ = ["ALL_FAULTS", "MAX_SEED", "SimulationConfig", "capture", "check_simulation",
           "command_trigger",
           "resume_session", "simulate_capture", "start_session"]

Progress = Callable[[int, int], None]
#: The most LEDs a dialect's controller drives (rtidome: MAX_LEDS).
DIALECT_LEDS = {"rtipy": 72, "rti-v1": 64, "usbio24": 24}
#: The longest simulated timing, in seconds.
MAX_SIMULATED_S = 60.0


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def check_simulation(*, leds, size, faults, seed, rates=None, dialect="rtidome") -> tuple[int, int]:
    """Check the options of a simulated session; return the size. ValueError names the parameter.

    Examples
    --------
    >>> check_simulation(leds=16, size=(160, 120), faults=["garbage"], seed=0)
    (160, 120)
    >>> check_simulation(leds=0, size=(160, 120), faults=[], seed=0)
    Traceback (most recent call last):
    ...
    ValueError: leds must be an integer in 1..9999, got 0
    """
    if not isinstance(leds, int) or isinstance(leds, bool) or not 1 <= leds <= MAX_LEDS:
        raise ValueError(f"leds must be an integer in 1..{MAX_LEDS}, got {leds!r}")
    size = check_simulated_size(size)
    if dialect not in dialect_names():
        raise ValueError(f"dialect must be one of {', '.join(dialect_names())}, got {dialect!r}")
    if leds > DIALECT_LEDS.get(dialect, MAX_LEDS):
        raise ValueError(f"leds must be at most {DIALECT_LEDS[dialect]} for the {dialect} "
                         f"dialect, got {leds}")
    if isinstance(faults, str) or not all(isinstance(f, str) for f in faults):
        raise ValueError(f"faults must be a list of fault kinds, got {faults!r}")
    unknown = sorted(set(faults) - set(ALL_FAULTS))
    if unknown:
        raise ValueError(f"faults must be among {', '.join(ALL_FAULTS)}; got {unknown}")
    if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed <= MAX_SEED:
        raise ValueError(f"seed must be an integer in 0..{MAX_SEED}, got {seed!r}")
    for kind, rate in (rates or {}).items():
        if kind not in ALL_FAULTS or not _is_number(rate) or not 0 <= rate <= 1:
            raise ValueError(f"rates must map fault kinds to probabilities in [0, 1], got "
                             f"{kind!r}: {rate!r}")
    return size


@dataclasses.dataclass(frozen=True)
class SimulationConfig:
    """Timings of the simulated dome and camera (short: a test session takes seconds).

    Attributes
    ----------
    camera_delay_s : (float, float)
        Range of the camera's delay from the shot to the file.
    late_s : float
        Extra delay of a late file.
    boot_s, slow_s, unplug_s : float
        Firmware boot time, lateness of a slow reply, time a pulled cable stays out.
    reply_timeout_s : float
        The driver's reply timeout on the simulated link.
    settle_s : float
        The hot folder's settle time.
    """

    camera_delay_s: tuple[float, float] = (0.04, 0.12)
    late_s: float = 1.0
    boot_s: float = 0.2
    slow_s: float = 0.6
    unplug_s: float = 0.5
    reply_timeout_s: float = 0.25
    settle_s: float = 0.06

    def __post_init__(self):
        delay = self.camera_delay_s
        if not (isinstance(delay, tuple) and len(delay) == 2 and all(map(_is_number, delay))
                and 0 <= delay[0] <= delay[1] <= MAX_SIMULATED_S):
            raise ValueError(f"camera_delay_s must be (low, high) with 0 <= low <= high <= "
                             f"{MAX_SIMULATED_S:g}, got {delay!r}")
        for field in dataclasses.fields(self)[1:]:
            value = getattr(self, field.name)
            if not _is_number(value) or not 0 <= value <= MAX_SIMULATED_S:
                raise ValueError(f"{field.name} must be a number in [0, {MAX_SIMULATED_S:g}], "
                                 f"got {value!r}")
        if self.reply_timeout_s <= 0:
            raise ValueError(f"reply_timeout_s must be > 0, got {self.reply_timeout_s}")

    @classmethod
    def from_json(cls, data) -> SimulationConfig:
        """Return the config recorded in a session (:func:`dataclasses.asdict` of one).

        Raises
        ------
        ValueError
            An unknown key, or a value of the wrong type or out of range, naming it.
        """
        if not isinstance(data, dict):
            raise ValueError(f"must be an object, got {type(data).__name__}")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"unknown key {unknown[0]!r}")
        return cls(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in data.items()})

    def capture_settings(self, render_s: float = 0.0, **overrides) -> CaptureSettings:
        """Return sequencer settings matched to these timings.

        ``render_s`` is the simulated camera's own time per frame on this machine
        (:meth:`~dome.camera.SimulatedCamera.measure_render_s`): the frame timeout and the
        drain leave room for twice that on top of the camera's delay.

        Examples
        --------
        >>> SimulationConfig().capture_settings(render_s=1.0).frame_timeout_s
        2.7
        """
        if render_s < 0:
            raise ValueError(f"render_s must be >= 0, got {render_s}")
        spare = round(2.0 * render_s + max(0.0, self.camera_delay_s[1] - 0.12), 3)
        base = dict(pulse_ms=20, frame_timeout_s=round(0.7 + spare, 3),
                    drain_s=round(1.6 + spare, 3), watchdog_ms=2000, keepalive_s=0.4, reconnect_timeout_s=5.0, max_shots=6)
        return CaptureSettings(**{**base, **overrides})


def start_session(captures_dir, *, leds: Sequence[int], port: str, hot_folder, dark: bool = False,
                  settings: CaptureSettings | None = None, profile: dict | None = None,
                  object_name: str = "", operator: str = "", session_id: str | None = None,
                  dialect: str = "rtidome", trigger_command: Sequence[str] | None = None) -> Path:
    """Create a session folder for a real dome and record how it is to be captured.

    ``dialect`` is the dome's (:func:`dome.dialects.dialect_names`); ``trigger_command`` the
    program (and its arguments) that fires the camera, for a dialect without a shutter cable.
    """
    settings = settings or CaptureSettings()
    if dialect not in dialect_names():
        raise ValueError(f"dialect must be one of {', '.join(dialect_names())}, got {dialect!r}")
    return new_session(captures_dir, leds=leds, dark=dark, profile=profile,
                       object_name=object_name, operator=operator, session_id=session_id,
                       settings={"port": str(port), "hot_folder": str(Path(hot_folder).resolve()),
                                 "dialect": dialect,
                                 "trigger_command": list(trigger_command or []) or None,
                                 "capture": settings.to_json()})


def command_trigger(argv: Sequence[str]) -> Callable[[int], None]:
    """Return a camera trigger that runs ``argv`` (e.g. ``gphoto2 --trigger-capture``) per shot.

    Raises
    ------
    CaptureError
        When the program cannot be run, fails or takes more than a minute (naming it).

    Examples
    --------
    >>> import sys
    >>> command_trigger([sys.executable, "-c", "pass"])(100)
    """
    argv = [str(a) for a in argv]
    if not argv:
        raise ValueError("trigger command must name a program")

    def fire(pulse_ms: int) -> None:
        try:
            subprocess.run(argv, check=True, timeout=60, stdin=subprocess.DEVNULL,
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        except (OSError, subprocess.SubprocessError) as exc:
            raise CaptureError(f"camera trigger {' '.join(argv)[:80]} failed: {exc}") from None

    return fire


def capture(session_dir, *, port: str | None = None, hot_folder=None,
            progress: Progress | None = None, retry_dead: bool = False,
            settle_s: float = 0.3, codec=None, trigger: Callable[[int], None] | None = None,
            on_session: Callable[[Path], None] | None = None) -> CaptureResult:
    """Open the dome on ``port`` (default: the session's) and shoot the session's missing frames.

    ``on_session`` is called with the folder once it has been checked, before the port opens.
    ``codec`` (default: the session's dialect) and ``trigger`` (default: the session's trigger
    command) are for a dome of another dialect, and one without a shutter cable.

    Raises
    ------
    DomePortError, DomeHandshakeError
        No dome on the port.
    SessionError
        The session folder is unusable.
    """
    folder = Path(session_dir)
    data = load_session(folder)
    recorded = data["settings"]
    if recorded.get("simulate"):
        raise SessionError(f"{folder} is a simulated session: use resume_session / --simulate")
    port = port or recorded.get("port")
    hot_folder = hot_folder or recorded.get("hot_folder")
    if not port or not hot_folder:
        raise SessionError(f"{folder}/session.json names no port or hot folder; give them")
    settings = CaptureSettings.from_json(recorded.get("capture") or {})
    if not Path(hot_folder).is_dir():
        raise SessionError(f"hot folder {hot_folder} does not exist (or is not a folder)")
    session_progress(folder).check_unchanged()
    hot = HotFolder(hot_folder, settle_s=settle_s)
    if on_session is not None:
        on_session(folder)
    codec = codec or recorded.get("dialect") or "rtidome"
    command = recorded.get("trigger_command")
    if trigger is None and command:
        if not (isinstance(command, list) and all(isinstance(a, str) for a in command)):
            raise SessionError(f"{folder}/session.json: settings.trigger_command must be a list "
                               f"of strings")
        trigger = command_trigger(command)
    with Dome.open(port, codec=codec, watchdog_ms=settings.watchdog_ms) as dome:
        return CaptureSequencer(dome, hot, folder, settings=settings, retry_dead=retry_dead,
                                trigger=trigger).run(progress=progress)


def simulate_capture(captures_dir=None, *, leds: int = 16, size: tuple[int, int] = (160, 120),
                     faults: Sequence[str] = (), seed: int = 0, dark: bool = False,
                     rates: dict[str, float] | None = None, config: SimulationConfig | None = None,
                     settings: CaptureSettings | None = None,
                     session_dir=None, session_id: str | None = None,
                     progress: Progress | None = None, dialect: str = "rtidome",
                     dialect_options: dict | None = None,
                     on_session: Callable[[Path], None] | None = None) -> CaptureResult:
    """Capture a session on the simulated dome and camera (or resume one: ``session_dir``).

    Parameters
    ----------
    captures_dir : path
        Where the new session folder goes (ignored when ``session_dir`` is given).
    leds : int
        LEDs of the simulated dome; all are shot, 1..leds.
    size : (int, int)
        Image ``(width, height)``.
    faults : sequence of str
        Any of :data:`ALL_FAULTS`.
    seed : int
        Seed of the faults, the dead LED and the sensor noise.
    dark : bool
        Also shoot a dark frame.
    rates : dict, optional
        Probability of each fault kind per command (dome) or per shot (camera).
    config, settings : optional
        Simulation timings and sequencer settings (default: tuned for short sessions).
    session_dir : path, optional
        Resume this simulated session with its own recorded settings (the other options are
        then ignored).
    dialect : str
        The dome's dialect (:func:`dome.dialects.dialect_names`): its firmware simulator on the
        pty, its codec in the driver. A dialect without a shutter cable gets a tethered camera
        (the host fires it), like the real dome.
    dialect_options : dict, optional
        Timings of that dialect's firmware model (e.g. rtipy's ``read_timeout_s``: shorter than
        the real sketch's 1 s, for quick tests); recorded, and used again on resume.
    on_session : callable, optional
        Called with the session folder as soon as it exists (the CLI prints it).
    """
    if session_dir is not None:
        folder = Path(session_dir)
        data = load_session(folder)
        leds, size, faults, seed, rates, config = _recorded_simulation(data, folder / SESSION_FILE)
        dialect = data["settings"]["simulate"].get("dialect", "rtidome")
        dialect_options = data["settings"]["simulate"].get("dialect_options") or None
        if dialect_options is not None and not isinstance(dialect_options, dict):
            raise SessionError(f"{folder / SESSION_FILE}: settings.simulate.dialect_options must "
                               f"be an object")
        dark = data["dark"]
        recorded = data["settings"].get("capture")
        settings = CaptureSettings.from_json(recorded) if recorded else None
        run_seed = seed + 1000 * int(data.get("runs", 0))
        session_progress(folder).check_unchanged()
    else:
        size = check_simulation(leds=leds, size=tuple(size), faults=list(faults), seed=seed,
                                rates=rates, dialect=dialect)
        if captures_dir is None:
            raise ValueError("captures_dir is required for a new session")
        config = config or SimulationConfig()
        folder = new_session(captures_dir, leds=list(range(1, leds + 1)), dark=dark,
                             session_id=session_id, object_name="simulated scene",
                             settings={"simulate": {"leds": leds, "size": list(size),
                                                    "faults": list(faults), "seed": seed,
                                                    "rates": dict(rates or {}),
                                                    "dialect": dialect,
                                                    "dialect_options": dict(dialect_options or {}),
                                                    "config": dataclasses.asdict(config)},
                                       "capture": None, "hot_folder": "hot"})
        run_seed = seed
    if on_session is not None:
        on_session(folder)
    hot_dir = folder / "hot"
    hot_dir.mkdir(exist_ok=True)
    positions = simulated_leds(leds)
    # the scene is the session's (its seed); only the sensor noise and the faults change per run
    camera = SimulatedCamera(hot_dir, leds=positions, size=size, seed=run_seed,
                             scene=simulated_scene(*size, seed=seed),
                             faults=[f for f in faults if f in CAMERA_FAULTS], rates=rates,
                             delay_s=config.camera_delay_s, late_s=config.late_s)
    tethered = "SHUTTER" not in get_codec(dialect).verbs  # the host fires the camera itself
    try:
        simulator = Simulator(leds=leds, faults=[f for f in faults if f in DOME_FAULTS], seed=seed,
                              rates=rates, on_shutter=None if tethered else camera.trigger,
                              boot_s=config.boot_s, slow_s=config.slow_s,
                              unplug_s=config.unplug_s, dialect=dialect,
                              dialect_options=dialect_options)
    except (TypeError, ValueError) as exc:
        if session_dir is None:
            raise
        raise SessionError(f"{folder / SESSION_FILE}: settings.simulate: {exc}") from None
    trigger = None
    if tethered:
        def trigger(pulse_ms: int) -> None:
            camera.trigger(simulator.emitting(), pulse_ms)
    if not (folder / "simulator.json").exists():  # a resumed run has the same dome and scene
        camera.write_ground_truth(folder, dead_leds=list(simulator.dead_leds))
    render_s = camera.measure_render_s()
    record = session_dir is None or settings is None
    if settings is None:  # a new session: timings that fit this camera on this machine
        settings = config.capture_settings(render_s, expected_size=tuple(size))
    elif session_dir is not None:  # recorded: never shorter than this machine's camera needs
        need = config.capture_settings(render_s)
        settings = dataclasses.replace(settings,
                                       frame_timeout_s=max(settings.frame_timeout_s,
                                                           need.frame_timeout_s),
                                       drain_s=max(settings.drain_s, need.drain_s))
    if record:
        recorded = {**load_session(folder)["settings"], "capture": settings.to_json(),
                    "render_s": round(render_s, 3)}
        update_session(folder, settings=recorded)
    with camera, simulator as path:
        with Dome.open(path, codec=dialect, timeout=config.reply_timeout_s,
                       ready_timeout=5.0) as dome:
            sequencer = CaptureSequencer(dome, HotFolder(hot_dir, settle_s=config.settle_s),
                                         folder, settings=settings, trigger=trigger)
            result = sequencer.run(progress=progress)
    result.counts.update({f"fault:{k}": v for k, v in simulator.counts().items()})
    for entry in camera.fault_log:
        key = f"fault:{entry['fault']}"
        result.counts[key] = result.counts.get(key, 0) + 1
    return result


def _recorded_simulation(data: dict, path: Path):
    """The simulation a session recorded: ``(leds, size, faults, seed, rates, config)``.

    Raises
    ------
    SessionError
        Naming ``path`` and the field, for anything missing, of the wrong type or out of range.
    """
    sim = data["settings"].get("simulate")
    if not isinstance(sim, dict):
        raise SessionError(f"{path.parent} was not captured with --simulate: resume it on a dome")
    for key in ("leds", "size", "faults", "seed"):
        if key not in sim:
            raise SessionError(f"{path}: 'settings.simulate.{key}' is missing")
    size, faults = sim["size"], sim["faults"]
    try:
        if not isinstance(size, list):
            raise ValueError(f"size must be [width, height], got {size!r}")
        if not isinstance(faults, list):
            raise ValueError(f"faults must be a list, got {faults!r}")
        rates = sim.get("rates") or {}
        if not isinstance(rates, dict):
            raise ValueError(f"rates must be an object, got {rates!r}")
        size = check_simulation(leds=sim["leds"], size=tuple(size), faults=faults,
                                seed=sim["seed"], rates=rates,
                                dialect=sim.get("dialect", "rtidome"))
    except ValueError as exc:
        raise SessionError(f"{path}: settings.simulate: {exc}") from None
    if max(data["leds"]) > sim["leds"]:
        raise SessionError(f"{path}: 'leds' names LED {max(data['leds'])} but the simulated dome "
                           f"has {sim['leds']} (settings.simulate.leds)")
    try:
        config = SimulationConfig.from_json(sim.get("config") or {})
    except (ValueError, TypeError) as exc:
        raise SessionError(f"{path}: settings.simulate.config: {exc}") from None
    return sim["leds"], size, list(faults), sim["seed"], rates, config


def resume_session(session_dir, *, progress: Progress | None = None, port: str | None = None,
                   hot_folder=None, retry_dead: bool = False,
                   on_session: Callable[[Path], None] | None = None) -> CaptureResult:
    """Shoot only what ``session_dir`` still misses, with the session's own settings.

    A simulated session restarts the simulated dome and camera; a real one reopens its port
    (or ``port``) and watches its hot folder (or ``hot_folder``). ``on_session`` is called with
    the folder once it has been checked, before anything is shot.

    Raises
    ------
    SessionError
        The folder is no session, its session.json or journal is damaged, or a captured frame
        no longer matches its journaled sha256; nothing is changed.
    """
    data = load_session(session_dir)
    if data["settings"].get("simulate"):
        return simulate_capture(session_dir=session_dir, progress=progress, on_session=on_session)
    return capture(session_dir, port=port, hot_folder=hot_folder, progress=progress,
                   retry_dead=retry_dead, on_session=on_session)
