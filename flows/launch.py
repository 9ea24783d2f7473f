"""What the flow commands share: Prefect options, start-up, the task runner, operator answers.

The command modules (``demo``, ``batch``, ``recalibrate``) import nothing of Prefect at module
level, so ``rtiflow --help`` stays fast and :func:`flows.runtime.configure` runs before Prefect
is imported.

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser()
>>> add_prefect_options(parser)
>>> args = parser.parse_args(["--dask-workers", "2"])
>>> runner_choice(args).dask_workers
2
"""

from __future__ import annotations

import argparse
import sys
import time

from flows.dask import RunnerChoice

__all__ = [
    "add_prefect_options",
    "add_settings_options",
    "ask_on_terminal",
    "begin_prefect",
    "runner_choice",
    "say",
    "settings_from",
    "start_prefect",
]


def add_prefect_options(parser: argparse.ArgumentParser, *, dask: bool = True) -> None:
    """Add ``--verbose``, ``--api-url`` and (optionally) the Dask options to ``parser``."""
    group = parser.add_argument_group("orchestration")
    group.add_argument("--verbose", action="store_true", help="show Prefect's flow and task logs")
    group.add_argument("--api-url", metavar="URL",
                       help="a running Prefect server (default: $PREFECT_API_URL, else the "
                            "ephemeral local API)")
    if dask:
        where = group.add_mutually_exclusive_group()
        where.add_argument("--dask-workers", type=int, metavar="N",
                           help="run the parallel tasks on a local Dask cluster of N workers")
        where.add_argument("--dask-address", metavar="tcp://HOST:PORT",
                           help="run the parallel tasks on this Dask scheduler")


def add_settings_options(parser: argparse.ArgumentParser) -> None:
    """Add the processing options (:class:`flows.settings.PipelineSettings`) to ``parser``."""
    group = parser.add_argument_group("processing")
    group.add_argument("--lights", choices=("spheres", "profile"), default="spheres",
                       help="light directions from the spheres in the frames, or from --profile")
    group.add_argument("--profile", metavar="PROFILE.json", help="dome profile (with --lights profile)")
    group.add_argument("--method", default="rbf", choices=("ptm", "lptm", "hsh", "rbf", "bilinear", "ycc"),
                       help="encoder")
    group.add_argument("--planes", type=int, help="coefficient planes (default: the method's)")
    group.add_argument("--quality", type=int, default=90, help="JPEG quality of the planes")
    group.add_argument("--holdout", type=int, default=0,
                       help="hold every k-th light out of the fit, to measure unseen lights (0: none)")


def settings_from(args: argparse.Namespace, **overrides):
    """:class:`PipelineSettings` from the options; ValueError naming the option when wrong."""
    from pydantic import ValidationError

    from flows.settings import PipelineSettings

    values = {"lights": args.lights, "profile": args.profile, "method": args.method,
              "planes": args.planes, "quality": args.quality, "holdout": args.holdout or None}
    values.update(overrides)
    try:
        return PipelineSettings(**values)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first.get("loc", ()))
        message = str(first.get("msg", "")).removeprefix("Value error, ")
        raise ValueError(f"--{where.replace('_', '-')}: {message}" if where else message) from None


def runner_choice(args: argparse.Namespace) -> RunnerChoice:
    """The task runner the options ask for (ValueError naming the option when wrong)."""
    try:
        return RunnerChoice(dask_address=getattr(args, "dask_address", None),
                            dask_workers=getattr(args, "dask_workers", None))
    except ValueError as exc:
        message = str(exc).replace("dask_workers", "--dask-workers").replace("dask_address", "--dask-address")
        raise ValueError(message) from None


def say(command: str, text: str) -> None:
    """One line on stderr, prefixed like the dispatcher's errors."""
    print(f"rtiflow {command}: {text}", file=sys.stderr, flush=True)


def begin_prefect(args: argparse.Namespace) -> float:
    """Prepare Prefect and start the local server in the background; return the start time.

    Call it first thing in a command, so that the server boots while the command imports
    Prefect and the libraries; :func:`start_prefect` then waits for it.
    """
    started = time.perf_counter()
    from flows import runtime

    runtime.configure(api_url=getattr(args, "api_url", None), verbose=getattr(args, "verbose", False),
                      start_server=True)
    return started


def start_prefect(args: argparse.Namespace, *, since: float | None = None) -> tuple[object, float]:
    """Make sure the Prefect API answers; return ``(runtime, seconds of Prefect start-up)``.

    The seconds run from ``since`` (the time :func:`begin_prefect` returned), or from now: the
    local server's boot, importing Prefect, and the ``dome`` concurrency limit.
    """
    started = begin_prefect(args) if since is None else since
    from flows import runtime

    rt = runtime.configure()
    runtime.start_api()
    return rt, time.perf_counter() - started


def ask_on_terminal(run) -> dict:
    """Ask the operator on the terminal; return the answer as :class:`SetupCheck` fields."""
    from flows.operator import parse_answer

    print(f"\n[{run.name}] Place the object in the dome and check that the spheres are in view.",
          file=sys.stderr, flush=True)
    try:
        answer = input("Ready to capture? [Y/n] ")
    except EOFError:
        answer = "n"
    ready = parse_answer(answer)
    return {"object_placed": ready, "spheres_checked": ready,
            "note": "" if ready else "answered no on the terminal"}
