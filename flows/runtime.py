"""The Prefect environment of the ``rtiflow`` commands.

rtiflow runs on Prefect's *ephemeral* local API by default: the first API call starts a Prefect
server in a subprocess (SQLite database, no UI) and the process stops it at exit. This module
prepares that environment before :mod:`prefect` is imported, because Prefect reads its settings
and configures its logging once, at import:

- ``PREFECT_HOME`` points to a folder of the project (``./.rtiflow/prefect`` by default), never
  to the user's ``~/.prefect``; the SQLite database lives there and survives between runs, so
  only the very first start pays for the database migrations.
- The local server's own output (uvicorn, SQLite lock warnings of its background services,
  tracebacks at shutdown) goes to ``server.log`` in that folder instead of the terminal, and the
  server runs in its own session so that Ctrl-C reaches only rtiflow.
- Prefect's console log handler shows only errors that are not handled by rtiflow (level
  ``CRITICAL``) unless ``verbose`` is set; flow and task logs still go to the API, where
  ``prefect`` commands and the UI of a real server show them.

An explicit ``PREFECT_API_URL`` (or ``api_url=``) selects a running Prefect server instead, as
``prefect server start`` prints it; schedules need such a server.

Examples
--------
>>> describe_api({"PREFECT_API_URL": "http://127.0.0.1:4200/api"})
'Prefect server at http://127.0.0.1:4200/api'
>>> describe_api({})
'ephemeral local API'
"""

from __future__ import annotations

import atexit
import os
import subprocess
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "DEFAULT_HOME",
    "DOME_LIMIT",
    "PrefectRuntime",
    "configure",
    "describe_api",
    "ensure_dome_limit",
    "export_api_url",
    "is_ephemeral",
    "start_api",
]

#: Folder (relative to the working directory) that holds Prefect's home for rtiflow.
DEFAULT_HOME = Path(".rtiflow") / "prefect"

#: Name of the global concurrency limit that gives one flow run at a time the dome.
DOME_LIMIT = "dome"

#: Seconds the ephemeral server may take to start: 10-20 s is usual on a small machine, the first
#: start with an empty home runs the database migrations and can take much longer.
STARTUP_TIMEOUT_S = 120


@dataclass(frozen=True)
class PrefectRuntime:
    """Where the Prefect API of this process lives.

    Attributes
    ----------
    home : Path or None
        ``PREFECT_HOME`` chosen by :func:`configure` (None: left as the environment had it).
    api_url : str or None
        URL of a running Prefect server, or None for the ephemeral local API.
    log_path : Path or None
        File that receives the ephemeral server's output.
    """

    home: Path | None
    api_url: str | None
    log_path: Path | None

    @property
    def ephemeral(self) -> bool:
        """True when the flows run on the ephemeral local API."""
        return not self.api_url


_RUNTIME: PrefectRuntime | None = None


def describe_api(environ: Mapping[str, str] | None = None) -> str:
    """Say in words which Prefect API the environment ``environ`` (default ``os.environ``) selects."""
    environ = os.environ if environ is None else environ
    url = environ.get("PREFECT_API_URL")
    return f"Prefect server at {url}" if url else "ephemeral local API"


def configure(
    *, home: str | os.PathLike | None = None, api_url: str | None = None, verbose: bool = False
) -> PrefectRuntime:
    """Prepare Prefect's settings for this process; call it before ``import prefect``.

    Parameters
    ----------
    home : path-like, optional
        Prefect's home folder. Default: ``$PREFECT_HOME`` if set, else ``./.rtiflow/prefect``.
    api_url : str, optional
        URL of a running Prefect server (``http://127.0.0.1:4200/api``). Default:
        ``$PREFECT_API_URL`` if set, else the ephemeral local API.
    verbose : bool
        Show Prefect's flow and task logs on the terminal.

    Returns
    -------
    PrefectRuntime
        What was chosen. Calling again returns the first choice: once imported, Prefect does
        not read its environment again. Inside an active ``prefect_test_harness`` (or any
        process that imported Prefect first) the environment is left as it is.
    """
    global _RUNTIME
    if api_url is not None and not api_url.startswith(("http://", "https://")):
        raise ValueError(f"api_url must be an http(s) URL, got {api_url!r}")
    if _RUNTIME is not None:
        return _RUNTIME
    if "prefect" in sys.modules:
        _RUNTIME = PrefectRuntime(home=None, api_url=os.environ.get("PREFECT_API_URL"), log_path=None)
        return _RUNTIME
    env = os.environ
    if api_url:
        env["PREFECT_API_URL"] = api_url
    url = env.get("PREFECT_API_URL") or None
    home_path = Path(home if home is not None else env.get("PREFECT_HOME", DEFAULT_HOME)).absolute()
    home_path.mkdir(parents=True, exist_ok=True)
    env["PREFECT_HOME"] = str(home_path)
    env.setdefault("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS", str(STARTUP_TIMEOUT_S))
    # The anonymous usage heartbeat of the local server races the flow runs for the SQLite lock
    # and prints a traceback when it loses; rtiflow's local API has no use for it.
    env.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
    env.setdefault("PREFECT_SERVER_LOGGING_LEVEL", "CRITICAL")
    env.setdefault("PREFECT_LOGGING_HANDLERS_CONSOLE_LEVEL", "INFO" if verbose else "CRITICAL")
    # Results of tasks are file paths, small; keep Prefect's result files inside its home.
    env.setdefault("PREFECT_RESULTS_LOCAL_STORAGE_PATH", str(home_path / "storage"))
    log_path = home_path / "server.log"
    _RUNTIME = PrefectRuntime(home=home_path, api_url=url, log_path=None if url else log_path)
    if not url:
        _install_quiet_server(log_path)
    return _RUNTIME


def is_ephemeral() -> bool:
    """True when this process talks to a temporary local API (no Prefect server was named).

    That is the case for the ephemeral API and for ``prefect_test_harness``; schedules need a
    real server.
    """
    if _RUNTIME is not None and _RUNTIME.home is not None:
        return _RUNTIME.ephemeral
    from prefect.server.api.server import SubprocessASGIServer
    from prefect.settings import PREFECT_API_URL

    local = SubprocessASGIServer._instances.get(None)
    url = PREFECT_API_URL.value()
    return not url or (local is not None and local.running and url == local.api_url)


def export_api_url() -> str | None:
    """Put the URL of the running local API into ``os.environ`` for child processes.

    Dask workers and subprocesses inherit the environment, not Prefect's settings; without the
    URL each would start an ephemeral server of its own. Returns the URL exported, or None when
    no local server runs (a named server is already in the environment).
    """
    from prefect.server.api.server import SubprocessASGIServer

    local = SubprocessASGIServer._instances.get(None)
    if local is None or not local.running:
        return None
    os.environ["PREFECT_API_URL"] = local.api_url
    return local.api_url


def start_api(*, timeout_s: float = STARTUP_TIMEOUT_S) -> float:
    """Start the API now (the ephemeral server, or a check of the remote one); return seconds.

    Prefect would start the ephemeral server lazily at the first flow run; starting it here lets
    the caller time it and makes sure the ``dome`` concurrency limit exists before any flow
    needs it.
    """
    if timeout_s <= 0:
        raise ValueError(f"timeout_s must be positive, got {timeout_s}")
    started = time.perf_counter()
    from prefect.client.orchestration import get_client

    with get_client(sync_client=True) as client:
        client.hello()
    export_api_url()
    ensure_dome_limit()
    return time.perf_counter() - started


def ensure_dome_limit(name: str = DOME_LIMIT) -> None:
    """Create the global concurrency limit ``name`` with one slot if it does not exist.

    Prefect's ``concurrency()`` does not limit anything when the limit is missing; the flows
    acquire it with ``strict=True`` and call this first.
    """
    from prefect.client.orchestration import get_client

    with get_client(sync_client=True) as client:
        client.upsert_global_concurrency_limit_by_name(name, 1)


def _install_quiet_server(log_path: Path) -> None:
    """Register a local-server launcher that sends the server's output to ``log_path``."""
    from prefect.server.api.server import SubprocessASGIServer  # imports prefect: env is ready

    existing = SubprocessASGIServer._instances.get(None)
    if existing is not None:
        return

    class QuietSubprocessServer(SubprocessASGIServer):
        """Prefect's ephemeral server with its output in a log file and its own session."""

        def _run_uvicorn_command(self) -> subprocess.Popen:
            from prefect.settings import get_current_settings

            log_path.parent.mkdir(parents=True, exist_ok=True)
            log = open(log_path, "ab")  # noqa: SIM115 - handed to the child, closed at exit
            atexit.register(log.close)
            env = {
                **os.environ,
                "PREFECT_UI_ENABLED": "0",
                "PREFECT__SERVER_EPHEMERAL": "1",
                "PREFECT__SERVER_FINAL": "1",
                **get_current_settings().to_environment_variables(exclude_unset=True),
            }
            import prefect

            command = [
                sys.executable, "-m", "uvicorn",
                "--app-dir", str(prefect.__module_path__.parent),
                "--factory", "prefect.server.api.server:create_app",
                "--host", "127.0.0.1", "--port", str(self.port),
                "--log-level", "error", "--lifespan", "on",
            ]  # fmt: skip
            return subprocess.Popen(
                command,
                env=env,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=log,
                start_new_session=True,
            )

    QuietSubprocessServer()  # registers itself as the default (port None) instance
