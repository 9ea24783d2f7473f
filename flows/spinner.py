"""A one-line "working on it" indicator for the waits the command line cannot shorten.

On a terminal the line turns (``⠋ starting Prefect's local API… 3 s``) until :meth:`Spinner.stop`
replaces it with its final words; anywhere else (a pipe, a log file, a test) the text is
written once, as a plain line, and the final words as another. Nothing is drawn after
:meth:`Spinner.stop`, so a progress display may follow at once.

Examples
--------
>>> import io
>>> out = io.StringIO()
>>> spinner = Spinner("rtiflow demo: starting Prefect's local API…", stream=out).start()
>>> spinner.stop("rtiflow demo: Prefect's local API is up")
>>> print(out.getvalue(), end="")
rtiflow demo: starting Prefect's local API…
rtiflow demo: Prefect's local API is up
"""

from __future__ import annotations

import sys
import threading
import time
from typing import TextIO

__all__ = ["Spinner"]

_FRAMES = "⠋⠙⠹⠸⠼⠴⠦⠧⠇⠏"


class Spinner:
    """Show ``text`` at once, turning on a terminal, until :meth:`stop`.

    Parameters
    ----------
    text : str
        What is being waited for, e.g. ``"rtiflow demo: starting Prefect's local API…"``.
    stream : file, optional
        Where to write (default: ``sys.stderr``). A stream that is not a terminal gets plain lines.
    interval_s : float
        Seconds between two frames on a terminal.
    """

    def __init__(self, text: str, *, stream: TextIO | None = None, interval_s: float = 0.1):
        self.text = text
        self.stream = sys.stderr if stream is None else stream
        self.interval_s = interval_s
        self._stopped = threading.Event()
        self._thread: threading.Thread | None = None
        self._started = 0.0
        isatty = getattr(self.stream, "isatty", None)
        self._terminal = bool(isatty and isatty())

    def start(self) -> Spinner:
        """Write the text now (and start turning on a terminal); return ``self``."""
        self._started = time.monotonic()
        if self._terminal:
            self._draw(0)
            self._thread = threading.Thread(target=self._turn, name="spinner", daemon=True)
            self._thread.start()
        else:
            print(self.text, file=self.stream, flush=True)
        return self

    def stop(self, final: str | None = None) -> None:
        """Stop turning, clear the line, and write ``final`` (if any) as a line of its own."""
        self._stopped.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
            self.stream.write("\r\033[2K")
        if final:
            print(final, file=self.stream, flush=True)
        else:
            self.stream.flush()

    def _turn(self) -> None:
        frame = 1
        while not self._stopped.wait(self.interval_s):
            self._draw(frame)
            frame += 1

    def _draw(self, frame: int) -> None:
        seconds = time.monotonic() - self._started
        self.stream.write(f"\r{_FRAMES[frame % len(_FRAMES)]} {self.text} {seconds:.0f} s")
        self.stream.flush()
