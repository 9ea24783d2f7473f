"""The pipeline after the capture, declared once: develop → lights → encode → evaluate → publish → record.

:data:`STEPS` lists the steps in order. Each :class:`Step` names the plain function of
:mod:`flows.steps` that does the work, the Prefect task of :mod:`flows.tasks` that wraps it, the
values it reads (the session folder, the site, the settings, or what an earlier step returned)
and the value it returns. The lights come from the spheres or from the dome profile: two steps
named ``lights``, of which the settings choose one (:func:`steps_for`).

Three walkers run the declaration, so the order is written nowhere else:

- :func:`run_plain` calls the plain functions, without Prefect (``rtiflow demo --no-prefect``);
- :func:`run_tasks` runs the Prefect tasks one after the other, each awaited, as the capture
  session and the recalibration of one capture do (the capture itself stays inline in the
  capture flow, under the dome lock);
- :func:`submit_tasks` submits the whole chain of tasks at once and returns their futures, as
  the batch flow does for many captures side by side.

Importing this module does not import Prefect: tasks are named, and looked up in
:mod:`flows.tasks` only by the Prefect walkers.

Examples
--------
>>> from flows.settings import PipelineSettings
>>> [step.name for step in steps_for(PipelineSettings())]
['develop', 'lights', 'encode', 'evaluate', 'publish', 'record']
>>> [step.task for step in steps_for(PipelineSettings(lights="profile", profile="dome.json"))][:2]
['develop_task', 'profile_lights_task']
>>> values = {"session": "caps/s1", "settings": PipelineSettings(develop_workers=3)}
>>> STEPS[0].arguments(values)
(('caps/s1',), {'workers': 3})
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from flows import steps
from flows.settings import PipelineSettings

__all__ = [
    "STEPS",
    "Step",
    "StepClock",
    "run_plain",
    "run_tasks",
    "session_values",
    "steps_for",
    "submit_tasks",
]

Values = dict[str, Any]
Timer = Callable[[str], contextlib.AbstractContextManager]


def _always(settings: PipelineSettings) -> bool:
    return True


@dataclass(frozen=True)
class Step:
    """One step of the pipeline: what runs it, what it reads, what it returns.

    Attributes
    ----------
    name : str
        The step's name: the key of the batch flow's chain of futures.
    function : callable
        The plain function of :mod:`flows.steps` (no Prefect).
    task : str
        The attribute of :mod:`flows.tasks` holding the Prefect task that wraps ``function``
        (same parameters, less ``progress``).
    reads : tuple of str
        Values passed positionally, by name: ``session``, ``site``, ``settings`` or the
        ``output`` of an earlier step.
    keywords : tuple of str
        Values passed by keyword under their own name, when the walk has them (``spheres``
        given by hand, a batch's ``fingerprint``).
    options : callable
        ``options(settings) -> dict`` of keyword arguments taken from the settings.
    output : str or None
        Name under which later steps read what this one returns.
    when : callable
        ``when(settings) -> bool``: whether the step runs with these settings.
    clock : str or None
        The key of the run's timings this step counts under (default: ``name``).
    progress : str or None
        The progress bar the plain function reports to (None: it reports nothing).
    inline : bool
        The one-capture walk (:func:`run_tasks`) calls this task in the flow's own process
        instead of submitting it to the task runner (publishing writes the site).
    """

    name: str
    function: Callable
    task: str
    reads: tuple[str, ...] = ("session",)
    keywords: tuple[str, ...] = ()
    options: Callable[[PipelineSettings], dict] = field(default=lambda settings: {})
    output: str | None = None
    when: Callable[[PipelineSettings], bool] = _always
    clock: str | None = None
    progress: str | None = None
    inline: bool = False

    @property
    def timing(self) -> str:
        """The key of the run's timings this step counts under."""
        return self.clock or self.name

    def arguments(self, values: Mapping[str, Any]) -> tuple[tuple, dict]:
        """The positional and keyword arguments of the step (and of its task) from ``values``."""
        args = tuple(values[name] for name in self.reads)
        kwargs = {name: values[name] for name in self.keywords if name in values}
        kwargs.update(self.options(values["settings"]))
        return args, kwargs

    def call(self, values: Mapping[str, Any], progress: Callable[[int, int], None] | None = None):
        """Run the plain function of :mod:`flows.steps`; return what it returns."""
        args, kwargs = self.arguments(values)
        if self.progress is not None:
            kwargs["progress"] = progress
        return self.function(*args, **kwargs)

    def prefect_task(self):
        """The Prefect task of the step (importing Prefect on first use)."""
        from flows import tasks

        return getattr(tasks, self.task)

    def run_task(self, values: Mapping[str, Any]):
        """Run the Prefect task and wait for its result: inline, or through the task runner."""
        args, kwargs = self.arguments(values)
        task = self.prefect_task()
        if self.inline:
            return task(*args, **kwargs)
        return task.submit(*args, **kwargs).result()

    def submit_task(self, values: Mapping[str, Any], *, wait_for=None):
        """Submit the Prefect task to the flow's task runner; return its future."""
        args, kwargs = self.arguments(values)
        return self.prefect_task().submit(*args, wait_for=wait_for, **kwargs)


def _spheres(settings: PipelineSettings) -> bool:
    return settings.lights != "profile"


def _profile(settings: PipelineSettings) -> bool:
    return settings.lights == "profile"


#: The pipeline after the capture, in order.
STEPS: tuple[Step, ...] = (
    Step("develop", steps.develop_step, "develop_task",
         options=lambda settings: {"workers": settings.develop_workers}, progress="develop"),
    Step("lights", steps.calibrate_step, "calibrate_task", keywords=("spheres",), output="lights",
         when=_spheres, progress="calibrate"),
    Step("lights", steps.profile_lights_step, "profile_lights_task", output="lights", when=_profile,
         options=lambda settings: {"profile": settings.profile, "version": settings.profile_version}),
    Step("encode", steps.encode_step, "encode_task", reads=("session", "settings"), output="bundle",
         progress="encode"),
    Step("evaluate", steps.evaluate_step, "evaluate_task", reads=("session", "bundle"), output="quality",
         progress="evaluate"),
    Step("publish", steps.publish_step, "publish_task", reads=("session", "bundle", "site", "settings"),
         output="published", inline=True),
    Step("record", steps.record_step, "record_task", reads=("session", "settings", "site", "published"),
         keywords=("fingerprint",), output="record", clock="publish", inline=True),
)


def steps_for(settings: PipelineSettings) -> list[Step]:
    """The steps that run with ``settings``, in order (one ``lights`` step of the two)."""
    return [step for step in STEPS if step.when(settings)]


def session_values(session, site, settings: PipelineSettings, **more) -> Values:
    """The values a walk starts from: ``session``, ``site``, ``settings`` and ``more``.

    ``more`` may hold ``spheres`` (given by hand) and ``fingerprint`` (computed before the
    work). The walkers add each step's ``output``.
    """
    return {"session": session, "site": site, "settings": settings, **more}


class StepClock:
    """Wall time of each step of a run, in the order they started; repeated names add up.

    Examples
    --------
    >>> clock = StepClock()
    >>> with clock.step("publish"):
    ...     pass
    >>> with clock.step("publish"):
    ...     pass
    >>> list(clock.times), clock.times["publish"] >= 0
    (['publish'], True)
    """

    def __init__(self) -> None:
        self.times: dict[str, float] = {}

    @contextlib.contextmanager
    def step(self, name: str) -> Iterator[None]:
        """Time the block under ``name``."""
        started = time.perf_counter()
        try:
            yield
        finally:
            self.times[name] = self.times.get(name, 0.0) + time.perf_counter() - started


def _untimed(name: str) -> contextlib.AbstractContextManager:
    return contextlib.nullcontext()


def run_plain(values: Values, *, progress: Callable[[str, int, int], None] | None = None,
              timer: Timer | None = None) -> Values:
    """Run the steps as plain functions, without Prefect; return ``values`` with their outputs.

    Parameters
    ----------
    values : dict
        From :func:`session_values`.
    progress : callable(step, done, total), optional
        Receives the progress of the steps that report it.
    timer : callable, optional
        ``timer(name)`` -> context manager timing each step (e.g. :meth:`StepClock.step`).
    """
    timer = timer or _untimed
    for step in steps_for(values["settings"]):
        report = None
        if progress is not None and step.progress is not None:
            report = (lambda label: lambda done, total: progress(label, done, total))(step.progress)
        with timer(step.timing):
            result = step.call(values, report)
        if step.output:
            values[step.output] = result
    return values


def run_tasks(values: Values, *, timer: Timer | None = None, skip: tuple[str, ...] = ()) -> Values:
    """Run the steps as Prefect tasks, one after the other (inside a flow); return ``values``.

    Each task is awaited before the next starts; the ``inline`` ones run in the flow's own
    process, the others on the flow's task runner.

    Parameters
    ----------
    values : dict
        From :func:`session_values`.
    timer : callable, optional
        ``timer(name)`` -> context manager timing each step.
    skip : tuple of str
        Names of steps not to run (a recalibration keeps the developed frames).
    """
    timer = timer or _untimed
    for step in steps_for(values["settings"]):
        if step.name in skip:
            continue
        with timer(step.timing):
            result = step.run_task(values)
        if step.output:
            values[step.output] = result
    return values


def submit_tasks(values: Values) -> dict:
    """Submit the whole chain of Prefect tasks (inside a flow); return ``{step name: future}``.

    Each task waits for the one before it; a later step reads an earlier one's output as its
    future, so Prefect passes the result along. Nothing is awaited here.
    """
    values = dict(values)
    chain: dict = {}
    previous = None
    for step in steps_for(values["settings"]):
        future = step.submit_task(values, wait_for=[previous] if previous is not None else None)
        chain[step.name] = future
        if step.output:
            values[step.output] = future
        previous = future
    return chain
