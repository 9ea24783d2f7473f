"""Thin Prefect tasks: each loads by path, calls one step of :mod:`flows.steps`, returns paths.

Arguments and results are paths (strings) and small settings models, never arrays or handles,
so every task can run on a Dask worker and nothing big is pickled. Caching is off
(``NO_CACHE``): whether a capture needs work is decided by its fingerprint
(:mod:`flows.fingerprint`), not by Prefect's input hashes. Which task runs which step, in which
order, is declared in :mod:`flows.pipeline`.

Only the capture task talks to hardware. It retries, up to twice, when the dome's link failed
(:func:`flows.safety.retry_transient`); a retry resumes the session at its first missing LED.
Nothing else is retried: bad data does not get better by trying again.

The task bodies are the plain module-level functions below (so that a Dask worker finds them
by name); the Prefect ``Task`` objects (``capture_task``, ``develop_task``, ...) are made the
first time one is looked up (:mod:`flows.deferred`): importing this module does not import
Prefect.

Progress bars: the command line installs a sink with :func:`set_progress_sink`; tasks running
in this process report ``(step, done, total)`` to it (tasks on Dask workers report nothing).

Examples
--------
>>> seen = []
>>> old = set_progress_sink(lambda step, done, total: seen.append((step, done, total)))
>>> _progress("encode")(3, 9)
>>> _ = set_progress_sink(old)
>>> seen
[('encode', 3, 9)]
"""

import threading
import time
from collections.abc import Callable

from flows import steps
from flows.deferred import deferred, public_name
from flows.safety import retry_transient
from flows.settings import CaptureSpec, PipelineSettings

__all__ = [
    "TASKS",
    "calibrate_task",
    "capture_task",
    "develop_task",
    "encode_task",
    "evaluate_task",
    "library_seconds",
    "profile_lights_task",
    "profile_task",
    "publish_task",
    "record_task",
    "set_progress_sink",
]

ProgressSink = Callable[[str, int, int], None]
_SINK: list[ProgressSink | None] = [None]
_SINK_LOCK = threading.Lock()


def set_progress_sink(sink: ProgressSink | None) -> ProgressSink | None:
    """Install ``sink(step, done, total)`` for the tasks of this process; return the old one."""
    with _SINK_LOCK:
        old, _SINK[0] = _SINK[0], sink
    return old


_LIBRARY_S: dict[str, dict[str, float]] = {}


def library_seconds(flow_run_id) -> dict[str, float]:
    """Seconds spent inside the library steps by the tasks of a flow run, per step.

    Measured around the step call inside each task, in this process (tasks that ran on Dask
    workers are not counted): the flow's wall time minus these is Prefect's overhead.
    """
    return dict(_LIBRARY_S.get(str(flow_run_id), {}))


def _timed(step: str, call):
    from prefect.runtime import flow_run

    started = time.perf_counter()
    try:
        return call()
    finally:
        spent = time.perf_counter() - started
        with _SINK_LOCK:
            times = _LIBRARY_S.setdefault(str(flow_run.id), {})
            times[step] = times.get(step, 0.0) + spent


def _progress(step: str) -> Callable[[int, int], None] | None:
    sink = _SINK[0]
    if sink is None:
        return None
    return lambda done, total: sink(step, done, total)


# The task bodies. Each is wrapped into the Prefect task named in _define().

def _capture(captures: str, capture: CaptureSpec, session_id: str) -> str:
    """Shoot (or resume) ``captures/session_id``; return the session folder."""
    return str(_timed("capture", lambda: steps.capture_step(
        captures, capture, session_id=session_id, progress=_progress("capture"))))


def _develop(session_dir: str, workers: int = 2) -> str:
    """Develop the RAW frames; return the session folder."""
    _timed("develop", lambda: steps.develop_step(session_dir, workers=workers, progress=_progress("develop")))
    return str(session_dir)


def _calibrate(session_dir: str, spheres: list[tuple[float, float, float]] | None = None) -> str:
    """Light directions from the spheres (found, or given as (row, col, radius)); return ``lights.lp``."""
    return str(_timed("lights", lambda: steps.calibrate_step(
        session_dir, spheres=spheres, progress=_progress("calibrate"))))


def _profile_lights(session_dir: str, profile: str, version: int | None = None) -> str:
    """Light directions from a dome profile; return ``lights.lp``."""
    return str(_timed("lights", lambda: steps.profile_lights_step(session_dir, profile, version=version)))


def _new_profile_version(session_dir: str, profile: str, dome_diameter_mm: float | None = None) -> dict:
    """Calibrate a calibration capture into a new version of ``profile``; return its number."""
    return steps.profile_step(session_dir, profile, dome_diameter_mm=dome_diameter_mm,
                              progress=_progress("calibrate"))


def _encode(session_dir: str, settings: PipelineSettings) -> str:
    """Encode the developed frames; return the bundle folder."""
    return str(_timed("encode", lambda: steps.encode_step(session_dir, settings, progress=_progress("encode"))))


def _evaluate(session_dir: str, bundle_dir: str) -> str:
    """Measure the bundle against the frames; return ``quality.json``."""
    return str(_timed("evaluate", lambda: steps.evaluate_step(
        session_dir, bundle_dir, progress=_progress("evaluate"))))


def _publish(session_dir: str, bundle_dir: str, site_dir: str, settings: PipelineSettings) -> dict:
    """Publish the bundle into the site; return what was published."""
    return _timed("publish", lambda: steps.publish_step(session_dir, bundle_dir, site_dir, settings))


def _record(session_dir: str, settings: PipelineSettings, site_dir: str, published: dict,
            fingerprint: str | None = None) -> str:
    """Write ``published.json`` with the session's fingerprint; return its path.

    ``fingerprint`` is the one computed before the work (``process_pending``); by default it
    is computed now.
    """
    return str(_timed("publish", lambda: steps.record_step(session_dir, settings, site_dir, published,
                                                           fingerprint=fingerprint)))


#: The Prefect tasks of this module: attribute name -> (task name, body, extra task options).
TASKS = {
    "capture_task": ("capture", _capture, {"retries": 2, "retry_delay_seconds": 1,
                                           "retry_condition_fn": retry_transient}),
    "develop_task": ("develop", _develop, {}),
    "calibrate_task": ("calibrate", _calibrate, {}),
    "profile_lights_task": ("profile-lights", _profile_lights, {}),
    "profile_task": ("new-profile-version", _new_profile_version, {}),
    "encode_task": ("encode", _encode, {}),
    "evaluate_task": ("evaluate", _evaluate, {}),
    "publish_task": ("publish", _publish, {}),
    "record_task": ("record", _record, {}),
}


def _define() -> dict:
    from prefect import task
    from prefect.cache_policies import NO_CACHE

    return {
        attribute: public_name(task(name=name, cache_policy=NO_CACHE, persist_result=False, **options)(body),
                               attribute)
        for attribute, (name, body, options) in TASKS.items()
    }


__getattr__ = deferred(globals(), TASKS, _define)
