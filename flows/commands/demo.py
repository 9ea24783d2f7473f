"""``rtiflow demo``: the whole path on a fresh machine — simulated dome and camera to a web page.

Runs :func:`flows.capture_flow.capture_session` on Prefect's ephemeral local API (its database
under ``./.rtiflow/prefect``): the pty dome simulator and the simulated camera shoot a session,
then development, calibration from the spheres, encoding, evaluation and publication follow, and
a one-screen summary says how it went (calibration error against the simulator's ground truth,
PSNR, bundle size, time per step, the page and the command that serves it).

``--no-prefect`` runs the same library steps without Prefect (the yardstick of its overhead).

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser(prog="rtiflow")
>>> register(parser.add_subparsers(dest="command"))
>>> args = parser.parse_args(["demo", "--leds", "16", "--size", "320x240"])
>>> args.leds, args.size, str(site_folder(args)), str(captures_folder(args))
(16, '320x240', 'rtiflow-demo/site', 'rtiflow-demo/captures')
>>> str(site_folder(parser.parse_args(["demo", "--out", "/tmp/try"])))
'/tmp/try/site'
>>> disk_estimate(48, "640x480")  # bytes: the DNGs twice, the developed PNGs, the bundle and site
138000000
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path

from flows.commands import HelpFormatter, defaults
from flows.errors import OptionError
from flows.launch import (
    add_method_options,
    add_prefect_options,
    ask_on_terminal,
    begin_prefect,
    check_api_url,
    runner_choice,
    start_prefect,
    validation_error,
)

DEFAULT_ROOT = Path("rtiflow-demo")

#: Bytes the demo writes per pixel and LED, measured: the DNG in the camera's hot folder and in
#: ``raw/`` (2 + 2), the 16-bit PNG and its preview in ``developed/`` (about 5); per pixel once:
#: the contact sheet, the bundle and the site (about 15); and the viewer's files.
BYTES_PER_PIXEL_LED = 9
BYTES_PER_PIXEL = 15
BYTES_FIXED = 200_000

#: The fields of :class:`CaptureSpec` and :class:`PipelineSettings` that the demo's options set.
#: ``ycc_planes`` is the encoder's split of ``--planes`` for ``ycc`` (checked under that name).
FLAGS = {"leds": "--leds", "size": "--size", "seed": "--seed", "faults": "--faults",
         "method": "--method", "planes": "--planes", "ycc_planes": "--planes", "holdout": "--holdout"}


def register(subparsers) -> None:
    """Add the ``demo`` subcommand."""
    parser = subparsers.add_parser(
        "demo",
        help="run the whole path on the simulated dome and camera, print a summary",
        description="Capture a session on the simulated dome and camera, develop, calibrate, "
        "encode, evaluate and publish it, with Prefect's embedded local API; print a summary.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("--leds", type=int, default=defaults.LEDS, metavar="N", help="LEDs of the simulated dome")
    parser.add_argument("--size", default=defaults.SIZE, metavar="WxH", help="simulated camera: frame size")
    parser.add_argument("--out", type=Path, default=DEFAULT_ROOT, metavar="DIR",
                        help="folder for the demo's captures/ and site/ (about 140 MB at the defaults)")
    parser.add_argument("--site", metavar="SITE_DIR", help="site folder to publish into (default: OUT/site)")
    parser.add_argument("--captures", metavar="DIR", help="folder of the session folders (default: OUT/captures)")
    parser.add_argument("--session-id", metavar="ID", help="session folder name (default: demo-<time>); an "
                        "existing one is resumed")
    add_method_options(parser)
    parser.add_argument("--holdout", type=int, default=8, metavar="K",
                        help="hold every K-th light out of the fit, to measure unseen lights (0: none)")
    parser.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the simulated scene and noise")
    parser.add_argument("--faults", default="", metavar="KIND,...",
                        help="simulated faults (drop-reply, garbage, reset, unplug, missed-shot, ...)")
    parser.add_argument("--interactive", action="store_true",
                        help="pause before the capture until the operator confirms the setup")
    parser.add_argument("--no-prefect", action="store_true",
                        help="run the library steps without Prefect (to measure its overhead)")
    parser.add_argument("--json", metavar="PATH", help="also write the summary as JSON")
    add_prefect_options(parser)
    parser.set_defaults(func=run)


def site_folder(args) -> Path:
    """The site folder: ``--site``, else ``OUT/site``."""
    return Path(args.site) if args.site else args.out / "site"


def captures_folder(args) -> Path:
    """The folder of the session folders: ``--captures``, else ``OUT/captures``."""
    return Path(args.captures) if args.captures else args.out / "captures"


def disk_estimate(leds: int, size: str) -> int | None:
    """About how many bytes a demo of ``leds`` frames of ``size`` (``WxH``) writes (None: no size).

    Rounded to a million; the measured figures are :data:`BYTES_PER_PIXEL_LED`,
    :data:`BYTES_PER_PIXEL` and :data:`BYTES_FIXED`.
    """
    match = re.fullmatch(r"\s*(\d{1,6})\s*[xX]\s*(\d{1,6})\s*", size)
    if match is None or leds <= 0:
        return None
    pixels = int(match.group(1)) * int(match.group(2))
    return max(1, round((pixels * (BYTES_PER_PIXEL_LED * leds + BYTES_PER_PIXEL) + BYTES_FIXED) / 1e6)) * 1_000_000


def _where_line(args) -> str | None:
    """The line that says, before anything starts, where the demo writes and about how much."""
    estimate = disk_estimate(args.leds, args.size)
    if estimate is None:
        return None
    site, captures = site_folder(args), captures_folder(args)
    if site.parent == captures.parent:
        where = f"{site.parent}/ ({captures.name}/, {site.name}/)"
    else:
        where = f"{captures}/ and {site}/"
    return f"rtiflow demo: writing about {estimate / 1e6:.0f} MB into {where}; --out DIR chooses the folder"


def _inputs(args):
    """The capture spec and the settings the options ask for; OptionError naming a bad one."""
    from pydantic import ValidationError

    from flows.commands.capture import parse_faults
    from flows.settings import CaptureSpec, PipelineSettings, check_session_id, parse_size

    try:
        size = parse_size(args.size)
    except ValueError as exc:
        raise OptionError("--size", str(exc)) from None
    if args.session_id is not None:
        try:
            check_session_id(args.session_id)
        except ValueError as exc:
            raise OptionError("--session-id", str(exc)) from None
    faults = parse_faults(args.faults)
    if args.holdout is not None and args.holdout != 0 and args.holdout < 2:
        raise OptionError("--holdout", f"must be 0 or at least 2, got {args.holdout}")
    try:
        spec = CaptureSpec(leds=args.leds, size=size, seed=args.seed, faults=faults,
                           object_name="simulated scene")
        settings = PipelineSettings(method=args.method, planes=args.planes,
                                    holdout=args.holdout or None)
    except ValidationError as exc:
        raise validation_error(exc, FLAGS) from None
    return spec, settings


def run(args) -> int:
    """Run the demo; return the exit code."""
    started = time.perf_counter()
    from formats.overlap import check_outside_inputs

    spec, settings = _inputs(args)
    args.site, args.captures = str(site_folder(args)), str(captures_folder(args))
    check_outside_inputs(args.site, [args.captures], what="site")
    choice = runner_choice(args)
    check_api_url(args.api_url)
    where = _where_line(args)  # once the options are known to be good, before anything starts
    if where:
        print(where, file=sys.stderr, flush=True)
    booting = None if args.no_prefect else begin_prefect(args)
    from flows.bars import StepBars
    from flows.settings import new_session_id

    session_id = args.session_id or new_session_id("demo")
    startup = None
    api = "none (library steps only)"
    if args.no_prefect:
        from flows.plain import plain_capture_session

        with StepBars() as bars:
            begun = time.perf_counter()
            summary = plain_capture_session(args.captures, args.site, spec, settings,
                                            session_id=session_id, progress=bars)
            run_s = time.perf_counter() - begun
    else:
        summary, startup, api, run_s = _run_flow(args, spec, settings, choice, session_id, booting)
        from flows import runtime

        runtime.shutdown()  # before the summary, so that its total includes Prefect's shutdown
    total = time.perf_counter() - started
    from flows.summary import format_summary

    print(format_summary(summary, total_s=total, prefect_startup_s=startup, api=api))
    if args.json:
        document = {"mode": "library" if args.no_prefect else "prefect", "total_s": total,
                    "run_s": run_s, "prefect_startup_s": startup, "api": api, "summary": summary}
        from formats.durable import write_text

        write_text(args.json, json.dumps(document, indent=2) + "\n")
    return 0


def _run_flow(args, spec, settings, choice, session_id, booting):
    rt, startup = start_prefect(args, since=booting)
    from flows import tasks
    from flows.bars import StepBars
    from flows.capture_flow import capture_session
    from flows.dask import describe_runner, make_task_runner
    from flows.operator import OperatorDesk
    where = f"ephemeral local API in {rt.home}" if rt.ephemeral else f"Prefect server {rt.api_url}"
    api = f"Prefect 3, {where}; tasks on {describe_runner(choice)}"
    flow = capture_session.with_options(task_runner=make_task_runner(choice))
    desk = OperatorDesk(f"capture-{session_id}", ask_on_terminal) if args.interactive else None
    with StepBars() as bars:
        old = tasks.set_progress_sink(bars)
        begun = time.perf_counter()
        try:
            if desk is not None:
                with desk:
                    summary = flow(args.captures, args.site, spec, settings, session_id=session_id,
                                   interactive=True)
            else:
                summary = flow(args.captures, args.site, spec, settings, session_id=session_id)
        finally:
            tasks.set_progress_sink(old)
    return summary, startup, api, time.perf_counter() - begun
