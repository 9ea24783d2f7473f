"""``rtiflow recalibrate``: new lights for a capture or a dome profile, then republish their users.

``rtiflow recalibrate SESSION`` estimates the session's lights again from its spheres (or from
``--sphere X,Y,R`` given by hand) and republishes it; the old lights go to
``calib-history/NNN/``, the old page stays as an older version of the site. It says how far the
lights moved (mean and largest angle, and the light that moved most:
:mod:`flows.lightchange`), so a routine refresh can be told from a knocked dome.

``rtiflow recalibrate CALIBRATION_SESSION --profile DOME.json --captures CAPTURES`` adds a new
version to the dome profile from a calibration capture and republishes every session of
CAPTURES whose lights came from that profile.

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser(prog="rtiflow")
>>> register(parser.add_subparsers(dest="command"))
>>> args = parser.parse_args(["recalibrate", "caps/s1", "--sphere", "120,80,40"])
>>> args.spheres
[(80.0, 120.0, 40.0)]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from flows.commands import HelpFormatter
from flows.errors import BatchError, FlowsError, OptionError
from flows.launch import add_prefect_options, say, start_prefect


def sphere(text: str):
    """``--sphere X,Y,R`` as ``rtiflow calibrate`` reads it (that module loaded only when given)."""
    from flows.commands.calibrate import parse_sphere

    return parse_sphere(text)


def register(subparsers) -> None:
    """Add the ``recalibrate`` subcommand."""
    parser = subparsers.add_parser(
        "recalibrate",
        help="recompute the lights of a capture or a dome profile and republish what used them",
        description="New light directions for SESSION from its spheres (or, with --profile, a new "
        "version of a dome profile from the calibration capture SESSION), then re-encode and "
        "republish every session that used the old lights. Old versions are kept.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("session", metavar="SESSION", help="session folder")
    parser.add_argument("--site", metavar="SITE_DIR",
                        help="site to republish into (default: where the session was published)")
    parser.add_argument("--sphere", dest="spheres", metavar="X,Y,R", type=sphere, action="append",
                        help="a sphere given by hand, in image pixels (repeatable)")
    parser.add_argument("--profile", metavar="DOME.json",
                        help="add a version to this dome profile from SESSION (a calibration capture)")
    parser.add_argument("--captures", metavar="CAPTURES",
                        help="with --profile: the sessions to republish")
    parser.add_argument("--dome-diameter-mm", type=float, metavar="MM", help="recorded in the new profile version")
    add_prefect_options(parser, dask=False)
    parser.set_defaults(func=run)


def run(args) -> int:
    """Recalibrate; return the exit code (1: some sessions failed to republish)."""
    folder = Path(args.session)
    if not (folder / "session.json").is_file():
        raise FlowsError(f"{folder} is not a session folder (no session.json)")
    if args.profile and not args.captures:
        raise OptionError("--profile", "needs --captures (the sessions to republish)")
    if args.captures and not Path(args.captures).is_dir():
        raise OptionError("--captures", f"captures folder {args.captures} does not exist")
    if args.site:
        from formats.overlap import check_outside_inputs

        check_outside_inputs(args.site, [folder, *([args.captures] if args.captures else [])], what="site")
    start_prefect(args)
    from flows.lightchange import LightChange, describe
    from flows.recalibrate import recalibrate

    try:
        result = recalibrate(str(folder), site=args.site, profile=args.profile, captures=args.captures,
                             spheres=args.spheres, dome_diameter_mm=args.dome_diameter_mm)
    except BatchError as exc:
        say("recalibrate", f"error: {exc}")
        return 1
    lights = result["lights"]
    if isinstance(lights, dict):
        print(f"added version {lights['version']} ({lights['leds']} LEDs) to {lights['profile']}")
    else:
        print(f"new lights {lights} (the previous ones are in {folder / 'calib-history'})")
    change = result.get("light_change")
    print(describe(LightChange(**change) if change else None))
    for name, page in result["republished"].items():
        print(f"republished {name}  {page}")
    if not result["republished"]:
        print("no published session used these lights")
    return 0
