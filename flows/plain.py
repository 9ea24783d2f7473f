"""The capture session without Prefect: the library steps alone, in order.

This is the yardstick of the flows' overhead (``rtiflow demo --no-prefect`` and
``benchmarks/bench_demo.py``) and a fallback where no Prefect API can run. It does exactly
what :func:`flows.capture_flow.capture_session` does, minus the orchestration: no dome lock, no
retries, no hooks, no artifacts. The steps after the capture are those of
:data:`flows.pipeline.STEPS`, run by :func:`flows.pipeline.run_plain`. Nothing here imports
Prefect.
"""

from __future__ import annotations

from collections.abc import Callable

from flows import pipeline, steps
from flows.settings import CaptureSpec, PipelineSettings
from flows.summary import describe_session

__all__ = ["plain_capture_session"]


def plain_capture_session(captures, site, capture: CaptureSpec, settings: PipelineSettings, *,
                          session_id: str,
                          progress: Callable[[str, int, int], None] | None = None) -> dict:
    """Run capture → develop → lights → encode → evaluate → publish → record; return the summary.

    Parameters
    ----------
    captures : path-like
        Folder of the session folders.
    site : path-like
        Site folder the page is published into.
    capture : CaptureSpec
        What to shoot.
    settings : PipelineSettings
        How to process it.
    session_id : str
        Folder name of the session (an existing one is resumed).
    progress : callable(step, done, total), optional
        Receives the progress of the steps.

    Returns
    -------
    dict
        The summary of :func:`flows.summary.describe_session`, with the wall time of each step
        under ``timings`` (``capture``, ``develop``, ``lights``, ``encode``, ``evaluate``,
        ``publish``).
    """
    clock = pipeline.StepClock()
    report = None if progress is None else (lambda done, total: progress("capture", done, total))
    with clock.step("capture"):
        session = steps.capture_step(captures, capture, session_id=session_id, progress=report)
    done = pipeline.run_plain(pipeline.session_values(session, site, settings), progress=progress,
                              timer=clock.step)
    return describe_session(session, bundle=done["bundle"], quality=done["quality"],
                            published=done["published"], site=site, timings=clock.times,
                            settings=settings)
