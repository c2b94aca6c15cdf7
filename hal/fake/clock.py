"""Simulated time: `sleep` advances it at once and lets the world and devices catch up."""

from __future__ import annotations

from typing import Protocol

from hal.interfaces import Clock


class TimeListener(Protocol):
    def next_event_s(self) -> float | None:
        """The next moment this listener must be told about (a motion ends, a gripper stops), or None."""

    def advance_to(self, now_s: float) -> None:
        """Bring the listener's state to `now_s`."""


class SimClock(Clock):
    """Seconds of simulated time. Listeners are advanced in order, stopping at each event they announce,
    so that a long sleep gives the same result as many short ones."""

    def __init__(self, start_s: float = 0.0):
        self._now_s = float(start_s)
        self._listeners: list[TimeListener] = []

    def add_listener(self, listener: TimeListener) -> None:
        self._listeners.append(listener)

    def now(self) -> float:
        return self._now_s

    def sleep(self, duration_s: float) -> None:
        target_s = self._now_s + max(0.0, float(duration_s))
        # each pass either reaches the target or an announced event; bounded so a listener that keeps
        # announcing "now" cannot hang the caller
        for _ in range(100_000):
            upcoming = (listener.next_event_s() for listener in self._listeners)
            events = [t for t in upcoming if t is not None and t > self._now_s]
            step_to = min([target_s, *events])
            self._now_s = step_to
            for listener in self._listeners:
                listener.advance_to(self._now_s)
            if step_to >= target_s:
                return
        self._now_s = target_s

    def advance(self, duration_s: float) -> None:
        self.sleep(duration_s)
