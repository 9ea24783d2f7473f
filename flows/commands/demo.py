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
>>> args.leds, args.size, args.site
(16, '320x240', 'rtiflow-demo/site')
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from encode.options import METHODS, EncodeOptions
from flows.commands import HelpFormatter
from flows.errors import OptionError
from flows.launch import (
    add_prefect_options,
    ask_on_terminal,
    begin_prefect,
    runner_choice,
    start_prefect,
    validation_error,
)
from formats.durable import write_text
from formats.overlap import check_outside_inputs

DEFAULT_ROOT = Path("rtiflow-demo")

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
    parser.add_argument("--leds", type=int, default=48, help="LEDs of the simulated dome")
    parser.add_argument("--size", default="1024x768", metavar="WxH", help="image size")
    parser.add_argument("--site", default=str(DEFAULT_ROOT / "site"), metavar="SITE_DIR",
                        help="site folder to publish into")
    parser.add_argument("--captures", default=str(DEFAULT_ROOT / "captures"), metavar="DIR",
                        help="folder of the session folders")
    parser.add_argument("--session-id", help="session folder name (default: demo-<time>); an "
                        "existing one is resumed")
    parser.add_argument("--method", default=EncodeOptions.method, choices=METHODS,
                        help="encoder (default: the one that measures best per byte)")
    parser.add_argument("--planes", type=int, help="coefficient planes (default: the method's)")
    parser.add_argument("--holdout", type=int, default=8,
                        help="hold every k-th light out of the fit to measure unseen lights (0: none)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the simulated scene and noise")
    parser.add_argument("--faults", default="", metavar="KIND,...",
                        help="simulated faults (drop-reply, garbage, reset, unplug, missed-shot, ...)")
    parser.add_argument("--interactive", action="store_true",
                        help="pause before the capture until the operator confirms the setup")
    parser.add_argument("--no-prefect", action="store_true",
                        help="run the library steps without Prefect (to measure its overhead)")
    parser.add_argument("--json", metavar="PATH", help="also write the summary as JSON")
    add_prefect_options(parser)
    parser.set_defaults(func=run)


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
    spec, settings = _inputs(args)
    check_outside_inputs(args.site, [args.captures], what="site")
    choice = runner_choice(args)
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
    total = time.perf_counter() - started
    from flows.summary import format_summary

    print(format_summary(summary, total_s=total, prefect_startup_s=startup, api=api))
    if args.json:
        document = {"mode": "library" if args.no_prefect else "prefect", "total_s": total,
                    "run_s": run_s, "prefect_startup_s": startup, "api": api, "summary": summary}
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
