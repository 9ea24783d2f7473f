"""The dialects of the open dome controllers labs already have: codecs and firmware models.

Each module holds one dialect, both sides of the line: the host's :class:`~dome.protocol.Codec`
(registered by name, so ``Dome.open(port, codec="rti-v1")`` works) and a firmware model with the
interface of :class:`dome.firmware.Firmware` that :class:`dome.simulator.Simulator` serves on a
pty — the dialect exactly, weaknesses included. The facts and their sources are in
``docs/dome-protocol.md`` (section 9).

=========  ===========================================================================
rtipy      RTIPy's Arduino sketch (LoLShield): ``T,x,y,s`` lights one LED for s seconds;
           9600 baud, no terminator, an echo after 1 s of silence, no OFF, no status
rti-v1     the "RTI v1.0" Arduino sketch: ``<3,n>`` one LED, ``<6>`` shutter, ``<0>`` off;
           9600 baud, ``<...>`` text replies, boots with every LED on
usbio24    rtiacquire's USB I/O 24R1 relay board: ``?`` identity, ``A<byte>B<byte>C<byte>``;
           38400 baud, no reply to any write, no shutter (the host fires the camera)
=========  ===========================================================================

Examples
--------
>>> from dome.protocol import get_codec
>>> sorted(DIALECTS), get_codec("rti-v1").baudrate
(['rti-v1', 'rtipy', 'usbio24'], 9600)
"""

from __future__ import annotations

import importlib

__all__ = ["DIALECTS", "dialect_names", "make_firmware", "toint"]

#: Dialect name → module holding its codec and firmware model.
DIALECTS = {"rtipy": "dome.dialects.rtipy", "rti-v1": "dome.dialects.rtiv1",
            "usbio24": "dome.dialects.usbio24"}


def dialect_names() -> tuple[str, ...]:
    """Return every dialect name ``--dialect`` takes, rtiflow's own first.

    Examples
    --------
    >>> dialect_names()
    ('rtidome', 'rtipy', 'rti-v1', 'usbio24')
    """
    return ("rtidome", *DIALECTS)


def load(name: str):
    """Import the module of dialect ``name`` (which registers its codec) and return it."""
    if name not in DIALECTS:
        raise ValueError(f"dialect must be one of {', '.join(dialect_names())}, got {name!r}")
    return importlib.import_module(DIALECTS[name])


def make_firmware(name: str, **options):
    """Return the firmware model of dialect ``name`` (``n_leds``, ``dead_leds``, ``boot_s``...)."""
    return load(name).FIRMWARE(**options)


def toint(text: str) -> int:
    """Return the integer a C ``atoi`` (or Arduino ``String.toInt``) reads from ``text``.

    Leading blanks, an optional sign, then digits; anything else ends the number (none: 0).

    Examples
    --------
    >>> toint(" 12abc"), toint("1T"), toint(""), toint("-3")
    (12, 1, 0, -3)
    """
    text = text.lstrip(" \t")
    sign, digits = 1, ""
    if text[:1] in ("+", "-"):
        sign, text = (-1 if text[0] == "-" else 1), text[1:]
    for ch in text:
        if not ch.isdigit():
            break
        digits += ch
    return sign * int(digits) if digits else 0
