"""``rtiflow capture``: shoot one frame per LED of a dome profile, journaled and resumable.

On a dome::

    rtiflow capture --port /dev/ttyACM0 --profile dome.json --hot-folder ~/tether --out captures
    rtiflow capture --resume captures/20260101-101500          # after a crash or a pulled cable

On the simulated dome and camera (a pty firmware simulator, DNGs of a synthetic scene)::

    rtiflow capture --simulate --leds 16 --faults drop-reply,unplug,missed-shot --out captures
    rtiflow capture --simulate --resume captures/20260101-101500

A dome of another dialect (``--dialect rtipy|rti-v1|usbio24``, docs/dome-protocol.md §9); one
without a shutter cable fires the camera with ``--trigger-command`` (run once per shot)::

    rtiflow capture --port /dev/ttyACM0 --dialect rti-v1 --profile dome.json --hot-folder ~/tether --out captures
    rtiflow capture --port /dev/ttyUSB0 --dialect usbio24 --trigger-command "gphoto2 --trigger-capture" ...
    rtiflow capture --simulate --dialect usbio24 --leds 16 --out captures   # the board's simulator

A controller-driven run (``--controller-run``, rti-v1 only): the dome runs the whole sequence
itself (``<5,ms>``) and fires the camera on its own timer; rtiflow says "go", matches every
file to its LED by the light on the spheres and the controller's timing, sets extra frames
aside and reshoots each missing LED alone (``<3,n>`` + ``<6>``)::

    rtiflow capture --port /dev/ttyACM0 --dialect rti-v1 --controller-run --profile dome.json --hot-folder ~/tether --out captures
    rtiflow capture --simulate --dialect rti-v1 --controller-run --leds 16 --faults missed-shot,double-shot,jitter,reorder --out captures

The session folder is printed on stdout as soon as it exists; the progress bar and the summary
go to stderr. Exit code 0 when every LED has a frame (dead LEDs are named), 1 when some are
still missing (resume), 2 with one line on a bad option, a bad profile, an unreachable port or a
device that does not answer the handshake.

Every option is checked before anything is opened or made: ``--session-id`` is one plain folder
name (:func:`dome.session.check_session_id`), ``--leds`` 1..9999, ``--size`` even, at least
32x32 and at most 2048x2048 pixels in all (:data:`dome.kinds.MAX_SIMULATED_PIXELS`: the
simulated camera renders in floating point), ``--seed`` 0..2**31-1, ``--level``, ``--pulse-ms``
and ``--frame-timeout`` finite and in range, ``--out`` a folder (or a path to make one),
``--hot-folder`` an existing folder, ``--port`` a device or a pyserial URL (not a regular
file), ``--object`` and ``--operator`` one line of text.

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
import contextlib
import shlex
import sys
from pathlib import Path

from flows.commands import HelpFormatter, defaults
from flows.errors import FlowsError, OptionError

# Nothing heavy at the top (numpy, pyserial, dome, calib): ``rtiflow --help`` stays fast. The
# two light name lists below are read when the parser is built; the rest where it is used.

#: Longest ``--object`` / ``--operator`` text.
MAX_LABEL = 200


class ProfileError(FlowsError):
    """A dome profile that does not fit the dome it is used with."""


def parse_size(text: str, *, option: str = "--size") -> tuple[int, int]:
    """Return ``(width, height)`` from ``WxH``; :class:`OptionError` naming ``option`` otherwise.

    Examples
    --------
    >>> parse_size("160x120")
    (160, 120)
    """
    from dome.kinds import check_simulated_size

    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise OptionError(option, f"must be WIDTHxHEIGHT (e.g. 160x120), got {text[:40]!r}") from None
    try:
        return check_simulated_size((width, height))
    except ValueError as exc:
        raise OptionError(option, str(exc).replace("size must", "must")) from None


def parse_faults(text: str | None, *, option: str = "--faults",
                 controller_run: bool = False) -> list[str]:
    """Return the fault kinds of a comma-separated list (``all`` for every kind).

    ``controller_run`` also allows the simulated faults of a controller-driven run
    (:data:`dome.dialects.rtiv1.RUN_FAULTS`).

    Examples
    --------
    >>> parse_faults("unplug, garbage"), parse_faults("")
    (['unplug', 'garbage'], [])
    >>> parse_faults("reorder,missed-shot", controller_run=True)
    ['reorder', 'missed-shot']
    """
    from dome.dialects.rtiv1 import RUN_FAULTS
    from dome.kinds import ALL_FAULTS

    kinds = ALL_FAULTS + (RUN_FAULTS if controller_run else ())
    if not text:
        return []
    if text == "all":
        return list(kinds)
    faults = [f.strip() for f in text.split(",") if f.strip()]
    unknown = [f for f in faults if f not in kinds]
    if unknown:
        extra = "" if controller_run else f" ({', '.join(RUN_FAULTS)} need --controller-run)"
        raise OptionError(option, f"unknown kind {', '.join(unknown)}; choose from "
                                  f"{', '.join(kinds)} or 'all'{extra}")
    return faults


def read_profile_leds(path: Path) -> tuple[list[int], dict]:
    """Return the LED indices of a dome profile (docs/dome-profile.md) and a reference to it.

    Raises
    ------
    CalibrationError
        The profile cannot be read (one line, exit code 2).
    """
    from calib.profile import read_profile
    from dome.session import MAX_LEDS

    profile = read_profile(path)
    leds = [int(i) for i in profile.leds]
    bad = [i for i in leds if not 1 <= i <= MAX_LEDS]
    if bad or len(set(leds)) != len(leds):
        problem = f"LED index {bad[0]} is not in 1..{MAX_LEDS}" if bad else "an LED index repeats"
        raise ProfileError(f"dome profile {path}: {problem}")
    return leds, {"path": str(Path(path).resolve()), "version": profile.version,
                  "source": profile.source}


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``capture`` parser."""
    from dome.dialects import dialect_names
    from dome.dialects.rtiv1 import RUN_FAULTS
    from dome.kinds import ALL_FAULTS

    parser = subparsers.add_parser(
        "capture", help="capture a session: one verified frame per LED (or --simulate)",
        description="Drive the dome LED by LED, fire the camera, wait for each new file in the "
        "hot folder, verify it and keep it as raw/led-NNN.*, with a journal that makes any "
        "interruption resumable.", formatter_class=HelpFormatter)
    parser.add_argument("--port", metavar="DEVICE_OR_URL", help="dome serial port or pyserial URL")
    parser.add_argument("--dialect", choices=dialect_names(), default="rtidome",
                        help="the dome's protocol (docs/dome-protocol.md)")
    parser.add_argument("--controller-run", action="store_true",
                        help="let the dome run the whole sequence itself and fire the camera on "
                             "its own timer (rti-v1: <5,ms>); frames are matched to LEDs by the "
                             "light on the spheres and the timing, missing LEDs reshot one by "
                             "one (docs/dome-protocol.md §10)")
    parser.add_argument("--run-exposure-ms", type=int, default=100, metavar="MS",
                        help="with --controller-run: the controller's wait after each shot "
                             "(the ms of <5,ms>, 0..32767)")
    parser.add_argument("--trigger-command", metavar="CMD",
                        help="program that fires the camera once per shot, for a dome without a "
                             "shutter cable (rtipy, usbio24), e.g. 'gphoto2 --trigger-capture'")
    parser.add_argument("--profile", type=Path, metavar="PROFILE.json", help="dome profile (LEDs)")
    parser.add_argument("--hot-folder", type=Path, metavar="DIR", help="where the camera's files land")
    parser.add_argument("--out", type=Path, metavar="CAPTURES", help="folder for the new session")
    parser.add_argument("--dark", action="store_true", help="also shoot a dark frame (all LEDs off)")
    parser.add_argument("--resume", type=Path, metavar="SESSION_DIR", help="shoot what this session misses")
    parser.add_argument("--simulate", action="store_true", help="use the simulated dome and camera")
    parser.add_argument("--leds", type=int, help=f"simulated dome: LED count (default: {defaults.LEDS}, or the dialect's most)")
    parser.add_argument("--size", default=defaults.SIZE, metavar="WxH", help="simulated camera: frame size")
    parser.add_argument("--faults", metavar="KIND,...",
                        help=f"simulated faults: {', '.join(ALL_FAULTS)} or 'all'; with "
                             f"--controller-run also {', '.join(RUN_FAULTS)}")
    parser.add_argument("--seed", type=int, default=0,
                        help="simulated faults and noise: the same seed, the same faults "
                             "(default 0)")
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


def _one_line(option: str, text: str) -> None:
    if len(text) > MAX_LABEL or any(ord(c) < 32 or ord(c) == 127 for c in text):
        raise OptionError(option, f"must be one line of at most {MAX_LABEL} characters, without "
                                  f"control characters")


def _check_folder_option(option: str, path: Path, *, must_exist: bool, what: str = "") -> None:
    """A folder option: an existing folder, or (``must_exist=False``) a path where one can be made."""
    if path.is_dir():
        return
    note = f" (not {what})" if what else ""
    if path.exists() or path.is_symlink():
        raise OptionError(option, f"{path} is not a folder{note}")
    if must_exist:
        raise OptionError(option, f"{path} does not exist{note}")
    for parent in path.parents:
        if parent.exists() or parent.is_symlink():
            if not parent.is_dir():
                raise OptionError(option, f"{path}: {parent} is not a folder")
            return


def check_port(port: str | None) -> None:
    """Refuse a ``--port`` that can never be a dome's (:func:`dome.transport.check_port`)."""
    from dome.errors import DomePortError
    from dome.transport import check_port as check_port_name

    if port is None:
        return
    try:
        check_port_name(port)
    except DomePortError as exc:
        raise OptionError("--port", str(exc)) from None


def check_options(args: argparse.Namespace) -> None:
    """Check every option of ``rtiflow capture`` before anything is opened or made.

    Raises
    ------
    OptionError
        Naming the first bad option and its rule.
    """
    from dome.kinds import MAX_SEED
    from dome.session import MAX_LEDS, check_session_id

    if args.session_id is not None:
        try:
            check_session_id(args.session_id)
        except ValueError as exc:
            raise OptionError("--session-id", str(exc).replace("session id must", "must")) from None
    if args.leds is not None and not 1 <= args.leds <= MAX_LEDS:
        raise OptionError("--leds", f"must be in 1..{MAX_LEDS}, got {args.leds}")
    parse_size(args.size)
    parse_faults(args.faults, controller_run=args.controller_run)
    _check_controller_run(args)
    if not 0 <= args.seed <= MAX_SEED:
        raise OptionError("--seed", f"must be in 0..{MAX_SEED}, got {args.seed}")
    if args.simulate and args.leds is not None:
        from dome.capture import DIALECT_LEDS

        if args.leds > DIALECT_LEDS.get(args.dialect, MAX_LEDS):
            raise OptionError("--leds", f"must be at most {DIALECT_LEDS[args.dialect]} for the "
                                        f"{args.dialect} dialect, got {args.leds}")
    trigger_argv(args)
    _capture_settings(args)
    _one_line("--object", args.object)
    _one_line("--operator", args.operator)
    if args.resume is not None:
        _check_folder_option("--resume", args.resume, must_exist=True,
                             what="a capture session folder")
    if args.out is not None:
        _check_folder_option("--out", args.out, must_exist=False)
    if args.hot_folder is not None:
        _check_folder_option("--hot-folder", args.hot_folder, must_exist=True)
    check_port(args.port)


def _check_controller_run(args: argparse.Namespace) -> None:
    """``--controller-run`` needs a dialect whose controller runs the sequence (rti-v1)."""
    if not args.controller_run:
        if args.run_exposure_ms != 100:
            raise OptionError("--run-exposure-ms", "only means something with --controller-run")
        return
    if args.dialect != "rti-v1":
        raise OptionError("--controller-run", f"needs --dialect rti-v1 (the only dialect whose "
                                              f"controller runs the sequence itself, <5,ms>), "
                                              f"got {args.dialect}")
    if args.resume is not None:
        raise OptionError("--controller-run", "cannot resume: --resume shoots the missing LEDs "
                                              "one by one; leave out --controller-run")
    if args.trigger_command is not None:
        raise OptionError("--trigger-command", "the controller fires the camera itself in a "
                                               "--controller-run")
    if not 0 <= args.run_exposure_ms <= 32767:
        raise OptionError("--run-exposure-ms", f"must be in 0..32767 (an Arduino int), got "
                                               f"{args.run_exposure_ms}")


def trigger_argv(args: argparse.Namespace) -> list[str] | None:
    """Return ``--trigger-command`` split into a program and its arguments (None if not given)."""
    if args.trigger_command is None:
        return None
    try:
        argv = shlex.split(args.trigger_command)
    except ValueError as exc:
        raise OptionError("--trigger-command", f"cannot be split into words: {exc}") from None
    if not argv:
        raise OptionError("--trigger-command", "must name a program")
    return argv


def run(args: argparse.Namespace) -> int:
    """Run ``rtiflow capture``."""
    from dome.session import load_session
    from flows.progress import progress_bar

    check_options(args)
    if args.controller_run:
        from dome.autorun import verdict

        result = _run_controller(args)
        print(result.summary(), file=sys.stderr)
        print(verdict(result), file=sys.stderr)
        return 0 if result.state == "complete" else 1
    if args.simulate:
        result = _run_simulated(args)
    elif args.resume:
        data = load_session(args.resume)
        if data["settings"].get("simulate"):
            raise OptionError("--resume", f"{args.resume} is a simulated session: add --simulate")
        from dome.capture import capture, command_trigger

        argv = trigger_argv(args)
        with progress_bar(f"capture {args.resume.name}") as report, _port_errors(args.port):
            result = capture(args.resume, port=args.port, hot_folder=args.hot_folder,
                             progress=report, retry_dead=args.retry_dead, on_session=_announce,
                             trigger=command_trigger(argv) if argv else None)
    else:
        result = _run_dome(args)
    print(result.summary(), file=sys.stderr)
    return 0 if result.state == "complete" else 1


@contextlib.contextmanager
def _port_errors(port: str | None):
    """Report a port that cannot be opened as a ``--port`` error (when the option was given)."""
    from dome.errors import DomePortError

    try:
        yield
    except DomePortError as exc:
        if port is None:
            raise
        raise OptionError("--port", str(exc)) from None


def _run_simulated(args) -> object:
    from dome.capture import resume_session, simulate_capture
    from dome.session import load_session
    from flows.progress import progress_bar

    if args.resume:
        data = load_session(args.resume)
        if not data["settings"].get("simulate"):
            raise OptionError("--resume", f"{args.resume} was not captured with --simulate: "
                                          f"resume it on a dome (without --simulate)")
        with progress_bar(f"capture {args.resume.name}") as report:
            return resume_session(args.resume, progress=report, on_session=_announce)
    if args.out is None:
        raise OptionError("--out", "CAPTURES is required for a new session")
    size, faults = parse_size(args.size), parse_faults(args.faults)
    with progress_bar("capture (simulated)") as report:
        return simulate_capture(args.out, leds=_default_leds(args) if args.leds is None else args.leds, size=size,
                                faults=faults, seed=args.seed, dark=args.dark,
                                session_id=args.session_id, progress=report,
                                dialect=args.dialect, on_session=_announce)


def _default_leds(args) -> int:
    """The simulated dome's LED count when ``--leds`` is not given: the default, within the dialect's most."""
    from dome.capture import DIALECT_LEDS

    return min(defaults.LEDS, DIALECT_LEDS.get(args.dialect, defaults.LEDS))


def _capture_settings(args):
    """The sequencer's settings from the options, each checked on its own to name its flag."""
    from dome.settings import CaptureSettings

    values = {"level": ("--level", args.level), "pulse_ms": ("--pulse-ms", args.pulse_ms),
              "frame_timeout_s": ("--frame-timeout", args.frame_timeout)}
    for field, (flag, value) in values.items():
        try:
            CaptureSettings(**{field: value})
        except ValueError as exc:
            raise OptionError(flag, str(exc)) from None
    return CaptureSettings(**{field: value for field, (_, value) in values.items()})


def _run_dome(args) -> object:
    from dome.capture import capture, start_session
    from dome.driver import Dome
    from flows.progress import progress_bar

    missing = [flag for flag, value in (("--port", args.port), ("--profile", args.profile),
                                        ("--hot-folder", args.hot_folder), ("--out", args.out))
               if not value]
    if missing:
        raise OptionError(missing[0], f"missing: a capture needs {', '.join(missing)} (or --simulate, or --resume)")
    leds, profile = read_profile_leds(args.profile)
    settings = _capture_settings(args)
    argv = trigger_argv(args)
    with _port_errors(args.port), Dome.open(args.port, codec=args.dialect) as dome:
        if max(leds) > dome.n_leds:  # checked before any folder is made
            raise ProfileError(f"dome profile {args.profile} uses LED {max(leds)} but the dome on "
                               f"{args.port} has {dome.n_leds} LEDs")
        if "shutter" not in dome.capabilities and not argv:
            raise OptionError("--trigger-command", f"the {args.dialect} dome on {args.port} has no "
                                                   f"shutter cable: give the command that fires "
                                                   f"the camera")
    folder = start_session(args.out, leds=leds, port=args.port, hot_folder=args.hot_folder,
                           dark=args.dark, settings=settings, profile=profile,
                           object_name=args.object, operator=args.operator,
                           session_id=args.session_id, dialect=args.dialect,
                           trigger_command=argv)
    _announce(folder)
    with progress_bar(f"capture {folder.name}") as report:
        return capture(folder, progress=report)


def _profile_directions(path: Path) -> dict[int, list[float]]:
    """Return LED index → position in mm (or direction) from a dome profile.

    The frames of a controller run are matched against these: positions when the profile has
    every LED's (each sphere then sees the LEDs from its own place), directions otherwise.
    """
    import numpy as np

    from calib.profile import read_profile

    profile = read_profile(path)
    vectors = profile.directions
    if profile.positions_mm is not None and np.all(np.isfinite(profile.positions_mm)):
        vectors = profile.positions_mm
    return {int(i): [float(v) for v in d] for i, d in zip(profile.leds, vectors)}


def _run_controller(args) -> object:
    """``--controller-run``: the dome's own run, on the simulator or on the dome."""
    from flows.progress import progress_bar

    if args.out is None:
        raise OptionError("--out", "CAPTURES is required for a new session")
    if args.simulate:
        from dome.autorun_sim import simulate_controller_run

        with progress_bar("controller run (simulated)") as report:
            return simulate_controller_run(
                args.out, leds=_default_leds(args) if args.leds is None else args.leds,
                size=parse_size(args.size), faults=parse_faults(args.faults, controller_run=True),
                seed=args.seed, exposure_ms=args.run_exposure_ms, session_id=args.session_id,
                progress=report, on_session=_announce)
    from dome.autorun import ControllerRun
    from dome.capture import start_session
    from dome.dialects.rtiv1 import N_LEDS, run_period_s
    from dome.driver import Dome
    from dome.hotfolder import HotFolder
    from dome.session import load_session, update_session

    missing = [flag for flag, value in (("--port", args.port), ("--profile", args.profile),
                                        ("--hot-folder", args.hot_folder)) if not value]
    if missing:
        raise OptionError(missing[0], f"missing: a controller run needs {', '.join(missing)} "
                                      f"(or --simulate)")
    leds, profile = read_profile_leds(args.profile)
    directions = _profile_directions(args.profile)
    settings = _capture_settings(args)
    with _port_errors(args.port), Dome.open(args.port, codec=args.dialect) as dome:
        if max(leds) > dome.n_leds:
            raise ProfileError(f"dome profile {args.profile} uses LED {max(leds)} but the dome on "
                               f"{args.port} has {dome.n_leds} LEDs")
        folder = start_session(args.out, leds=leds, port=args.port, hot_folder=args.hot_folder,
                               settings=settings, profile=profile, object_name=args.object,
                               operator=args.operator, session_id=args.session_id,
                               dialect=args.dialect)
        update_session(folder, settings={**load_session(folder)["settings"],
                                         "controller_run": {"exposure_ms": args.run_exposure_ms}})
        _announce(folder)
        run = ControllerRun(dome, HotFolder(args.hot_folder, settle_s=0.3), folder,
                            directions=directions, exposure_ms=args.run_exposure_ms,
                            period_s=run_period_s(args.run_exposure_ms), settings=settings,
                            run_slots=N_LEDS)
        with progress_bar(f"controller run {folder.name}") as report:
            return run.run(progress=report)
