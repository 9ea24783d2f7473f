"""``rtiflow batch``: publish every finished capture that is new or changed, once or on a schedule.

One pass of :func:`flows.batch.process_pending` over ``CAPTURES`` into ``SITE_DIR``; a second
pass over the same folder does nothing. The last line gives the command's wall time, Prefect's
start-up and shutdown included, and how much of it each took (:func:`timing`).
``--serve --cron "0 2 * * *"`` keeps running and serves the pass as a Prefect deployment on
that schedule. Schedules need a running Prefect server:

    prefect server start                       # UI and API on http://127.0.0.1:4200
    rtiflow batch CAPTURES SITE --serve --cron "0 2 * * *" --api-url http://127.0.0.1:4200/api

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser(prog="rtiflow")
>>> register(parser.add_subparsers(dest="command"))
>>> args = parser.parse_args(["batch", "caps", "site", "--serve", "--cron", "0 2 * * *"])
>>> args.serve, args.cron, args.method
(True, '0 2 * * *', 'bilinear')
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from flows.commands import HelpFormatter
from flows.errors import BatchError, InputFolderError, OptionError
from flows.launch import (
    add_prefect_options,
    add_settings_options,
    runner_choice,
    say,
    settings_from,
    start_prefect,
)

DEPLOYMENT = "nightly"
NO_SERVER = (
    "needs a running Prefect server, and only the ephemeral local API is available: "
    "start one with `prefect server start`, then pass --api-url http://127.0.0.1:4200/api "
    "(or export PREFECT_API_URL)"
)


def register(subparsers) -> None:
    """Add the ``batch`` subcommand."""
    parser = subparsers.add_parser(
        "batch",
        help="process every finished capture not yet published (or changed since)",
        description="Develop, calibrate, encode, evaluate and publish each finished capture of "
        "CAPTURES that is new or whose inputs or settings changed; once, or on a schedule.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("captures", metavar="CAPTURES", help="folder of session folders")
    parser.add_argument("site", metavar="SITE_DIR", help="site folder to publish into")
    add_settings_options(parser)
    parser.add_argument("--serve", action="store_true",
                        help="keep running and serve the pass on --cron (needs a Prefect server)")
    parser.add_argument("--cron", default="0 2 * * *", metavar="CRON", help="schedule of --serve (cron syntax)")
    parser.add_argument("--name", default=DEPLOYMENT, metavar="NAME", help="deployment name of --serve")
    add_prefect_options(parser)
    parser.set_defaults(func=run)


def check_cron(text: str) -> str:
    """Return ``text`` if it is a valid cron expression, else raise OptionError naming ``--cron``.

    Imports Prefect: call it once Prefect is prepared.
    """
    from pydantic import ValidationError

    from prefect.client.schemas.schedules import CronSchedule

    try:
        CronSchedule(cron=text)
    except ValidationError:
        raise OptionError("--cron", f"{text!r} is not a cron expression (minute hour day month weekday)") from None
    return text


def run(args) -> int:
    """Run one pass, or serve it on a schedule; return the exit code (1: some captures failed)."""
    started = time.perf_counter()
    settings = settings_from(args)
    choice = runner_choice(args)
    if not Path(args.captures).is_dir():
        raise InputFolderError(f"captures folder {args.captures} does not exist")
    from formats.overlap import check_outside_inputs

    check_outside_inputs(args.site, [args.captures], what="site")
    if args.serve and not (args.api_url or os.environ.get("PREFECT_API_URL")):
        raise OptionError("--serve", NO_SERVER)
    _, startup = start_prefect(args)
    if args.serve:
        check_cron(args.cron)
        return _serve(args, settings, choice)
    return _one_pass(args, settings, choice, started, startup)


def _one_pass(args, settings, choice, started: float, startup: float) -> int:
    from flows import runtime, tasks
    from flows.bars import StepBars
    from flows.batch import process_pending
    from flows.dask import make_task_runner

    flow = process_pending.with_options(task_runner=make_task_runner(choice))
    with StepBars() as bars:
        old = tasks.set_progress_sink(bars)
        try:
            report = flow(args.captures, args.site, settings)
        except BatchError as exc:
            runtime.shutdown()
            say("batch", f"error: {exc}")
            return 1
        finally:
            tasks.set_progress_sink(old)
    teardown = runtime.shutdown()
    took = timing(time.perf_counter() - started, startup, report["seconds"], teardown)
    for name, page in report["processed"].items():
        print(f"published  {name}  {page}")
    for name in report["up_to_date"]:
        print(f"up to date {name}")
    for name, reason in report["skipped"].items():
        print(f"skipped    {name}  ({reason.removeprefix('skipped: ')})")
    print(f"{len(report['processed'])} published, {len(report['up_to_date'])} up to date, "
          f"{len(report['skipped'])} skipped {took}")
    return 0


def timing(total: float, startup: float, run: float, teardown: float) -> str:
    """The wall time of a command, start to finish, and where it went.

    ``total`` runs from the command's start to after Prefect's shutdown; the rest of it
    (parsing, checks, imports) is not named.

    Examples
    --------
    >>> timing(166.2, 95.0, 57.9, 11.8)
    'in 166.2 s (Prefect start-up 95.0 s, the pass 57.9 s, Prefect shutdown 11.8 s)'
    """
    return (f"in {total:.1f} s (Prefect start-up {startup:.1f} s, the pass {run:.1f} s, "
            f"Prefect shutdown {teardown:.1f} s)")


def _serve(args, settings, choice) -> int:
    from prefect.deployments.runner import EntrypointType

    from flows.batch import scheduled_batch

    parameters = {"captures": str(Path(args.captures).resolve()), "site": str(Path(args.site).resolve()),
                  "settings": settings.model_dump(), "dask_address": choice.dask_address,
                  "dask_workers": choice.dask_workers}
    print(f"serving deployment rtiflow-batch/{args.name} on cron {args.cron!r} against "
          f"{runtime_url()} (Ctrl-C to stop)", file=sys.stderr, flush=True)
    scheduled_batch.serve(name=args.name, cron=args.cron, parameters=parameters,
                          entrypoint_type=EntrypointType.MODULE_PATH, print_starting_message=False,
                          pause_on_shutdown=False)
    return 0


def runtime_url() -> str:
    """The Prefect API this process talks to (as :func:`flows.runtime.configure` chose it)."""
    from flows import runtime

    chosen = runtime.current()
    return (chosen.api_url if chosen is not None else None) or "?"
