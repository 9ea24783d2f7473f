"""Keeping the dome's link alive during a capture: journaled commands, keepalives, recovery.

:class:`LinkRecovery` is the part of :class:`dome.sequencer.CaptureSequencer` that talks to
the link rather than to the LEDs: every command and reply goes to the journal, the hot-folder
waits ping the dome often enough for its watchdog, and a link error (timeout, reset banner,
disconnect) makes the driver recover — handshake, reopen the port, all LEDs off — up to
``max_recoveries`` times, each journaled. A fault on a keepalive PING is recovered where it
happens (and the LED being shot switched on again), and so is one that strikes the recovery's
own commands. A dome that stays away longer than ``reconnect_timeout_s`` ends the run
(resumable).

It is a mixin: the host sets ``dome`` (:class:`~dome.driver.Dome`), ``settings``
(:class:`~dome.settings.CaptureSettings`), ``counts`` and ``_journal``.

Examples
--------
>>> from types import SimpleNamespace
>>> from dome.settings import CaptureSettings
>>> class Host(LinkRecovery):
...     def __init__(self, watchdog_ms):
...         self.dome = SimpleNamespace(watchdog_ms=watchdog_ms)
...         self.settings = CaptureSettings(keepalive_s=1.0)
>>> Host(3000)._tick_every(), Host(600)._tick_every()  # ping at least 3 times per watchdog period
(1.0, 0.2)
>>> Host(3000)._guard(lambda: "done")
'done'
"""

from __future__ import annotations

import time

from collections.abc import Callable

from dome.errors import CaptureError, DomeConnectionError, DomeDisconnectedError

__all__ = ["LinkRecovery"]


class LinkRecovery:
    """Journaled exchanges, keepalive pings and link recovery for a capture run (a mixin)."""

    def _on_exchange(self, event: str, line: str) -> None:
        if self._journal is not None:
            self._journal.append("cmd", kind=event, line=line)

    def _tick_every(self) -> float:
        watchdog = self.dome.watchdog_ms or self.settings.watchdog_ms
        return max(0.05, min(self.settings.keepalive_s, watchdog / 3000))

    def _keepalive(self) -> None:
        """Feed the watchdog while waiting for the camera; a link error is recovered here.

        A keepalive PING is as exposed to a pulled cable or a reset as any other command: its
        error is recovered on the spot (and the LED being shot is switched on again), so a
        wait for the camera's file goes on instead of ending the run.
        """
        try:
            self.dome.ping()
        except DomeConnectionError as exc:
            self._recover(exc)
            self._restore_light()

    def _restore_light(self) -> None:
        """Switch the LED being shot on again after a recovery (which left every LED off)."""
        led = getattr(self, "_lit_led", None)
        if led is not None:
            self._guard(lambda: self.dome.led_on(led, level=self.settings.level))

    def _recover(self, exc: DomeConnectionError) -> None:
        """Bring the link back (handshake, reopen) and the dome to all-off.

        A dome that stays away longer than ``reconnect_timeout_s`` ends the run (resumable).
        """
        patience = self.settings.reconnect_timeout_s
        started = time.monotonic()
        while True:
            self.counts["recoveries"] += 1
            self._journal.append("link-error", error=type(exc).__name__, message=str(exc))
            if time.monotonic() - started > patience:
                # gone longer than the patience, whatever each try saw (a starved machine can
                # see timeouts where a quiet one sees the port vanish): final, as documented
                raise DomeDisconnectedError(f"{exc}; gave up after {patience:g} s") from exc
            if self.counts["recoveries"] > self.settings.max_recoveries:
                raise CaptureError(f"gave up after {self.settings.max_recoveries} link "
                                   f"recoveries: {exc}") from exc
            try:
                # a DomeDisconnectedError from here is final: the dome stayed away for
                # reconnect_timeout_s (Dome.recover reopens the port until then)
                info = self.dome.recover(timeout=self.settings.reconnect_timeout_s)
            except DomeDisconnectedError:
                raise  # end the run (resumable)
            except DomeConnectionError as again:  # a new fault during the handshake: once more
                exc = again
                continue
            try:
                self.dome.all_off()
            except DomeConnectionError as again:  # any fault right after, a pulled cable too
                exc = again
                continue
            self._journal.append("link-recovered", model=info.model, resets=self.dome.resets)
            return

    def _guard(self, action: Callable[[], object], *, recover: bool = True):
        """Run one dome action, recovering from link errors until it succeeds.

        Every recovery counts against ``max_recoveries`` (:meth:`_recover` then ends the run),
        so a link that keeps failing cannot loop for ever.
        """
        while True:
            try:
                return action()
            except DomeConnectionError as exc:
                if not recover:
                    raise
                self._recover(exc)
