"""The batch flow: process every finished capture that is not published, or not up to date.

:func:`process_pending` looks at each session folder of a captures folder
(:func:`flows.fingerprint.pending`): a finished capture (``session.json`` state ``complete``)
whose ``published.json`` is missing, or holds another fingerprint than its inputs and the
settings give now, goes through the pipeline of :mod:`flows.pipeline` (develop → lights →
encode → evaluate → publish → record). The captures are independent: their task chains are submitted together to the flow's task runner
(threads by default; a Dask cluster with :mod:`flows.dask`), so several run at once. One
capture that fails does not stop the others; the run fails at the end, naming each failure.

Run twice over the same folder, the second pass finds every capture up to date and does
nothing: that is what makes it safe to run on a schedule (``rtiflow batch --serve --cron``).

The flow objects are made on first use (:mod:`flows.deferred`): importing this module does not
import Prefect.

Examples
--------
>>> chain_error({})
''
"""

import time
from pathlib import Path

from flows import pipeline
from flows.artifacts import artifact_key
from flows.dask import RunnerChoice, make_task_runner
from flows.deferred import deferred, public_name
from flows.errors import BatchError
from flows.fingerprint import pending
from flows.settings import PipelineSettings

__all__ = ["BatchError", "chain_error", "process_pending", "scheduled_batch", "submit_pipeline"]


def submit_pipeline(session: str, site: str, settings: PipelineSettings, *,
                    fingerprint: str | None = None) -> dict:
    """Submit the processing chain of one finished capture; return ``{step: future}`` in order.

    The chain is :data:`flows.pipeline.STEPS` (:func:`flows.pipeline.submit_tasks`); call it
    inside a flow.
    """
    return pipeline.submit_tasks(pipeline.session_values(session, site, settings, fingerprint=fingerprint))


def chain_error(chain: dict) -> str:
    """The first failure of a chain, ``"<step>: <Error>: <message>"``, or ``""``."""
    for step, future in chain.items():
        try:
            future.result()
        except BaseException as exc:  # noqa: BLE001 - reported, not handled
            return f"{step}: {type(exc).__name__}: {exc}"
    return ""


def _process_pending(
    captures: str,
    site: str,
    settings: PipelineSettings = PipelineSettings(),  # noqa: B008 - pydantic model
    only: list[str] | None = None,
) -> dict:
    """Process the captures of ``captures`` that need it; return what happened.

    Parameters
    ----------
    captures : str
        Folder of session folders.
    site : str
        Site folder to publish into.
    settings : PipelineSettings
        How to process; part of each capture's fingerprint.
    only : list of str, optional
        Session ids to consider (default: all).

    Returns
    -------
    dict
        ``processed``: {session id: page}, ``up_to_date``: [ids], ``skipped``: {id: reason},
        ``seconds``: wall time of the pass.

    Raises
    ------
    BatchError
        One or more captures failed (the others are processed).
    """
    started = time.perf_counter()
    candidates = pending(captures, settings, site_dir=site)
    if only is not None:
        wanted = set(only)
        candidates = [c for c in candidates if c.session_dir.name in wanted]
    futures = {
        c.session_dir.name: submit_pipeline(str(c.session_dir), site, settings, fingerprint=c.fingerprint)
        for c in candidates
        if c.todo
    }
    processed, failed = {}, {}
    for name, chain in futures.items():
        error = chain_error(chain)
        if error:
            failed[name] = error
        else:
            processed[name] = str(Path(site) / name / "index.html")
    report = {
        "processed": processed,
        "up_to_date": [c.session_dir.name for c in candidates if c.reason == "up to date"],
        "skipped": {c.session_dir.name: c.reason for c in candidates if c.reason.startswith("skipped")},
        "failed": failed,
        "seconds": round(time.perf_counter() - started, 3),
    }
    _artifact(report, captures)
    if failed:
        lines = "; ".join(f"{name}: {error}" for name, error in failed.items())
        raise BatchError(f"{len(failed)} of {len(futures)} captures failed: {lines}")
    return report


def _artifact(report: dict, captures: str) -> None:
    from prefect.artifacts import create_table_artifact

    rows = [{"session": n, "result": "published", "detail": p} for n, p in report["processed"].items()]
    rows += [{"session": n, "result": "failed", "detail": e} for n, e in report["failed"].items()]
    rows += [{"session": n, "result": "up to date", "detail": ""} for n in report["up_to_date"]]
    rows += [{"session": n, "result": "skipped", "detail": r} for n, r in report["skipped"].items()]
    if rows:
        create_table_artifact(table=rows, key=artifact_key("batch", Path(captures).name),
                              description=f"process_pending over {captures}")


def _scheduled_batch(
    captures: str,
    site: str,
    settings: PipelineSettings = PipelineSettings(),  # noqa: B008 - pydantic model
    dask_address: str | None = None,
    dask_workers: int | None = None,
) -> dict:
    """The served deployment of ``rtiflow batch --serve``: one :func:`process_pending` pass.

    A served run loads its flow by name in a fresh process, so the task runner is chosen here,
    from the parameters, for the ``process_pending`` subflow.
    """
    choice = RunnerChoice(dask_address=dask_address, dask_workers=dask_workers)
    subflow = __getattr__("process_pending")  # this module's deferred flow
    return subflow.with_options(task_runner=make_task_runner(choice))(captures, site, settings)


def _define() -> dict:
    from prefect import flow

    return {
        "process_pending": public_name(flow(name="process-pending", validate_parameters=True)(_process_pending),
                                       "process_pending"),
        "scheduled_batch": public_name(flow(name="rtiflow-batch", validate_parameters=True)(_scheduled_batch),
                                       "scheduled_batch"),
    }


__getattr__ = deferred(globals(), ("process_pending", "scheduled_batch"), _define)
