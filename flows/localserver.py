"""Run Prefect's API server for one rtiflow process, and stop when that process is gone.

``python -m flows.localserver --parent PID --port PORT`` serves Prefect's API app (the same
``prefect.server.api.server:create_app`` that ``prefect server start`` runs, without the UI) on
127.0.0.1 with uvicorn. A watcher thread stops it gracefully as soon as the parent process is
gone — also when the parent was killed hard and had no chance to stop it — so no server is
ever left behind. :func:`flows.runtime.configure` starts it.
"""

from __future__ import annotations

import argparse
import os
import signal
import threading
import time


def watch_parent(parent: int, *, poll_s: float = 0.5) -> None:
    """Ask this process to stop (SIGTERM, then exit) once ``parent`` is no longer its parent."""
    while os.getppid() == parent:
        time.sleep(poll_s)
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(15)
    os._exit(0)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m flows.localserver")
    parser.add_argument("--parent", type=int, required=True, help="pid of the rtiflow process")
    parser.add_argument("--port", type=int, required=True, help="port on 127.0.0.1")
    args = parser.parse_args(argv)
    threading.Thread(target=watch_parent, args=(args.parent,), name="watch-parent", daemon=True).start()
    import uvicorn

    uvicorn.run("prefect.server.api.server:create_app", factory=True, host="127.0.0.1",
                port=args.port, log_level="error", lifespan="on")


if __name__ == "__main__":
    main()
