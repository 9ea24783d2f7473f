"""Progress bars for the command line.

The libraries report progress through a plain callback ``progress(done, total)`` so that they
need no terminal code of their own; this module turns such callbacks into rich progress bars.

Examples
--------
>>> with progress_bar("encoding", disable=True) as report:
...     for i in range(3):
...         report(i + 1, 3)
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator


ProgressCallback = Callable[[int, int], None]


@contextlib.contextmanager
def progress_bar(description: str, *, disable: bool | None = None) -> Iterator[ProgressCallback]:
    """Show one progress bar on stderr while the block runs; yield its ``(done, total)`` callback.

    Parameters
    ----------
    description : str
        Text shown left of the bar.
    disable : bool, optional
        Hide the bar. By default it is hidden when stderr is not a terminal.
    """
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    if disable is None:
        disable = not sys.stderr.isatty()
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, disable=disable, transient=False) as bar:
        task = bar.add_task(description, total=None)

        def report(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        yield report
