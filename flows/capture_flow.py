"""The capture session flow: dome → develop → lights → encode → evaluate → publish.

:func:`capture_session` is what runs in the lab (and what ``rtiflow demo`` runs on the simulated
dome): it takes the dome (one run at a time, :func:`flows.safety.dome_lock`), optionally waits
for the operator (``interactive``: the run pauses until the object is placed and the spheres are
checked), shoots the session, then runs the pipeline declared in :mod:`flows.pipeline` —
develops, finds the lights (from the spheres, or from the dome profile), encodes, measures,
publishes, and records the session's fingerprint so a later ``process_pending`` pass leaves it
alone. The run publishes a quality table, a link to the page and a summary as Prefect
artifacts, and returns the summary as a dict (JSON-ready).

Only the capture touches the dome, inline in the flow's own process; the other steps are
submitted to the flow's task runner (threads by default, Dask with ``flows.dask``). A failure or
crash of the run switches the dome off (``on_failure`` / ``on_crashed`` hooks). Running the flow
again with the same ``session_id`` resumes the capture at its first missing LED.

The flow object is made on first use (:mod:`flows.deferred`): importing this module does not
import Prefect.

Examples
--------
>>> session_folder("captures", "coin-17").as_posix()
'captures/coin-17'
"""

from pathlib import Path

from flows import pipeline
from flows.artifacts import create_run_artifacts
from flows.deferred import deferred, public_name
from flows.errors import OperatorStoppedError
from flows.operator import ask_operator
from flows.safety import dome_lock, switch_dome_off
from flows.settings import CaptureSpec, PipelineSettings, new_session_id
from flows.summary import describe_session, summary_markdown

__all__ = ["capture_session", "session_folder"]


def _run_name() -> str:
    from prefect.runtime import flow_run

    return f"capture-{flow_run.parameters.get('session_id') or 'new'}"


def _capture_session(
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

    Raises
    ------
    OperatorStoppedError
        The operator answered that the session may not start.
    DomeBusyError
        Another run held the dome longer than ``dome_wait_s``.
    """
    from prefect.runtime import flow_run

    from flows import tasks

    session_id = session_id or new_session_id()
    clock = pipeline.StepClock()
    with dome_lock(timeout_s=dome_wait_s):
        if interactive:
            with clock.step("operator"):
                check = ask_operator(key="setup", timeout_s=operator_timeout_s)
            if not check.ready:
                raise OperatorStoppedError(
                    f"session {session_id}: the operator stopped it before the capture "
                    f"(object placed: {check.object_placed}, spheres checked: {check.spheres_checked})"
                    + (f": {check.note}" if check.note else "")
                )
        with clock.step("capture"):
            session = tasks.capture_task(captures, capture, session_id)
    done = pipeline.run_tasks(pipeline.session_values(session, site, settings), timer=clock.step)
    summary = describe_session(session, bundle=done["bundle"], quality=done["quality"],
                               published=done["published"], site=site, timings=clock.times,
                               settings=settings)
    summary["library_s"] = {k: round(v, 3) for k, v in tasks.library_seconds(flow_run.id).items()}
    create_run_artifacts(session_id, quality_path=done["quality"], page=done["published"]["page"],
                         site_dir=site, summary_markdown=summary_markdown(summary))
    return summary


def _define() -> dict:
    from prefect import flow

    made = flow(
        name="capture-session",
        flow_run_name=_run_name,
        on_failure=[switch_dome_off],
        on_crashed=[switch_dome_off],
        validate_parameters=True,
    )(_capture_session)
    return {"capture_session": public_name(made, "capture_session")}


__getattr__ = deferred(globals(), ("capture_session",), _define)


def session_folder(captures, session_id: str) -> Path:
    """Where :func:`capture_session` puts the session ``session_id``."""
    return Path(captures) / session_id
