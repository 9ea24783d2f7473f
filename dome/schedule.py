"""Fault schedules that depend on the seed and the event, never on the order or speed of a run.

A simulated fault used to be the next draw of one random generator per received line, so one
extra keepalive PING on a slower machine shifted every later fault: the same ``--seed`` gave a
different run. :class:`FaultSchedule` draws each fault from a hash of the seed, the fault kind
and the *event* — what happened, in words the run can name the same way every time (``ON 3
255`` with LED 3 lit, its first try; the second shot taken with LED 5 lit) and how often that
event has happened before. The same seed therefore gives the same fault to the same event,
whatever else happened before it and however long it took.

Examples
--------
>>> a = FaultSchedule(7, {"drop-reply": 0.5, "garbage": 0.5})
>>> b = FaultSchedule(7, {"drop-reply": 0.5, "garbage": 0.5})
>>> events = ["ON 3 255|lit=|try=0", "SHUTTER 20|lit=3|try=0", "OFF 3|lit=3|try=0"]
>>> [a.draw(e) for e in events] == [b.draw(e) for e in reversed(events)][::-1]
True
>>> FaultSchedule(7, {"reset": 1.0}, limits={"reset": 1}).draws(["x", "y"])
['reset', None]
"""

from __future__ import annotations

import hashlib
import random
from collections.abc import Iterable, Mapping

__all__ = ["FaultSchedule", "uniform"]


def uniform(*parts: object) -> float:
    """Return a number in [0, 1) fixed by ``parts`` (the same in every process and run).

    Examples
    --------
    >>> uniform(1, "reset", "PING") == uniform(1, "reset", "PING") != uniform(2, "reset", "PING")
    True
    """
    text = "\x1f".join(str(p) for p in parts).encode("utf-8", "backslashreplace")
    return int.from_bytes(hashlib.blake2b(text, digest_size=8).digest(), "big") / 2.0**64


class FaultSchedule:
    """Which fault (if any) each event of a simulated run gets.

    Parameters
    ----------
    seed : int
        The run's seed.
    rates : mapping of str to float
        Probability of each fault kind per event; the first kind drawn wins, in this order.
    limits : mapping of str to int, optional
        At most this many faults of a kind (later draws of it give no fault).
    """

    def __init__(self, seed: int, rates: Mapping[str, float],
                 limits: Mapping[str, int] | None = None) -> None:
        for kind, rate in rates.items():
            if not 0 <= rate <= 1:
                raise ValueError(f"rates must be probabilities in [0, 1], got {kind!r}: {rate!r}")
        self.seed = int(seed)
        self.rates = dict(rates)
        self.limits = dict(limits or {})
        self.counts: dict[str, int] = {}
        self._seen: dict[str, int] = {}

    def draw(self, event: str) -> str | None:
        """Return the fault kind for the next occurrence of ``event``, or None."""
        n = self._seen.get(event, 0) + 1
        self._seen[event] = n
        for kind, rate in self.rates.items():
            if rate > 0 and uniform(self.seed, kind, event, n) < rate:
                if self.counts.get(kind, 0) < self.limits.get(kind, 10**9):
                    self.counts[kind] = self.counts.get(kind, 0) + 1
                    return kind
        return None

    def draws(self, events: Iterable[str]) -> list[str | None]:
        """Return :meth:`draw` of each event in turn."""
        return [self.draw(e) for e in events]

    def rng(self, event: str, kind: str) -> random.Random:
        """Return a generator for the details of a fault (its noise bytes), fixed by the event."""
        return random.Random(uniform(self.seed, kind, event, self._seen.get(event, 0), "detail"))
