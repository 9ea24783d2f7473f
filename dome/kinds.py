"""The names a command line shows before anything heavy is imported: fault kinds and limits.

:mod:`dome.simulator` and :mod:`dome.camera` take their fault kinds from here, so that
``rtiflow capture --help`` can list them without importing numpy or pyserial.

Examples
--------
>>> ALL_FAULTS[:2], "late-file" in CAMERA_FAULTS
(('drop-reply', 'garbage'), True)
"""

__all__ = ["ALL_FAULTS", "CAMERA_FAULTS", "DOME_FAULTS", "MAX_SEED"]

#: Fault kinds the dome simulator injects.
DOME_FAULTS = ("drop-reply", "garbage", "slow-reply", "reset", "unplug", "dead-led")
#: Fault kinds the simulated camera injects.
CAMERA_FAULTS = ("missed-shot", "duplicate", "late-file", "truncated")
#: Every fault kind ``--faults`` accepts.
ALL_FAULTS = DOME_FAULTS + CAMERA_FAULTS
#: The highest seed of a simulated session (the camera seeds numpy's generator with it).
MAX_SEED = 2**31 - 1
