"""``rtiflow capture``: shoot one frame per LED of a dome profile, journaled and resumable.

On a dome::

    rtiflow capture --port /dev/ttyACM0 --profile dome.json --hot-folder ~/tether --out captures
    rtiflow capture --resume captures/20260101-101500          # after a crash or a pulled cable

On the simulated dome and camera (a pty firmware simulator, DNGs of a synthetic scene)::

    rtiflow capture --simulate --leds 16 --faults drop-reply,unplug,missed-shot --out captures
    rtiflow capture --simulate --resume captures/20260101-101500

The session folder is printed on stdout as soon as it exists; the progress bar and the summary
go to stderr. Exit code 0 when every LED has a frame (dead LEDs are named), 1 when some are
still missing (resume), 2 with one line on a bad option, a bad profile, an unreachable port or a
device that does not answer the handshake.

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser(prog="rtiflow")
>>> _ = register(parser.add_subparsers(dest="command"))
>>> args = parser.parse_args(["capture", "--simulate", "--size", "160x120", "--faults",
...                           "garbage,late-file", "--out", "caps"])
>>> parse_size(args.size), parse_faults(args.faults)
((160, 120), ['garbage', 'late-file'])
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from calib.profile import read_profile
from dome.capture import ALL_FAULTS, capture, resume_session, simulate_capture, start_session
from dome.driver import Dome
from dome.sequencer import CaptureSettings
from dome.session import load_session
from flows.commands import HelpFormatter
from flows.errors import FlowsError, OptionError
from flows.progress import progress_bar


class ProfileError(FlowsError):
    """A dome profile that does not fit the dome it is used with."""


def parse_size(text: str, *, option: str = "--size") -> tuple[int, int]:
    """Return ``(width, height)`` from ``WxH``; :class:`OptionError` naming ``option`` otherwise.

    Examples
    --------
    >>> parse_size("160x120")
    (160, 120)
    """
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise OptionError(option, f"must be WIDTHxHEIGHT (e.g. 160x120), got {text!r}") from None
    if width < 32 or height < 32 or width % 2 or height % 2:
        raise OptionError(option, f"must be even and at least 32x32, got {text!r}")
    return width, height


def parse_faults(text: str | None, *, option: str = "--faults") -> list[str]:
    """Return the fault kinds of a comma-separated list (``all`` for every kind).

    Examples
    --------
    >>> parse_faults("unplug, garbage"), parse_faults("")
    (['unplug', 'garbage'], [])
    """
    if not text:
        return []
    if text == "all":
        return list(ALL_FAULTS)
    faults = [f.strip() for f in text.split(",") if f.strip()]
    unknown = [f for f in faults if f not in ALL_FAULTS]
    if unknown:
        raise OptionError(option, f"unknown kind {', '.join(unknown)}; choose from {', '.join(ALL_FAULTS)} or 'all'")
    return faults


def read_profile_leds(path: Path) -> tuple[list[int], dict]:
    """Return the LED indices of a dome profile (docs/dome-profile.md) and a reference to it.

    Raises
    ------
    CalibrationError
        The profile cannot be read (one line, exit code 2).
    """
    profile = read_profile(path)
    leds = [int(i) for i in profile.leds]
    return leds, {"path": str(Path(path).resolve()), "version": profile.version,
                  "source": profile.source}


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``capture`` parser."""
    parser = subparsers.add_parser(
        "capture", help="capture a session: one verified frame per LED (or --simulate)",
        description="Drive the dome LED by LED, fire the camera, wait for each new file in the "
        "hot folder, verify it and keep it as raw/led-NNN.*, with a journal that makes any "
        "interruption resumable.", formatter_class=HelpFormatter)
    parser.add_argument("--port", metavar="DEVICE_OR_URL", help="dome serial port or pyserial URL")
    parser.add_argument("--profile", type=Path, metavar="PROFILE.json", help="dome profile (LEDs)")
    parser.add_argument("--hot-folder", type=Path, metavar="DIR", help="where the camera's files land")
    parser.add_argument("--out", type=Path, metavar="CAPTURES", help="folder for the new session")
    parser.add_argument("--dark", action="store_true", help="also shoot a dark frame (all LEDs off)")
    parser.add_argument("--resume", type=Path, metavar="SESSION_DIR", help="shoot what this session misses")
    parser.add_argument("--simulate", action="store_true", help="use the simulated dome and camera")
    parser.add_argument("--leds", type=int, default=16, help="simulated dome: LED count")
    parser.add_argument("--size", default="160x120", metavar="WxH", help="simulated camera: frame size")
    parser.add_argument("--faults", metavar="KIND,...",
                        help=f"simulated faults: {', '.join(ALL_FAULTS)} or 'all'")
    parser.add_argument("--seed", type=int, default=0, help="simulated faults and noise")
    parser.add_argument("--level", type=int, default=255, help="LED level 1..255")
    parser.add_argument("--pulse-ms", type=int, default=100, help="shutter pulse length")
    parser.add_argument("--frame-timeout", type=float, default=5.0, metavar="S",
                        help="wait for the camera's file before shooting again")
    parser.add_argument("--object", default="", help="object name recorded in session.json")
    parser.add_argument("--operator", default="", help="operator recorded in session.json")
    parser.add_argument("--session-id", help="session folder name (default: date-time)")
    parser.add_argument("--retry-dead", action="store_true", help="on --resume, shoot dead LEDs again")
    parser.set_defaults(func=run)
    return parser


def _announce(folder: Path) -> None:
    print(folder, flush=True)


def run(args: argparse.Namespace) -> int:
    """Run ``rtiflow capture``."""
    if args.simulate:
        result = _run_simulated(args)
    elif args.resume:
        data = load_session(args.resume)
        if data.get("settings", {}).get("simulate"):
            raise OptionError("--resume", f"{args.resume} is a simulated session: add --simulate")
        _announce(args.resume)
        with progress_bar(f"capture {args.resume.name}") as report:
            result = capture(args.resume, port=args.port,
                             hot_folder=args.hot_folder, progress=report, retry_dead=args.retry_dead)
    else:
        result = _run_dome(args)
    print(result.summary(), file=sys.stderr)
    return 0 if result.state == "complete" else 1


def _run_simulated(args) -> object:
    if args.resume:
        load_session(args.resume)
        _announce(args.resume)
        with progress_bar(f"capture {args.resume.name}") as report:
            return resume_session(args.resume, progress=report)
    if args.out is None:
        raise OptionError("--out", "CAPTURES is required for a new session")
    if not 1 <= args.leds <= 9999:
        raise OptionError("--leds", f"must be in 1..9999, got {args.leds}")
    size, faults = parse_size(args.size), parse_faults(args.faults)
    with progress_bar("capture (simulated)") as report:
        return simulate_capture(args.out, leds=args.leds, size=size, faults=faults,
                                seed=args.seed, dark=args.dark, session_id=args.session_id,
                                progress=report, on_session=_announce)


def _capture_settings(args) -> CaptureSettings:
    """The sequencer's settings from the options, each checked on its own to name its flag."""
    values = {"level": ("--level", args.level), "pulse_ms": ("--pulse-ms", args.pulse_ms),
              "frame_timeout_s": ("--frame-timeout", args.frame_timeout)}
    for field, (flag, value) in values.items():
        try:
            CaptureSettings(**{field: value})
        except ValueError as exc:
            raise OptionError(flag, str(exc)) from None
    return CaptureSettings(**{field: value for field, (_, value) in values.items()})


def _run_dome(args) -> object:
    missing = [flag for flag, value in (("--port", args.port), ("--profile", args.profile),
                                        ("--hot-folder", args.hot_folder), ("--out", args.out))
               if not value]
    if missing:
        raise OptionError(missing[0], f"missing: a capture needs {', '.join(missing)} (or --simulate, or --resume)")
    leds, profile = read_profile_leds(args.profile)
    if not args.hot_folder.is_dir():
        raise OptionError("--hot-folder", f"{args.hot_folder} does not exist")
    settings = _capture_settings(args)
    with Dome.open(args.port) as dome:  # port and handshake checked before any folder is made
        if max(leds) > dome.n_leds:
            raise ProfileError(f"dome profile {args.profile} uses LED {max(leds)} but the dome on "
                               f"{args.port} has {dome.n_leds} LEDs")
    folder = start_session(args.out, leds=leds, port=args.port, hot_folder=args.hot_folder,
                           dark=args.dark, settings=settings, profile=profile,
                           object_name=args.object, operator=args.operator,
                           session_id=args.session_id)
    _announce(folder)
    with progress_bar(f"capture {folder.name}") as report:
        return capture(folder, progress=report)

