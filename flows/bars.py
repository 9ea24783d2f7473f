"""One progress bar per pipeline step on the terminal, fed by ``(step, done, total)`` reports.

The flows' tasks report their progress through :func:`flows.tasks.set_progress_sink`;
:class:`StepBars` is such a sink: it adds a bar the first time a step reports and keeps the
finished bars on screen, so the operator sees the run go step by step. Hidden when stderr is
not a terminal.

Examples
--------
>>> with StepBars(disable=True) as bars:
...     bars("capture", 1, 4)
...     bars("capture", 4, 4)
...     bars.steps
['capture']
"""

from __future__ import annotations

import sys
import threading

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

__all__ = ["StepBars"]


class StepBars:
    """A rich progress display with a bar per step, usable as a progress sink."""

    def __init__(self, *, disable: bool | None = None) -> None:
        if disable is None:
            disable = not sys.stderr.isatty()
        columns = (TextColumn("{task.description:<10}"), BarColumn(), MofNCompleteColumn(),
                   TimeElapsedColumn())
        self._progress = Progress(*columns, disable=disable, transient=False)
        self._tasks: dict[str, int] = {}
        self._lock = threading.Lock()

    @property
    def steps(self) -> list[str]:
        """The steps that reported so far, in order."""
        return list(self._tasks)

    def __call__(self, step: str, done: int, total: int) -> None:
        with self._lock:
            if step not in self._tasks:
                self._tasks[step] = self._progress.add_task(step, total=total)
            self._progress.update(self._tasks[step], completed=done, total=total)

    def __enter__(self) -> StepBars:
        self._progress.start()
        return self

    def __exit__(self, *exc_info) -> None:
        self._progress.stop()
