"""What a capture run is told (:class:`CaptureSettings`) and what it reports (:class:`CaptureResult`).

Examples
--------
>>> settings = CaptureSettings(frame_timeout_s=2.0)
>>> CaptureSettings.from_json(settings.to_json()) == settings
True
>>> CaptureSettings(level=0)
Traceback (most recent call last):
...
ValueError: level must be in 1..255, got 0
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

__all__ = ["CaptureResult", "CaptureSettings", "MAX_WAIT_S"]

#: The longest wait any capture setting may ask for, in seconds (an hour).
MAX_WAIT_S = 3600.0


@dataclasses.dataclass(frozen=True)
class CaptureSettings:
    """How the sequencer shoots.

    Attributes
    ----------
    level : int
        LED level 1..255.
    pulse_ms : int
        Shutter pulse length.
    frame_timeout_s : float
        Wait for the camera's file after each shot before shooting the same LED again
        (longer when the camera has shown a longer delay).
    drain_s : float
        The latest a camera file may come after its shot. After a reshoot, the sequencer waits
        until the camera has been silent this long (or 1.5 times its observed delay, if
        longer), or every shot has its file, before it lights the next LED.
    max_shots : int
        Shots per LED before it is given up (left missing for ``--resume``).
    min_signal : float
        A lit frame's mean level above black (fraction of range) must exceed this, and exceed
        the dark frame's level by this much.
    watchdog_ms : int
        Firmware watchdog period set at the start of the run.
    keepalive_s : float
        Ping the dome this often while waiting for the camera.
    reconnect_timeout_s : float
        How long to wait for a dome that went away.
    max_recoveries : int
        Link recoveries allowed per run before it stops.
    expected_size : (int, int) or None
        Required frame size ``(width, height)``; default: the first frame's.
    """

    level: int = 255
    pulse_ms: int = 100
    frame_timeout_s: float = 5.0
    drain_s: float = 3.0
    max_shots: int = 5
    min_signal: float = 0.02
    watchdog_ms: int = 3000
    keepalive_s: float = 1.0
    reconnect_timeout_s: float = 30.0
    max_recoveries: int = 50
    expected_size: tuple[int, int] | None = None

    def __post_init__(self):
        ints = {"level": (1, 255), "pulse_ms": (1, 10_000), "max_shots": (1, 100),
                "watchdog_ms": (100, 600_000), "max_recoveries": (0, 10_000)}
        for name, (low, high) in ints.items():
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool):
                raise ValueError(f"{name} must be an integer, got {value!r}")
            if not low <= value <= high:
                raise ValueError(f"{name} must be in {low}..{high}, got {value}")
        floats = {"frame_timeout_s": (0.0, MAX_WAIT_S, False), "drain_s": (0.0, MAX_WAIT_S, True),
                  "keepalive_s": (0.0, MAX_WAIT_S, False),
                  "reconnect_timeout_s": (0.0, MAX_WAIT_S, False), "min_signal": (0.0, 1.0, True)}
        for name, (low, high, low_ok) in floats.items():
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ValueError(f"{name} must be a number, got {value!r}")
            if not (math.isfinite(value) and (low <= value if low_ok else low < value)
                    and value <= high and not (name == "min_signal" and value == high)):
                rule = {"min_signal": "in [0, 1)", "drain_s": f"in [0, {MAX_WAIT_S:g}]"}.get(
                    name, f"> 0 and <= {MAX_WAIT_S:g}")
                raise ValueError(f"{name} must be {rule}, got {value}")
        size = self.expected_size
        if size is not None and not (len(size) == 2 and all(
                isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 1_000_000 for v in size)):
            raise ValueError(f"expected_size must be (width, height) of positive integers, got {size!r}")

    def to_json(self) -> dict:
        """Return the settings as a JSON-able dict."""
        data = dataclasses.asdict(self)
        data["expected_size"] = list(self.expected_size) if self.expected_size else None
        return data

    @classmethod
    def from_json(cls, data: dict) -> CaptureSettings:
        """Return settings from :meth:`to_json` output (unknown keys ignored).

        Raises
        ------
        ValueError
            A value of the wrong type or out of range, naming the field.
        """
        if not isinstance(data, dict):
            raise ValueError(f"capture settings must be an object, got {type(data).__name__}")
        names = {f.name for f in dataclasses.fields(cls)}
        kwargs = {k: v for k, v in data.items() if k in names}
        size = kwargs.get("expected_size")
        if size is not None:
            if not isinstance(size, (list, tuple)):
                raise ValueError(f"expected_size must be [width, height], got {size!r}")
            kwargs["expected_size"] = tuple(size) or None
        return cls(**kwargs)


@dataclasses.dataclass
class CaptureResult:
    """The outcome of one :meth:`CaptureSequencer.run`.

    Attributes
    ----------
    session_dir : Path
    state : {"complete", "incomplete"}
    captured : list of int
        LEDs shot in this run.
    frames : dict of int to str
        Every LED with a kept frame → its path relative to the session.
    dead : list of int
        LEDs that gave no light.
    missing : list of int
        LEDs still without a frame (resume to retry).
    dark_frame : str or None
    counts : dict of str to int
        shots, reshoots, duplicates, rejected, extras, recoveries, dark_strikes.
    """

    session_dir: Path
    state: str
    captured: list[int]
    frames: dict[int, str]
    dead: list[int]
    missing: list[int]
    dark_frame: str | None
    counts: dict[str, int]

    def summary(self) -> str:
        """Return a one-paragraph human summary."""
        text = (f"session {self.session_dir}: {self.state}; {len(self.frames)} frames "
                f"({len(self.captured)} this run)")
        if self.dark_frame:
            text += ", dark frame"
        if self.dead:
            text += f"; DEAD LEDs (no light, not kept): {', '.join(map(str, self.dead))}"
        if self.missing:
            text += f"; missing LEDs: {', '.join(map(str, self.missing))} (use --resume)"
        busy = {k: v for k, v in self.counts.items() if v}
        return text + (f"; {', '.join(f'{k}={v}' for k, v in busy.items())}" if busy else "")
