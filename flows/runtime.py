"""The Prefect environment of the ``rtiflow`` commands.

By default rtiflow runs on a *local, temporary* Prefect API, as Prefect's own ephemeral mode
does: a Prefect server in a subprocess (SQLite database, no UI, no scheduler), started for this
process and stopped when it exits. :func:`configure` prepares it before :mod:`prefect` is
imported, because Prefect reads its settings, creates its home folder and configures its logging
once, at import. Nothing does that at import time: the command line calls :func:`configure`
once, in the ``run()`` of a command that needs Prefect (``demo``, ``batch``, ``recalibrate``,
through :func:`flows.launch.begin_prefect`), before it looks up a flow — the flows modules make
their Prefect objects on first use (:mod:`flows.deferred`). :func:`configure`:

- ``PREFECT_HOME`` points to a folder of the project (``./.rtiflow/prefect`` by default), never
  to the user's ``~/.prefect``; the SQLite database lives there and survives between runs, so
  only the very first start pays for the database migrations, and once a server of the
  installed Prefect has migrated it (:data:`MIGRATED_MARKER`), later starts skip even the
  migration check (:func:`is_migrated`).
- The server is started at once, in the background, so that its start-up (10-20 s on a small
  machine) overlaps the imports of Prefect and of the libraries: :func:`start_api` imports
  Prefect's client and the command's flow modules before it waits, not after;
  ``PREFECT_API_URL`` is set for this process and for every child (Dask workers,
  subprocesses), which therefore share it.
- The server's own output (uvicorn, SQLite lock warnings of its background services,
  tracebacks at shutdown) goes to ``server.log`` in that folder instead of the terminal, and it
  runs in its own session, so Ctrl-C reaches only rtiflow, which stops it quietly at exit.
- Prefect's console log handler shows only ``CRITICAL`` records unless ``verbose`` is set (the
  command line reports errors itself, in one line); flow and task logs still go to the API.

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
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

from flows.errors import PrefectError

__all__ = [
    "DEFAULT_HOME",
    "DOME_LIMIT",
    "PrefectRuntime",
    "configure",
    "current",
    "describe_api",
    "ensure_dome_limit",
    "has_database",
    "export_api_url",
    "is_ephemeral",
    "is_migrated",
    "mark_migrated",
    "shutdown",
    "start_api",
]

#: Folder (relative to the working directory) that holds Prefect's home for rtiflow.
DEFAULT_HOME = Path(".rtiflow") / "prefect"

#: Name of the global concurrency limit that gives one flow run at a time the dome.
DOME_LIMIT = "dome"

#: The settings that switch Prefect's telemetry off, client and server, and their values.
TELEMETRY_OFF = {
    "PREFECT_SERVER_ANALYTICS_ENABLED": "false",
    "DO_NOT_TRACK": "1",
    "PREFECT_CLOUD_ENABLE_ORCHESTRATION_TELEMETRY": "false",
    "PREFECT_TELEMETRY_ENABLE_RESOURCE_METRICS": "false",
}

#: Seconds the local server may take to start: 10-20 s is usual on a small machine; the first
#: start with an empty home runs the database migrations and can take much longer.
STARTUP_TIMEOUT_S = 180
#: Seconds between two health checks of the starting local server (each a local HTTP request
#: of about a millisecond once it listens; a refused connection costs less).
HEALTH_POLL_S = 0.05
#: Seconds :func:`shutdown` waits for Prefect's log and event workers to send what they hold.
SHUTDOWN_TIMEOUT_S = 10


@dataclass(frozen=True)
class PrefectRuntime:
    """Where the Prefect API of this process lives.

    Attributes
    ----------
    home : Path or None
        ``PREFECT_HOME`` chosen by :func:`configure` (None: left as the process had it).
    api_url : str or None
        URL of the API: the local server's or the named server's.
    local : bool
        True when rtiflow started the API itself, for this process only.
    log_path : Path or None
        File that receives the local server's output.
    """

    home: Path | None
    api_url: str | None
    local: bool
    log_path: Path | None

    @property
    def ephemeral(self) -> bool:
        """True when the flows run on a temporary local API (no Prefect server was named)."""
        return self.local


_RUNTIME: PrefectRuntime | None = None
_SERVER: subprocess.Popen | None = None
#: True while rtiflow's local server was started to run its migrations (see :func:`is_migrated`).
_MIGRATING = False


def current() -> PrefectRuntime | None:
    """What :func:`configure` chose for this process, or None when it has not run."""
    return _RUNTIME


def describe_api(environ: Mapping[str, str] | None = None) -> str:
    """Say in words which Prefect API the environment ``environ`` (default ``os.environ``) names."""
    environ = os.environ if environ is None else environ
    url = environ.get("PREFECT_API_URL")
    return f"Prefect server at {url}" if url else "ephemeral local API"


def configure(
    *,
    home: str | os.PathLike | None = None,
    api_url: str | None = None,
    verbose: bool = False,
    start_server: bool = False,
) -> PrefectRuntime:
    """Prepare Prefect's settings for this process (call it before ``import prefect``).

    Parameters
    ----------
    home : path-like, optional
        Prefect's home folder. Default: ``$PREFECT_HOME`` if set, else ``./.rtiflow/prefect``.
    api_url : str, optional
        URL of a running Prefect server (``http://127.0.0.1:4200/api``). Default:
        ``$PREFECT_API_URL`` if set.
    verbose : bool
        Show Prefect's flow and task logs on the terminal.
    start_server : bool
        With no server named, start rtiflow's quiet local server now, in the background (the
        command line does). Otherwise Prefect starts its own ephemeral server at first use.

    Returns
    -------
    PrefectRuntime
        What was chosen. Once Prefect is imported it does not read its environment again, so a
        later call only returns the first choice (it may still start the server if Prefect is
        not imported yet). A process that imported Prefect first (a test harness, a notebook)
        is left as it is.

    Raises
    ------
    PrefectError
        ``api_url`` is not an http(s) URL.

    Examples
    --------
    >>> configure(api_url="localhost:4200")
    Traceback (most recent call last):
    ...
    flows.errors.PrefectError: the Prefect API URL must start with http:// or https://, got 'localhost:4200'
    """
    global _RUNTIME
    if api_url is not None and not api_url.startswith(("http://", "https://")):
        raise PrefectError(f"the Prefect API URL must start with http:// or https://, got {api_url!r}")
    env = os.environ
    if _RUNTIME is None:
        if "prefect" in sys.modules:
            _RUNTIME = PrefectRuntime(home=None, api_url=env.get("PREFECT_API_URL"), local=False,
                                      log_path=None)
            return _RUNTIME
        if api_url:
            env["PREFECT_API_URL"] = api_url
        home_path = Path(home if home is not None else env.get("PREFECT_HOME", DEFAULT_HOME)).absolute()
        home_path.mkdir(parents=True, exist_ok=True)  # Prefect's server does not create it
        env["PREFECT_HOME"] = str(home_path)
        # Telemetry off, client and server (an explicit setting of the user's wins): the
        # anonymous usage heartbeat of a local server races the flow runs for the SQLite lock
        # and logs an ERROR when it cannot reach the outside; the client's first-run notice
        # and events, the Cloud orchestration telemetry and the flow runs' resource metrics
        # have no use on a local API.
        for name, value in TELEMETRY_OFF.items():
            env.setdefault(name, value)
        env.setdefault("PREFECT_SERVER_LOGGING_LEVEL", "CRITICAL")
        env.setdefault("PREFECT_LOGGING_HANDLERS_CONSOLE_LEVEL", "INFO" if verbose else "CRITICAL")
        # Prefect's internal machinery logs to its own stderr handler (e.g. a concurrency slot
        # that timed out, which rtiflow reports itself as "the dome is in use").
        env.setdefault("PREFECT_INTERNAL_LOGGING_LEVEL", "ERROR" if verbose else "CRITICAL")
        env.setdefault("PREFECT_RESULTS_LOCAL_STORAGE_PATH", str(home_path / "storage"))
        env.setdefault("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS", str(STARTUP_TIMEOUT_S))
        _RUNTIME = PrefectRuntime(home=home_path, api_url=env.get("PREFECT_API_URL") or None,
                                  local=False, log_path=None)
    rt = _RUNTIME
    if start_server and rt.home is not None and not rt.api_url and "prefect" not in sys.modules:
        log_path = rt.home / "server.log"
        url = _start_local_server(log_path)
        env["PREFECT_API_URL"] = url
        _RUNTIME = PrefectRuntime(home=rt.home, api_url=url, local=True, log_path=log_path)
    return _RUNTIME


def has_database(environ: Mapping[str, str] | None = None) -> bool:
    """True when the Prefect home that :func:`configure` would choose already holds a database.

    A first start in a folder runs the database migrations, the longest part of it.

    Examples
    --------
    >>> has_database({"PREFECT_HOME": "no/such/folder"})
    False
    """
    environ = os.environ if environ is None else environ
    home = Path(environ.get("PREFECT_HOME", DEFAULT_HOME))
    return (home / "prefect.db").is_file()


#: The file beside Prefect's database naming the Prefect version that last brought it up to
#: date (written once that server answered): with it, later starts skip the migration check.
MIGRATED_MARKER = "migrated-by-prefect"
#: The settings that put Prefect's database elsewhere than ``PREFECT_HOME/prefect.db``.
_DATABASE_URL_SETTINGS = ("PREFECT_API_DATABASE_CONNECTION_URL", "PREFECT_SERVER_DATABASE_CONNECTION_URL")


def _prefect_version() -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("prefect")
    except PackageNotFoundError:
        return None


def is_migrated(home: str | os.PathLike, environ: Mapping[str, str] | None = None) -> bool:
    """True when ``home``'s database was brought up to date by the installed Prefect.

    That is: the database is ``home/prefect.db`` (no setting names another), it exists, and
    :data:`MIGRATED_MARKER` beside it names the installed Prefect version. Then the local
    server can skip its migration check at start (``PREFECT_API_DATABASE_MIGRATE_ON_START``);
    any other case (a new Prefect, a removed database) migrates as before.

    Examples
    --------
    >>> import tempfile
    >>> home = Path(tempfile.mkdtemp())
    >>> is_migrated(home, {})
    False
    >>> _ = (home / "prefect.db").write_bytes(b"")
    >>> mark_migrated(home)
    True
    >>> is_migrated(home, {}), is_migrated(home, {"PREFECT_API_DATABASE_CONNECTION_URL": "sqlite:///x"})
    (True, False)
    """
    environ = os.environ if environ is None else environ
    if any(environ.get(name) for name in _DATABASE_URL_SETTINGS):
        return False
    home = Path(home)
    version = _prefect_version()
    try:
        recorded = (home / MIGRATED_MARKER).read_text(encoding="utf-8").strip()
    except OSError:
        return False
    return version is not None and recorded == version and (home / "prefect.db").is_file()


def mark_migrated(home: str | os.PathLike) -> bool:
    """Record that ``home``'s database is up to date for the installed Prefect; True if written.

    Called once a local server that ran its migrations answers (:func:`start_api`).
    """
    version = _prefect_version()
    if version is None or not (Path(home) / "prefect.db").is_file():
        return False
    from formats.durable import write_text

    write_text(Path(home) / MIGRATED_MARKER, version + "\n")
    return True


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _start_local_server(log_path: Path) -> str:
    """Start Prefect's API server (:mod:`flows.localserver`) in the background; return its URL."""
    global _SERVER
    port = _free_port()
    command = [sys.executable, "-m", "flows.localserver", "--parent", str(os.getpid()),
               "--port", str(port)]
    # No UI, only the services of an ephemeral server; no registration of Prefect's block
    # types (rtiflow stores no blocks; it is a few seconds of the first start); no migration
    # check when this Prefect already migrated the database (alembic's import and its look at
    # the schema: about half a second of every start on a busy two-core machine).
    global _MIGRATING
    skip = {"PREFECT_API_DATABASE_MIGRATE_ON_START": "false"} if is_migrated(log_path.parent) else {}
    env = {"PREFECT_API_BLOCKS_REGISTER_ON_START": "false", **skip, **os.environ, "PREFECT_UI_ENABLED": "0",
           "PREFECT__SERVER_EPHEMERAL": "1", "PREFECT__SERVER_FINAL": "1"}
    env.pop("PREFECT_API_URL", None)
    _MIGRATING = env.get("PREFECT_API_DATABASE_MIGRATE_ON_START", "true").lower() not in ("false", "0")
    log = open(log_path, "ab")  # noqa: SIM115 - the child writes to it until it stops
    _SERVER = subprocess.Popen(command, env=env, stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                               start_new_session=True)
    log.close()
    atexit.register(_stop_local_server)
    return f"http://127.0.0.1:{port}/api"


def _stop_local_server() -> None:
    global _SERVER
    server, _SERVER = _SERVER, None
    if server is None or server.poll() is not None:
        return
    server.terminate()
    try:
        server.wait(timeout=10)
    except subprocess.TimeoutExpired:
        server.kill()
        server.wait()


def shutdown() -> float:
    """Finish Prefect's work in this process and stop rtiflow's local server; return the seconds.

    Prefect's log and event workers send what they still hold to the API, then the local
    server (if this process started one) is stopped. At exit both happen anyway; a command
    calls this after its last flow so that the time it reports includes them. Calling it again,
    or with no Prefect loaded, does nothing.

    Examples
    --------
    >>> seconds = shutdown()  # nothing to finish here
    >>> seconds < 1
    True
    """
    started = time.perf_counter()
    if "prefect" in sys.modules:
        from prefect.events.worker import EventsWorker
        from prefect.logging.handlers import APILogWorker

        APILogWorker.drain_all(timeout=SHUTDOWN_TIMEOUT_S, at_exit=False)
        EventsWorker.drain_all(timeout=SHUTDOWN_TIMEOUT_S, at_exit=False)
    _stop_local_server()
    return time.perf_counter() - started


def _wait_for_local_server(url: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while True:
        if _SERVER is not None and _SERVER.poll() is not None:
            log = _RUNTIME.log_path if _RUNTIME else None
            raise PrefectError(f"the local Prefect server stopped at start-up (exit code "
                               f"{_SERVER.returncode}); see {log}")
        try:
            with urllib.request.urlopen(f"{url}/health", timeout=2) as reply:
                if reply.status == 200:
                    return
        except (urllib.error.URLError, ConnectionError, TimeoutError, OSError):
            pass
        if time.monotonic() > deadline:
            raise PrefectError(f"the local Prefect server did not answer within {timeout_s:g} s; "
                               f"see {_RUNTIME.log_path if _RUNTIME else 'its log'}")
        time.sleep(HEALTH_POLL_S)


def is_ephemeral() -> bool:
    """True when this process talks to a temporary local API (no Prefect server was named).

    That is the case for rtiflow's local server and for ``prefect_test_harness``; schedules
    need a real server.
    """
    if _RUNTIME is not None and _RUNTIME.local:
        return True
    if _RUNTIME is not None and _RUNTIME.home is not None and _RUNTIME.api_url:
        return False
    from prefect.server.api.server import SubprocessASGIServer
    from prefect.settings import PREFECT_API_URL

    local = SubprocessASGIServer._instances.get(None)
    url = PREFECT_API_URL.value()
    return not url or (local is not None and local.running and url == local.api_url)


def export_api_url() -> str | None:
    """Put the URL of the running API into ``os.environ`` for child processes; return it.

    Dask workers and subprocesses inherit the environment, not Prefect's settings; without the
    URL each would start a server of its own. Needed where Prefect's own ephemeral server or
    test harness runs (rtiflow's local server sets the variable when it starts).
    """
    from prefect.settings import PREFECT_API_URL

    url = PREFECT_API_URL.value()
    if not url:
        from prefect.server.api.server import SubprocessASGIServer

        local = SubprocessASGIServer._instances.get(None)
        url = local.api_url if local is not None and local.running else None
    if url:
        os.environ["PREFECT_API_URL"] = url
    return url


def start_api(*, timeout_s: float = STARTUP_TIMEOUT_S, prepare: Callable[[], object] | None = None) -> float:
    """Wait until the API answers (starting Prefect's ephemeral one if needed); return seconds.

    While rtiflow's local server boots (10-20 s: its own import of Prefect's server, the app,
    the database), this process imports Prefect's client and runs ``prepare`` (the command's
    flow modules, :data:`flows.launch.PRELOAD`): work the command needs anyway, done in the
    wait instead of after it. Also makes sure the ``dome`` concurrency limit exists before any
    flow needs it.

    Parameters
    ----------
    timeout_s : float
        Seconds the local server may take to answer, counted from the call.
    prepare : callable, optional
        Run once, before the wait (its result is ignored).

    Raises
    ------
    PrefectError
        The local server stopped or did not answer in ``timeout_s``, or no API answers.
    ValueError
        ``timeout_s`` is not positive.
    """
    if timeout_s <= 0:
        raise ValueError(f"timeout_s must be positive, got {timeout_s}")
    started = time.perf_counter()
    from prefect.client.orchestration import get_client

    if prepare is not None:
        prepare()
    local = _RUNTIME is not None and _RUNTIME.local and _RUNTIME.api_url
    if local:
        _wait_for_local_server(_RUNTIME.api_url, max(timeout_s - (time.perf_counter() - started), 1.0))
    try:
        with get_client(sync_client=True) as client:
            client.hello()
    except Exception as exc:  # httpx errors: say where, in one line
        from prefect.settings import PREFECT_API_URL

        where = PREFECT_API_URL.value() or "the ephemeral server"
        raise PrefectError(f"no Prefect API answers at {where}: {exc}") from None
    export_api_url()
    ensure_dome_limit()
    if local and _MIGRATING and _RUNTIME.home is not None:
        mark_migrated(_RUNTIME.home)  # the server that answers has migrated the database
    return time.perf_counter() - started


def ensure_dome_limit(name: str = DOME_LIMIT) -> None:
    """Create the global concurrency limit ``name`` with one slot if it does not exist.

    Prefect's ``concurrency()`` does not limit anything when the limit is missing; the flows
    acquire it with ``strict=True`` and call this first.
    """
    from prefect.client.orchestration import get_client

    with get_client(sync_client=True) as client:
        client.upsert_global_concurrency_limit_by_name(name, 1)
