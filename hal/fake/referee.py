"""Ground truth of the fake bin, as an operator would report it, plus the hidden record of each attempt."""

from __future__ import annotations

from hal.fake.attempt import AttemptRecord
from hal.fake.bin import BinWorld
from hal.interfaces import BinReferee


class FakeReferee(BinReferee):
    def __init__(self, world: BinWorld):
        self._world = world

    def objects_in_bin(self) -> int:
        return self._world.objects_in_bin()

    def last_placed_count(self) -> int:
        return self._world.last_placed_count

    def reload_bin(self, n_objects: int) -> None:
        self._world.reload(n_objects)

    def last_attempt(self) -> AttemptRecord | None:
        """Hidden outcome record of the latest grasp (features, latent, when it came free, how it ended)."""
        return self._world.attempt

    def attempts(self) -> list[AttemptRecord]:
        return list(self._world.attempts)
