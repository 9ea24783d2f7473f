"""Choosing the task runner: threads in this process, a local Dask cluster, or a Dask scheduler.

The parallel steps of the flows (developing frames, encoding, ``process_pending`` over several
captures) go through the flow's task runner. By default that is Prefect's thread pool; with
``dask_workers=N`` a ``distributed.LocalCluster`` of N single-threaded worker processes is
started for the flow run and stopped after it; with ``dask_address="tcp://host:8786"`` the tasks
go to an existing Dask scheduler (``dask scheduler`` + ``dask worker`` on the machines, each with
rtiflow installed). Hardware steps never leave the flow's own process: they are called inline.

Dask worker processes find the Prefect API through ``PREFECT_API_URL`` in their environment,
which :func:`flows.runtime.start_api` exports for the ephemeral server.

Examples
--------
>>> describe_runner(RunnerChoice())
'threads (2)'
>>> describe_runner(RunnerChoice(dask_workers=3))
'Dask LocalCluster, 3 workers'
>>> describe_runner(RunnerChoice(dask_address="tcp://10.0.0.5:8786"))
'Dask scheduler tcp://10.0.0.5:8786'
>>> RunnerChoice(dask_workers=0)
Traceback (most recent call last):
...
flows.errors.SettingError: dask_workers: must be an integer >= 1, got 0
"""

from __future__ import annotations

import os
import re
from contextlib import contextmanager
from dataclasses import dataclass

from flows.errors import FlowsError, SettingError

__all__ = ["RunnerChoice", "describe_runner", "make_task_runner", "encode_executor", "capture_executor"]

_ADDRESS = re.compile(r"^(tcp|tls|ucx|inproc|ws|wss)://[^\s/]+$")


@dataclass(frozen=True)
class RunnerChoice:
    """Which task runner a flow run uses; checked on construction.

    Parameters
    ----------
    dask_address : str, optional
        Address of a running Dask scheduler, ``tcp://HOST:PORT``.
    dask_workers : int, optional
        Start a LocalCluster with this many single-threaded worker processes.
    threads : int
        Threads of the default thread-pool runner (no Dask).
    """

    dask_address: str | None = None
    dask_workers: int | None = None
    threads: int = 2

    def __post_init__(self) -> None:
        if self.dask_address is not None and self.dask_workers is not None:
            raise SettingError("dask_address", "give dask_address or dask_workers, not both")
        if self.dask_address is not None and not _ADDRESS.match(self.dask_address):
            raise SettingError("dask_address", f"must look like tcp://HOST:PORT, got {self.dask_address!r}")
        if self.dask_workers is not None and (
            isinstance(self.dask_workers, bool)
            or not isinstance(self.dask_workers, int)
            or self.dask_workers < 1
        ):
            raise SettingError("dask_workers", f"must be an integer >= 1, got {self.dask_workers!r}")
        if isinstance(self.threads, bool) or not isinstance(self.threads, int) or self.threads < 1:
            raise SettingError("threads", f"must be an integer >= 1, got {self.threads!r}")

    @property
    def uses_dask(self) -> bool:
        """True when the tasks run on Dask."""
        return self.dask_address is not None or self.dask_workers is not None


def describe_runner(choice: RunnerChoice) -> str:
    """Say in words where the parallel tasks of ``choice`` run."""
    if choice.dask_address:
        return f"Dask scheduler {choice.dask_address}"
    if choice.dask_workers:
        plural = "s" if choice.dask_workers > 1 else ""
        return f"Dask LocalCluster, {choice.dask_workers} worker{plural}"
    return f"threads ({choice.threads})"


def make_task_runner(choice: RunnerChoice):
    """Return a fresh Prefect task runner for ``choice`` (use with ``flow.with_options``).

    A LocalCluster uses worker processes (``processes=True``, one thread each, no dashboard), so
    the numerical libraries of the tasks do not share one interpreter lock.
    """
    if not choice.uses_dask:
        from prefect.task_runners import ThreadPoolTaskRunner

        return ThreadPoolTaskRunner(max_workers=choice.threads)
    try:
        from prefect_dask import DaskTaskRunner
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise FlowsError("Dask needs the prefect-dask package: pip install -e '.[dask]'") from exc
    if choice.dask_address:
        return DaskTaskRunner(address=choice.dask_address)
    return DaskTaskRunner(
        cluster_class="distributed.LocalCluster",
        cluster_kwargs={
            "n_workers": choice.dask_workers,
            "threads_per_worker": 1,
            "processes": True,
            "dashboard_address": None,
            "silence_logs": 50,
        },
    )


@contextmanager
def encode_executor(choice: RunnerChoice):
    """Yield a Dask client for one encode's bands (``rtiflow encode --dask-*``), or None for threads.

    ``dask_workers=N`` starts a LocalCluster of N single-threaded worker processes for the
    encode and stops it after; ``dask_address`` connects to a running scheduler, whose workers
    must see the encoder's temporary folder (``--tmp-dir`` on a shared file system).
    """
    if not choice.uses_dask:
        yield None
        return
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise FlowsError("Dask needs the distributed package: pip install -e '.[dask]'") from exc
    if choice.dask_address:
        with Client(choice.dask_address) as client:
            yield client
        return
    with LocalCluster(n_workers=choice.dask_workers, threads_per_worker=1, processes=True,
                      dashboard_address=None, silence_logs=50) as cluster, Client(cluster) as client:
        yield client


#: Captures of at least this many megapixels spread their bands over the batch's Dask cluster.
DISTRIBUTE_MEGAPIXELS = 24.0
#: Environment variable that sets another threshold (megapixels; the workers inherit it).
DISTRIBUTE_ENV = "RTIFLOW_DISTRIBUTE_MP"


def distribute_megapixels() -> float:
    """The capture size from which a batch on Dask spreads one capture's bands (``RTIFLOW_DISTRIBUTE_MP``).

    Examples
    --------
    >>> distribute_megapixels() == DISTRIBUTE_MEGAPIXELS or "RTIFLOW_DISTRIBUTE_MP" in os.environ
    True
    """
    text = os.environ.get(DISTRIBUTE_ENV, "").strip()
    try:
        return float(text) if text else DISTRIBUTE_MEGAPIXELS
    except ValueError:
        raise SettingError(DISTRIBUTE_ENV, f"must be a number of megapixels, got {text!r}") from None


@contextmanager
def capture_executor(pixels: int, threshold_megapixels: float | None = None):
    """Inside a Dask worker, a client of its cluster for a capture of ``pixels`` above the threshold.

    A batch run on Dask encodes each capture as one task; a capture above ``threshold_megapixels``
    spreads its own bands over the same cluster (``distributed.worker_client``: the task gives its
    worker slot back while it waits). Outside Dask, or for smaller captures, yields None.
    """
    worker = None
    threshold = distribute_megapixels() if threshold_megapixels is None else threshold_megapixels
    if pixels >= threshold * 1e6:
        try:
            from distributed import get_worker

            worker = get_worker()
        except (ImportError, ValueError):
            worker = None
    if worker is None:
        yield None
        return
    from distributed import worker_client

    with worker_client() as client:
        yield client
