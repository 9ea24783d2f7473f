"""The capture session flow: dome → develop → lights → encode → evaluate → publish.

:func:`capture_session` is what runs in the lab (and what ``rtiflow demo`` runs on the simulated
dome): it takes the dome (one run at a time, :func:`flows.safety.dome_lock`), optionally waits
for the operator (``interactive``: the run pauses until the object is placed and the spheres are
checked), shoots the session, then develops, finds the lights (from the spheres, or from the
dome profile), encodes, measures and publishes, and records the session's fingerprint so a later
``process_pending`` pass leaves it alone. The run publishes a quality table, a link to the page
and a summary as Prefect artifacts, and returns the summary as a dict (JSON-ready).

Only the capture touches the dome, inline in the flow's own process; the other steps are
submitted to the flow's task runner (threads by default, Dask with ``flows.dask``). A failure or
crash of the run switches the dome off (``on_failure`` / ``on_crashed`` hooks). Running the flow
again with the same ``session_id`` resumes the capture at its first missing LED.
"""

import contextlib
import time
from pathlib import Path

from flows.runtime import configure

configure()
from prefect import flow  # noqa: E402 - Prefect's settings must be prepared first
from prefect.runtime import flow_run as current_run  # noqa: E402

from dome.errors import CaptureError  # noqa: E402
from flows import tasks  # noqa: E402
from flows.artifacts import create_run_artifacts  # noqa: E402
from flows.operator import ask_operator  # noqa: E402
from flows.safety import dome_lock, switch_dome_off  # noqa: E402
from flows.settings import CaptureSpec, PipelineSettings, new_session_id  # noqa: E402
from flows.summary import describe_session, summary_markdown  # noqa: E402

__all__ = ["capture_session", "lights_future", "session_folder"]


def _run_name() -> str:
    return f"capture-{current_run.parameters.get('session_id') or 'new'}"


class _Clock:
    """Wall time of each step of the run, in order."""

    def __init__(self) -> None:
        self.times: dict[str, float] = {}

    @contextlib.contextmanager
    def step(self, name: str):
        started = time.perf_counter()
        try:
            yield
        finally:
            self.times[name] = time.perf_counter() - started


def lights_future(session, settings: PipelineSettings, *, wait_for=None):
    """Submit the lights step the settings ask for (spheres or profile); return its future."""
    if settings.lights == "profile":
        return tasks.profile_lights_task.submit(session, settings.profile, settings.profile_version,
                                                wait_for=wait_for)
    return tasks.calibrate_task.submit(session, wait_for=wait_for)


@flow(
    name="capture-session",
    flow_run_name=_run_name,
    on_failure=[switch_dome_off],
    on_crashed=[switch_dome_off],
    validate_parameters=True,
)
def capture_session(
    captures: str,
    site: str,
    capture: CaptureSpec = CaptureSpec(),  # noqa: B008 - pydantic model, immutable use
    settings: PipelineSettings = PipelineSettings(),  # noqa: B008
    session_id: str | None = None,
    interactive: bool = False,
    operator_timeout_s: int = 3600,
    dome_wait_s: float | None = 600.0,
) -> dict:
    """Run a whole capture session and publish it; return the run's summary.

    Parameters
    ----------
    captures : str
        Folder of the session folders.
    site : str
        Site folder the page is published into.
    capture : CaptureSpec
        What to shoot, on which dome (simulated by default).
    settings : PipelineSettings
        How to process it.
    session_id : str, optional
        Folder name of the session; an existing one is resumed. Default: the clock.
    interactive : bool
        Pause for the operator (object placed, spheres checked) before the lights go on.
    operator_timeout_s : int
        How long the pause waits.
    dome_wait_s : float, optional
        How long to wait for another run to release the dome (None: as long as it takes).
    """
    session_id = session_id or new_session_id()
    clock = _Clock()
    with dome_lock(timeout_s=dome_wait_s):
        if interactive:
            with clock.step("operator"):
                check = ask_operator(key="setup", timeout_s=operator_timeout_s)
            if not check.ready:
                raise CaptureError(
                    f"session {session_id}: the operator stopped it before the capture "
                    f"(object placed: {check.object_placed}, spheres checked: {check.spheres_checked})"
                    + (f": {check.note}" if check.note else "")
                )
        with clock.step("capture"):
            session = tasks.capture_task(captures, capture, session_id)
    with clock.step("develop"):
        tasks.develop_task.submit(session, settings.develop_workers).result()
    with clock.step("lights"):
        lights_future(session, settings).result()
    with clock.step("encode"):
        bundle = tasks.encode_task.submit(session, settings).result()
    with clock.step("evaluate"):
        quality = tasks.evaluate_task.submit(session, bundle).result()
    with clock.step("publish"):
        published = tasks.publish_task(session, bundle, site, settings)
        tasks.record_task(session, settings, site, published)
    summary = describe_session(session, bundle=bundle, quality=quality, published=published,
                               site=site, timings=clock.times, settings=settings)
    summary["library_s"] = {k: round(v, 3) for k, v in tasks.library_seconds(current_run.id).items()}
    create_run_artifacts(session_id, quality_path=quality, page=published["page"], site_dir=site,
                         summary_markdown=summary_markdown(summary))
    return summary


def session_folder(captures, session_id: str) -> Path:
    """Where :func:`capture_session` puts the session ``session_id``."""
    return Path(captures) / session_id
