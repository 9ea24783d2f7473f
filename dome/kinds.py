"""The names a command line shows before anything heavy is imported: fault kinds and limits
(and the simulated camera's frame-size rule, which option checks apply before a server starts).

:mod:`dome.simulator` and :mod:`dome.camera` take their fault kinds from here, so that
``rtiflow capture --help`` can list them without importing numpy or pyserial.

Examples
--------
>>> ALL_FAULTS[:2], "late-file" in CAMERA_FAULTS
(('drop-reply', 'garbage'), True)
"""

__all__ = ["ALL_FAULTS", "CAMERA_FAULTS", "DOME_FAULTS", "MAX_SEED", "MAX_SIMULATED_PIXELS",
           "MAX_SIMULATED_SIDE", "check_simulated_size"]

#: Fault kinds the dome simulator injects.
DOME_FAULTS = ("drop-reply", "garbage", "slow-reply", "reset", "unplug", "dead-led")
#: Fault kinds the simulated camera injects.
CAMERA_FAULTS = ("missed-shot", "duplicate", "late-file", "truncated")
#: Every fault kind ``--faults`` accepts.
ALL_FAULTS = DOME_FAULTS + CAMERA_FAULTS
#: The highest seed of a simulated session (the camera seeds numpy's generator with it).
MAX_SEED = 2**31 - 1
#: The largest simulated frame, in pixels (2048 x 2048). The simulated camera (:mod:`dome.camera`)
#: renders its scene in floating point, some 350 bytes of memory a pixel: a 4-megapixel frame
#: needs about 1.5 GB, a bigger one is a memory bomb rather than a test.
MAX_SIMULATED_PIXELS = 2048 * 2048
#: The longest side of a simulated frame.
MAX_SIMULATED_SIDE = 8192


def check_simulated_size(size) -> tuple[int, int]:
    """Return ``(width, height)`` if the simulated camera can shoot frames that size.

    Both even, at least 32 (LibRaw reads nothing smaller than 22 pixels), at most
    :data:`MAX_SIMULATED_SIDE` a side and :data:`MAX_SIMULATED_PIXELS` in all.

    Raises
    ------
    ValueError
        Saying which rule the size breaks.

    Examples
    --------
    >>> check_simulated_size((160, 120))
    (160, 120)
    >>> check_simulated_size((100000, 100000))
    Traceback (most recent call last):
    ...
    ValueError: size must be at most 8192 a side and 4194304 pixels (2048x2048) in all, got 100000x100000
    """
    try:
        width, height = size
    except (TypeError, ValueError):
        raise ValueError(f"size must be (width, height), got {size!r}") from None
    if not all(isinstance(v, int) and not isinstance(v, bool) for v in (width, height)):
        raise ValueError(f"size must be two integers, got {size!r}")
    if width < 32 or height < 32 or width % 2 or height % 2:
        raise ValueError(f"size must be even and at least 32x32, got {width}x{height}")
    if max(width, height) > MAX_SIMULATED_SIDE or width * height > MAX_SIMULATED_PIXELS:
        raise ValueError(f"size must be at most {MAX_SIMULATED_SIDE} a side and "
                         f"{MAX_SIMULATED_PIXELS} pixels (2048x2048) in all, got {width}x{height}")
    return width, height
