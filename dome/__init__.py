"""Light-dome acquisition: serial protocol, driver, firmware simulator, capture, RAW development.

The pieces, from the wire up:

* :mod:`dome.protocol` — the rtidome line protocol as a pure, pluggable codec.
* :mod:`dome.transport` — byte links (pyserial: device path, URL, open serial object).
* :mod:`dome.driver` — :class:`Dome`, LED and shutter commands with validation and retries.
* :mod:`dome.firmware`, :mod:`dome.simulator` — the firmware model on a real pty, with faults.
* :mod:`dome.camera` — the simulated camera writing DNGs of :mod:`dome.scene` into a hot folder.
* :mod:`dome.hotfolder`, :mod:`dome.frames` — new-file detection and frame verification.
* :mod:`dome.session`, :mod:`dome.sequencer`, :mod:`dome.capture` — sessions, journal, resume;
  the sequencer's camera side in :mod:`dome.intake`, its link side in :mod:`dome.recovery`.
* :mod:`dome.develop` — linear, stack-consistent RAW development (:mod:`dome.recipe`: one frame;
  :mod:`dome.flatfield`: flat-field gains; :mod:`dome.developed`: the ``developed/`` folder,
  swapped in whole with the files of other steps kept).

The names below are imported on first use, so ``import dome.errors`` stays light.

Examples
--------
>>> import dome
>>> dome.Dome.__name__, issubclass(dome.DomeTimeoutError, dome.DomeError)
('Dome', True)
"""

import importlib

from dome.errors import DomeError

_HOMES = {
    "dome.camera": ("SimulatedCamera", "simulated_leds", "simulated_scene"),
    "dome.capture": ("ALL_FAULTS", "SimulationConfig", "capture", "resume_session",
                     "simulate_capture", "start_session"),
    "dome.develop": ("DevelopResult", "develop_frame", "develop_frames", "develop_session",
                     "stack_white_balance"),
    "dome.driver": ("Dome",),
    "dome.errors": ("CaptureError", "DevelopError", "DomeCommandError", "DomeConnectionError",
                    "DomeDisconnectedError", "DomeHandshakeError", "DomePortError",
                    "DomeProtocolError", "DomeResetError", "DomeTimeoutError", "SessionError"),
    "dome.frames": ("FrameError", "FrameInfo", "inspect_frame"),
    "dome.hotfolder": ("HotFolder",),
    "dome.protocol": ("Codec", "DomeInfo", "DomeStatus", "RtiDomeCodec", "get_codec",
                      "register_codec"),
    "dome.sequencer": ("CaptureSequencer",),
    "dome.settings": ("CaptureResult", "CaptureSettings"),
    "dome.session": ("Journal", "load_session", "new_session", "read_journal", "session_progress",
                     "update_session"),
    "dome.simulator": ("Simulator",),
    "dome.transport": ("SerialTransport", "Transport"),
}
_WHERE = {name: module for module, names in _HOMES.items() for name in names}

__all__ = sorted(["DomeError", *_WHERE])


def __getattr__(name: str):
    if name in _WHERE:
        value = getattr(importlib.import_module(_WHERE[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'dome' has no attribute {name!r}")


def __dir__():
    return __all__
