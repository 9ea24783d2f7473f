"""``rtiflow dome``: talk to a dome by hand, or run the simulated one.

::

    rtiflow dome ping --port /dev/ttyACM0        # handshake: model, firmware, LED count
    rtiflow dome on 17 --port /dev/ttyACM0 --level 128 --hold 30   # focus light, then all off
    rtiflow dome off --port /dev/ttyACM0         # every LED off
    rtiflow dome simulate --leds 48              # prints the device path, runs until Ctrl-C
    rtiflow dome ping --port /dev/ttyACM0 --dialect rti-v1    # another dialect's handshake
    rtiflow dome simulate --dialect usbio24 --leds 24         # that board's firmware simulator

``simulate --hot-folder DIR`` also runs the simulated camera on the dome's shutter cable, and
``--profile-out FILE`` writes the simulated dome's profile, so that ``rtiflow capture --port``
can be tried end to end without hardware.

Every number is checked before a port is opened or a simulator started: the LED 1..9999,
``--level`` 1..255, ``--hold`` and ``--duration`` finite and at most a day, ``--seed``
0..2**31-1, ``--size`` as ``rtiflow capture`` takes it; ``--port`` must be a device or a pyserial
URL, not a regular file (:func:`dome.transport.check_port`).

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser(prog="rtiflow")
>>> _ = register(parser.add_subparsers(dest="command"))
>>> args = parser.parse_args(["dome", "on", "5", "--port", "loop://", "--level", "40"])
>>> args.action, args.led, args.level
('on', 5, 40)
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
import time
from pathlib import Path

from flows.commands import HelpFormatter, defaults
from flows.errors import FlowsError, OptionError

# Nothing heavy at the top (numpy, pyserial, dome, calib): ``rtiflow --help`` stays fast.

#: Longest ``--hold`` and ``--duration``, in seconds (a day).
MAX_SECONDS = 86400.0
PORT_HELP = "the dome's serial port or a pyserial URL (loop://, socket://host:port)"
DIALECT_HELP = "the dome's protocol (docs/dome-protocol.md)"


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``dome`` parser and its actions."""
    from dome.dialects import dialect_names
    from dome.kinds import ALL_FAULTS

    parser = subparsers.add_parser("dome", help="ping, switch or simulate a dome",
                                   description="Talk to a dome by hand, or run the simulated one.")
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    fmt = HelpFormatter
    dialects = dialect_names()

    def port_and_dialect(action):
        action.add_argument("--port", required=True, metavar="DEVICE_OR_URL", help=PORT_HELP)
        action.add_argument("--dialect", choices=dialects, default="rtidome", help=DIALECT_HELP)

    ping = actions.add_parser("ping", help="handshake and report the dome", formatter_class=fmt,
                              description="Open the port, run the dialect's handshake and print "
                              "what the dome is: model, firmware, LEDs, capabilities.")
    port_and_dialect(ping)
    on = actions.add_parser("on", help="switch one LED on for a while", formatter_class=fmt)
    on.add_argument("led", type=int, metavar="N", help="the LED, 1-based")
    port_and_dialect(on)
    on.add_argument("--level", type=int, default=255,
                    help="brightness 1..255 (if the dome has levels)")
    on.add_argument("--hold", type=float, default=10.0, metavar="S",
                    help="keep it on this long (Ctrl-C ends early), then all off")
    off = actions.add_parser("off", help="switch every LED off", formatter_class=fmt)
    port_and_dialect(off)
    sim = actions.add_parser("simulate", help="serve a simulated dome on a pty",
                             formatter_class=fmt, description="Run a dome's firmware simulator on a pseudo-terminal; "
                             "print its device path and serve it until Ctrl-C.")
    sim.add_argument("--dialect", choices=dialects, default="rtidome",
                     help="the firmware to simulate (docs/dome-protocol.md)")
    sim.add_argument("--leds", type=int, default=defaults.LEDS,
                     help="LED count (at most 72 for rtipy, 64 for rti-v1, 24 for usbio24)")
    sim.add_argument("--faults", metavar="KIND,...",
                     help=f"faults: {', '.join(ALL_FAULTS)} or 'all' (default: none)")
    sim.add_argument("--seed", type=int, default=0,
                     help="seed of the faults and the camera's noise (default 0)")
    sim.add_argument("--hot-folder", type=Path, metavar="DIR",
                     help="also run the simulated camera, writing DNGs here")
    sim.add_argument("--size", default=defaults.SIZE, metavar="WxH", help="simulated camera: frame size")
    sim.add_argument("--profile-out", type=Path, metavar="FILE",
                     help="write the simulated dome's profile (LED indices and positions)")
    sim.add_argument("--duration", type=float, metavar="S",
                     help="stop after S seconds (default: run until Ctrl-C)")
    parser.set_defaults(func=run)
    return parser


def _seconds(option: str, value: float | None, *, zero: bool) -> None:
    if value is None:
        return
    if not (math.isfinite(value) and (value >= 0 if zero else value > 0) and value <= MAX_SECONDS):
        low = "0 <= S" if zero else "0 < S"
        raise OptionError(option, f"must be {low} <= {MAX_SECONDS:g} seconds, got {value}")


def run(args: argparse.Namespace) -> int:
    """Run ``rtiflow dome``."""
    from dome.driver import Dome
    from dome.session import MAX_LEDS
    from flows.commands.capture import check_port

    if args.action == "simulate":
        return _simulate(args)
    check_port(args.port)
    if args.action == "on":  # checked before the port is opened
        if not 1 <= args.led <= MAX_LEDS:
            raise OptionError("N", f"LED must be in 1..{MAX_LEDS}, got {args.led}")
        if not 1 <= args.level <= 255:
            raise OptionError("--level", f"must be in 1..255, got {args.level}")
        _seconds("--hold", args.hold, zero=True)
    with Dome.open(args.port, codec=args.dialect) as dome:
        info = dome.info
        if args.action == "ping":
            start = time.monotonic()
            dome.hello()
            ms = (time.monotonic() - start) * 1000
            print(f"{info.model} firmware {info.firmware}, {info.n_leds} LEDs, dialect "
                  f"{args.dialect}, capabilities {','.join(sorted(info.capabilities)) or '-'}; "
                  f"handshake {ms:.1f} ms")
        elif args.action == "on":
            if not 1 <= args.led <= info.n_leds:
                raise FlowsError(f"LED must be in 1..{info.n_leds}, got {args.led}")
            if not 1 <= args.level <= 255:
                raise OptionError("--level", f"must be in 1..255, got {args.level}")
            dome.led_on(args.led, level=args.level)
            print(f"LED {args.led} on at level {args.level} for {args.hold:g} s", file=sys.stderr)
            deadline = time.monotonic() + max(0.0, args.hold)
            try:
                while time.monotonic() < deadline:  # feed the firmware watchdog meanwhile
                    time.sleep(min(0.5, max(0.0, deadline - time.monotonic())))
                    if dome.codec.self_timed_leds:  # it goes off by itself: on again
                        dome.led_on(args.led, level=args.level)
                    else:
                        dome.ping()
            except KeyboardInterrupt:
                pass
        else:
            dome.all_off()
            print("all LEDs off", file=sys.stderr)
    return 0


def _simulate(args) -> int:
    import numpy as np

    from calib.profile import DomeProfile, add_profile_version
    from dome.camera import SimulatedCamera, simulated_leds
    from dome.capture import DIALECT_LEDS
    from dome.kinds import DOME_FAULTS, MAX_SEED
    from dome.protocol import get_codec
    from dome.session import MAX_LEDS
    from dome.simulator import Simulator
    from flows.commands.capture import parse_faults, parse_size

    most = DIALECT_LEDS.get(args.dialect, MAX_LEDS)
    if not 1 <= args.leds <= most:
        raise OptionError("--leds", f"must be in 1..{most} for the {args.dialect} dialect, "
                                    f"got {args.leds}")
    if not 0 <= args.seed <= MAX_SEED:
        raise OptionError("--seed", f"must be in 0..{MAX_SEED}, got {args.seed}")
    _seconds("--duration", args.duration, zero=False)
    size = parse_size(args.size)
    faults = parse_faults(args.faults)
    for option, path in (("--hot-folder", args.hot_folder), ("--profile-out", args.profile_out)):
        if path is not None and (path.is_dir() if option == "--profile-out" else
                                 (path.exists() and not path.is_dir())):
            raise OptionError(option, f"{path} is {'a folder' if path.is_dir() else 'not a folder'}")
    positions = simulated_leds(args.leds)
    camera = None
    if args.hot_folder is not None:
        camera = SimulatedCamera(args.hot_folder, leds=positions, size=size,
                                 seed=args.seed, faults=[f for f in faults if f not in DOME_FAULTS])
    elif any(f not in DOME_FAULTS for f in faults):
        raise OptionError("--faults", "camera faults need --hot-folder (the simulated camera)")
    if camera is not None and "SHUTTER" not in get_codec(args.dialect).verbs:
        raise OptionError("--hot-folder", f"the {args.dialect} dome has no shutter cable: its "
                                          f"camera is fired by the host (rtiflow capture "
                                          f"--simulate --dialect {args.dialect})")
    simulator = Simulator(leds=args.leds, faults=[f for f in faults if f in DOME_FAULTS],
                          seed=args.seed, on_shutter=camera.trigger if camera else None,
                          dialect=args.dialect)
    stop = threading.Event()
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        if camera is not None:
            camera.start()
        with simulator as path:
            if args.profile_out is not None:
                xyz = np.asarray(list(positions.values()))
                design = DomeProfile(leds=list(positions), directions=xyz, positions_mm=xyz,
                                     dome_diameter_mm=500.0, source="simulated dome design")
                add_profile_version(args.profile_out, design, label=f"simulated-{args.leds}")
            print(path, flush=True)
            if simulator.dead_leds:
                print(f"dead LEDs: {', '.join(map(str, simulator.dead_leds))}", file=sys.stderr)
            try:
                stop.wait(args.duration)
            except KeyboardInterrupt:
                pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        if camera is not None:
            camera.stop()
    print(f"simulated dome stopped; faults injected: {simulator.counts() or 'none'}", file=sys.stderr)
    return 0
