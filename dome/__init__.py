"""Light-dome acquisition: serial protocol, driver, firmware simulator, capture, RAW development.

The pieces, from the wire up:

* :mod:`dome.protocol` — the rtidome line protocol as a pure, pluggable codec.
* :mod:`dome.transport` — byte links (pyserial: device path, URL, open serial object).
* :mod:`dome.driver` — :class:`Dome`, LED and shutter commands with validation and retries.
* :mod:`dome.firmware`, :mod:`dome.simulator` — the firmware model on a real pty, with faults.
* :mod:`dome.camera` — the simulated camera writing DNGs of :mod:`dome.scene` into a hot folder.
* :mod:`dome.hotfolder`, :mod:`dome.frames` — new-file detection and frame verification.
* :mod:`dome.session`, :mod:`dome.sequencer`, :mod:`dome.capture` — sessions, journal, resume.
* :mod:`dome.develop` — linear, stack-consistent RAW development.
"""

from dome.camera import SimulatedCamera, simulated_leds, simulated_scene
from dome.capture import (ALL_FAULTS, SimulationConfig, capture, resume_session, simulate_capture,
                          start_session)
from dome.develop import DevelopResult, develop_frame, develop_session
from dome.driver import Dome
from dome.errors import (CaptureError, DevelopError, DomeCommandError, DomeConnectionError,
                         DomeDisconnectedError, DomeError, DomeHandshakeError, DomePortError,
                         DomeProtocolError, DomeResetError, DomeTimeoutError, SessionError)
from dome.frames import FrameError, FrameInfo, inspect_frame
from dome.hotfolder import HotFolder
from dome.protocol import Codec, DomeInfo, DomeStatus, RtiDomeCodec, get_codec, register_codec
from dome.sequencer import CaptureResult, CaptureSequencer, CaptureSettings
from dome.session import (Journal, load_session, new_session, read_journal, session_progress,
                          update_session)
from dome.simulator import Simulator
from dome.transport import SerialTransport, Transport

__all__ = [
    "ALL_FAULTS", "CaptureError", "CaptureResult", "CaptureSequencer", "CaptureSettings", "Codec",
    "DevelopError", "DevelopResult", "Dome", "DomeCommandError", "DomeConnectionError",
    "DomeDisconnectedError", "DomeError", "DomeHandshakeError", "DomeInfo", "DomePortError",
    "DomeProtocolError", "DomeResetError", "DomeStatus", "DomeTimeoutError", "FrameError",
    "FrameInfo", "HotFolder", "Journal", "RtiDomeCodec", "SerialTransport", "SessionError",
    "SimulatedCamera", "SimulationConfig", "Simulator", "Transport", "capture", "develop_frame",
    "develop_session", "get_codec", "inspect_frame", "load_session", "new_session", "read_journal",
    "register_codec", "resume_session", "session_progress", "simulate_capture",
    "simulated_leds", "simulated_scene", "start_session", "update_session",
]
