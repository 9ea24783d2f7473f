"""What the flow commands share: Prefect options, start-up, the task runner, operator answers.

Every flows module is import-clean: importing one imports nothing of Prefect, so ``rtiflow
--help`` stays fast. The commands that need Prefect (``demo``, ``batch``, ``recalibrate``)
configure it in their ``run()`` (:func:`begin_prefect`, which calls
:func:`flows.runtime.configure` before Prefect is imported).

A bad option is a :class:`flows.errors.OptionError` naming its flag as data
(:data:`SETTINGS_FLAGS` says which flag sets which field of the settings).

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser()
>>> add_prefect_options(parser)
>>> args = parser.parse_args(["--dask-workers", "2"])
>>> runner_choice(args).dask_workers
2
>>> try:
...     runner_choice(parser.parse_args(["--dask-workers", "0"]))
... except OptionError as exc:
...     print(exc.option)
--dask-workers
"""

from __future__ import annotations

import argparse
import sys
import time
import urllib.parse

from flows.commands import defaults
from flows.dask import RunnerChoice
from flows.errors import FlowsError, OptionError, SettingError

__all__ = [
    "add_method_options",
    "add_prefect_options",
    "add_settings_options",
    "ask_on_terminal",
    "begin_prefect",
    "preload",
    "check_api_url",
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
    add_method_options(group)
    group.add_argument("--quality", type=int, metavar="Q",
                       help="JPEG quality of every plane image, 1-100 (default: one per plane image, "
                            "chosen so that the JPEGs cost at most 0.1 dB)")
    group.add_argument("--target-kb", type=float, metavar="KB",
                       help="size of the bundle in kilobytes, instead of --quality")
    group.add_argument("--holdout", type=int, default=0, metavar="K",
                       help="hold every K-th light out of the fit, to measure unseen lights (0: none)")


def add_method_options(group) -> None:
    """Add ``--method`` and ``--planes``, worded and defaulted as ``rtiflow encode`` has them."""
    group.add_argument("--method", default=defaults.METHOD, choices=defaults.METHODS, metavar="METHOD",
                       help=f"encoding: {', '.join(defaults.METHODS)} (default: {defaults.METHOD}, the one "
                       "that measures best per byte)")
    group.add_argument("--planes", type=int, metavar="N",
                       help=f"coefficient planes (default: {defaults.plane_defaults()})")


#: The fields of :class:`flows.settings.PipelineSettings` that :func:`add_settings_options` sets,
#: and their flags. ``ycc_planes`` is the encoder's split of ``--planes`` for ``ycc``, which
#: :class:`encode.options.EncodeOptions` checks under that name.
SETTINGS_FLAGS = {"lights": "--lights", "profile": "--profile", "method": "--method",
                  "planes": "--planes", "ycc_planes": "--planes", "quality": "--quality",
                  "target_kb": "--target-kb", "holdout": "--holdout"}


def settings_from(args: argparse.Namespace, **overrides):
    """:class:`PipelineSettings` from the options of :func:`add_settings_options`.

    Raises
    ------
    OptionError
        An option with a bad value; ``option`` is its flag (from :data:`SETTINGS_FLAGS`).
    FlowsError
        A bad value of an ``overrides`` field that no option sets.
    """
    from pydantic import ValidationError

    from flows.settings import PipelineSettings

    values = {"lights": args.lights, "profile": args.profile, "method": args.method,
              "planes": args.planes, "quality": args.quality, "target_kb": args.target_kb,
              "holdout": args.holdout or None}
    values.update(overrides)
    if values["lights"] == "profile" and not values["profile"]:
        raise OptionError("--profile", "--lights profile needs the dome profile that gives the lights")
    try:
        return PipelineSettings(**values)
    except ValidationError as exc:
        raise validation_error(exc, SETTINGS_FLAGS) from None


def validation_error(exc, flags: dict[str, str]) -> FlowsError:
    """The error of the option behind the first problem of a pydantic ``ValidationError``.

    The field comes from the error's data: the library :class:`encode.errors.OptionError` that
    a model's check raised (``error["ctx"]["error"]``), else the error's location (a field's own
    constraint). ``flags`` maps the fields to the options that set them.
    """
    from encode.errors import OptionError as EncodeOptionError

    error = exc.errors()[0]
    cause = (error.get("ctx") or {}).get("error")
    if isinstance(cause, EncodeOptionError):
        planes = (error.get("input") or {}).get("planes") if isinstance(error.get("input"), dict) else None
        if cause.option == "ycc_planes" and flags.get("ycc_planes") == "--planes" and planes is not None:
            return OptionError("--planes", defaults.ycc_split_problem(planes, split_option=False))
        if cause.option in flags:
            return OptionError.from_field(cause, flags[cause.option])
        return FlowsError(str(cause))
    problem = str(cause) if isinstance(cause, Exception) else str(error.get("msg", ""))
    location = error.get("loc") or ()
    if location and location[0] in flags:
        return OptionError(flags[location[0]], problem)
    where = ".".join(str(part) for part in location)
    return FlowsError(f"{where}: {problem}" if where else problem)


#: The fields of :class:`flows.dask.RunnerChoice` that :func:`add_prefect_options` sets.
RUNNER_FLAGS = {"dask_address": "--dask-address", "dask_workers": "--dask-workers"}


def runner_choice(args: argparse.Namespace) -> RunnerChoice:
    """The task runner the options ask for; :class:`OptionError` naming the option when wrong.

    Each option is checked on its own, so that the error names the flag of the bad one.
    """
    values = {field: getattr(args, field, None) for field in RUNNER_FLAGS}
    if all(value is not None for value in values.values()):
        raise OptionError("--dask-address", "not allowed with --dask-workers (give one of them)")
    for field, value in values.items():
        if value is not None:
            try:
                RunnerChoice(**{field: value})
            except SettingError as exc:
                raise OptionError(RUNNER_FLAGS[exc.field], exc.problem) from None
    return RunnerChoice(**values)


def say(command: str, text: str) -> None:
    """One line on stderr, prefixed like the dispatcher's errors."""
    print(f"rtiflow {command}: {text}", file=sys.stderr, flush=True)


def check_api_url(url: str | None) -> str | None:
    """Return ``url`` if it can be a Prefect API's (``http(s)://HOST[:PORT]/...``), or None.

    Raises
    ------
    OptionError
        Naming ``--api-url``, for anything else.

    Examples
    --------
    >>> check_api_url("http://127.0.0.1:4200/api")
    'http://127.0.0.1:4200/api'
    >>> check_api_url("localhost:4200")
    Traceback (most recent call last):
    ...
    flows.errors.OptionError: --api-url: must be an http:// or https:// URL (e.g. http://127.0.0.1:4200/api), got 'localhost:4200'
    """
    if url is None:
        return None
    try:
        parts = urllib.parse.urlsplit(url)
        parts.port  # noqa: B018 - raises ValueError for a port that is not a number
        good = parts.scheme in ("http", "https") and bool(parts.hostname)
    except ValueError:
        good = False
    if not good:
        raise OptionError("--api-url", f"must be an http:// or https:// URL (e.g. "
                                       f"http://127.0.0.1:4200/api), got {url!r}")
    return url


def begin_prefect(args: argparse.Namespace) -> float:
    """Prepare Prefect and start the local server in the background; return the start time.

    Call it first thing in a command, so that the server boots while the command imports
    Prefect and the libraries; :func:`start_prefect` then waits for it. A line on stderr says at
    once what is being waited for (a turning one on a terminal, :class:`flows.spinner.Spinner`).

    Raises
    ------
    OptionError
        ``--api-url`` is not an http(s) URL (checked before anything is prepared).
    PrefectError
        Prefect cannot be prepared (:func:`flows.runtime.configure`).
    """
    global _SPINNER
    started = time.perf_counter()
    api_url = check_api_url(getattr(args, "api_url", None))
    from flows import runtime
    from flows.spinner import Spinner

    fresh = runtime.current() is None and not runtime.has_database()
    rt = runtime.configure(api_url=api_url, verbose=getattr(args, "verbose", False), start_server=True)
    # The local API's start is a wait worth a line anywhere; connecting to a named server is
    # said only on a terminal (a cron job's log stays quiet when there is nothing to do).
    if _SPINNER is None and (rt.local or sys.stderr.isatty()):
        if rt.local:
            first = " (first run here: creating its database)" if fresh else ""
            text = f"starting Prefect's local API{first}…"
        else:
            text = f"connecting to Prefect at {rt.api_url or 'its ephemeral API'}…"
        _SPINNER = Spinner(f"rtiflow {_command(args)}: {text}").start()
    return started


#: The line :func:`begin_prefect` shows until :func:`start_prefect` has an answering API.
_SPINNER = None


def start_prefect(args: argparse.Namespace, *, since: float | None = None) -> tuple[object, float]:
    """Make sure the Prefect API answers; return ``(runtime, seconds of Prefect start-up)``.

    The seconds run from ``since`` (the time :func:`begin_prefect` returned), or from now: the
    local server's boot, importing Prefect, and the ``dome`` concurrency limit. What the
    command looks up next (:data:`PRELOAD`) is imported during the server's boot, so that the
    wait hides it.

    Raises
    ------
    OptionError
        ``--api-url`` is not an http(s) URL (when :func:`begin_prefect` runs here).
    PrefectError
        The local server stopped or did not answer in time, or no Prefect API answers
        (:func:`flows.runtime.start_api`).
    """
    global _SPINNER
    started = begin_prefect(args) if since is None else since
    from flows import runtime

    spinner, _SPINNER = _SPINNER, None
    try:
        rt = runtime.configure()
        runtime.start_api(prepare=lambda: preload(_command(args)))
    except BaseException:
        if spinner is not None:
            spinner.stop()
        raise
    seconds = time.perf_counter() - started
    if spinner is not None:
        where = "local API" if rt.local else "API"
        spinner.stop(f"rtiflow {_command(args)}: Prefect's {where} answers ({seconds:.1f} s)")
    return rt, seconds


#: What each command looks up once Prefect answers, as ``module`` or ``module:name`` (a flow
#: object of :mod:`flows.deferred`, made on lookup). :func:`start_prefect` imports them while
#: the local server boots: about 2 s of imports and flow objects that otherwise came after it.
PRELOAD = {
    "demo": ("flows.bars", "flows.dask", "flows.operator", "flows.tasks", "flows.capture_flow:capture_session"),
    "batch": ("flows.bars", "flows.dask", "flows.tasks", "flows.batch:process_pending"),
    "recalibrate": ("flows.lightchange", "flows.recalibrate:recalibrate"),
}


def preload(command: str) -> list[str]:
    """Import what ``command`` will look up once Prefect answers (:data:`PRELOAD`); return it.

    Call it once Prefect's settings are prepared (:func:`begin_prefect`): the flow modules
    import Prefect. An unknown command preloads nothing.

    Examples
    --------
    >>> preload("evaluate")
    []
    """
    import importlib

    done = []
    for item in PRELOAD.get(command, ()):
        module, _, name = item.partition(":")
        loaded = importlib.import_module(module)
        if name:
            getattr(loaded, name)
        done.append(item)
    return done


def _command(args: argparse.Namespace) -> str:
    return getattr(args, "command", None) or "flow"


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
