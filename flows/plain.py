"""The capture session without Prefect: the library steps alone, in order.

This is the yardstick of the flows' overhead (``rtiflow demo --no-prefect`` and
``benchmarks/bench_demo.py``) and a fallback where no Prefect API can run. It does exactly
what :func:`flows.capture_flow.capture_session` does, minus the orchestration: no dome lock, no
retries, no hooks, no artifacts.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from flows import fingerprint as fp
from flows import steps
from flows.settings import CaptureSpec, PipelineSettings
from flows.summary import describe_session

__all__ = ["plain_capture_session"]


def plain_capture_session(captures, site, capture: CaptureSpec, settings: PipelineSettings, *,
                          session_id: str,
                          progress: Callable[[str, int, int], None] | None = None) -> dict:
    """Run capture → develop → lights → encode → evaluate → publish; return the summary."""
    times: dict[str, float] = {}

    def report(step: str):
        return None if progress is None else (lambda done, total: progress(step, done, total))

    def timed(name: str, call):
        start = time.perf_counter()
        result = call()
        times[name] = time.perf_counter() - start
        return result

    session = timed("capture", lambda: steps.capture_step(captures, capture, session_id=session_id,
                                                          progress=report("capture")))
    timed("develop", lambda: steps.develop_step(session, workers=settings.develop_workers,
                                                progress=report("develop")))
    if settings.lights == "profile":
        timed("lights", lambda: steps.profile_lights_step(session, settings.profile,
                                                          version=settings.profile_version))
    else:
        timed("lights", lambda: steps.calibrate_step(session, progress=report("calibrate")))
    bundle = timed("encode", lambda: steps.encode_step(session, settings, progress=report("encode")))
    quality = timed("evaluate", lambda: steps.evaluate_step(session, bundle, progress=report("evaluate")))

    def publish() -> dict:
        published = steps.publish_step(session, bundle, site, settings)
        fp.write_record(session, fp.make_record(session, settings, site_dir=site, published=published))
        return published

    published = timed("publish", publish)
    return describe_session(session, bundle=bundle, quality=quality, published=published, site=site,
                            timings=times, settings=settings)
