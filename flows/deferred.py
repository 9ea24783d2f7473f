"""Prefect objects of a module, made when first used instead of when the module is imported.

Importing Prefect is itself a side effect: it creates its home folder (``~/.prefect`` unless
``PREFECT_HOME`` says otherwise) and reads its settings once and for all. So that importing any
rtiflow module has no side effect (docs/architecture.md, "No side effect at import") and the
command line can prepare Prefect first (:func:`flows.runtime.configure`), the modules that
define Prefect tasks and flows (:mod:`flows.tasks`, :mod:`flows.capture_flow`,
:mod:`flows.batch`, :mod:`flows.recalibrate`, :mod:`flows.operator`) write their functions as
plain module-level functions and make the Prefect objects in a ``define()`` function that runs
the first time one of them is looked up, through the module's ``__getattr__`` (PEP 562)::

    __getattr__ = deferred(globals(), ("process_pending",), _define)

``from flows.batch import process_pending`` and Prefect's own ``flows.batch.process_pending``
entrypoints both go through it.

Examples
--------
>>> made = []
>>> def define():
...     made.append("once")
...     return {"answer": 42}
>>> namespace = {"__name__": "example"}
>>> lookup = deferred(namespace, ("answer",), define)
>>> made
[]
>>> lookup("answer"), lookup("answer"), made
(42, 42, ['once'])
>>> lookup("question")
Traceback (most recent call last):
...
AttributeError: module 'example' has no attribute 'question'
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterable, MutableMapping

__all__ = ["deferred", "public_name"]


def deferred(namespace: MutableMapping, names: Iterable[str],
             define: Callable[[], dict]) -> Callable[[str], object]:
    """Return a module ``__getattr__`` that makes ``names`` with ``define()`` on first use.

    Parameters
    ----------
    namespace : mapping
        The module's ``globals()``; the made objects are stored there, so later lookups are
        plain attribute reads.
    names : iterable of str
        The attributes ``define`` makes (all of them at once).
    define : callable
        ``define() -> {name: object}``; imports Prefect and builds the objects. Runs at most
        once, under a lock (Prefect's worker threads may look names up together).

    Returns
    -------
    callable
        ``__getattr__(name)``: raises AttributeError for any other name.
    """
    wanted = frozenset(names)
    lock = threading.RLock()

    def __getattr__(name: str):
        if name not in wanted:
            raise AttributeError(f"module {namespace.get('__name__')!r} has no attribute {name!r}")
        with lock:
            if name not in namespace:
                made = define()
                missing = wanted - set(made)
                if missing:
                    raise AttributeError(f"{namespace.get('__name__')}: define() did not make "
                                         f"{', '.join(sorted(missing))}")
                namespace.update(made)
        return namespace[name]

    return __getattr__


def public_name(obj, name: str):
    """Give a Prefect task or flow the name it has in its module; return it.

    Prefect copies ``__name__`` from the wrapped function (here a private one) and names a
    served deployment's entrypoint ``<module>.<__name__>``, which must find the flow.

    Examples
    --------
    >>> def _hidden():
    ...     pass
    >>> public_name(_hidden, "shown").__name__
    'shown'
    """
    obj.__name__ = name
    obj.__qualname__ = name
    return obj
