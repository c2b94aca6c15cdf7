"""The randomized task's bin: every reload refills it to a size drawn from the setting's range."""

from __future__ import annotations

import numpy as np

from hal.interfaces import BinReferee


class RangeReferee(BinReferee):
    """The backend's referee, refilling the bin to a size drawn from [low, high] on every reload.

    The runner reloads after every attempt, the last one too; with `attempt_limit` the reload after
    the last attempt is left out (settling 20-odd simulated harnesses that nobody picks from costs
    seconds a run).
    """

    def __init__(
        self, inner: BinReferee, low: int, high: int, rng: np.random.Generator, fills: list[int], attempt_limit: int = 0
    ):
        self._inner, self._low, self._high, self._rng = inner, low, high, rng
        self._attempt_limit = attempt_limit
        self.fills = fills  # every bin size so far, the first one included

    def objects_in_bin(self) -> int:
        return self._inner.objects_in_bin()

    def last_placed_count(self) -> int:
        return self._inner.last_placed_count()

    def reload_bin(self, n_objects: int) -> None:  # n_objects is the task's single size: the range replaces it
        if self._attempt_limit and len(self.fills) >= self._attempt_limit:
            return  # that was the last attempt: the run stops now
        n = int(self._rng.integers(self._low, self._high + 1))
        self.fills.append(n)
        self._inner.reload_bin(n)

    def __getattr__(self, name):  # a backend's own extras (the fake's hidden attempt records)
        return getattr(self._inner, name)
