"""Ground truth of the simulated bin, judged from the physics, plus the record of each attempt."""

from __future__ import annotations

from collections.abc import Callable

from hal.interfaces import BinReferee
from hal.sim.world import AttemptRecord, SimWorld


class SimReferee(BinReferee):
    """A place delivers every harness out of the bin once it is carried off (`hal.sim.delivery.deliver`):
    one is a success, more means others were dragged out with the target."""

    def __init__(self, world: SimWorld, on_reload: Callable[[], None] = lambda: None):
        self._world = world
        self._on_reload = on_reload

    def objects_in_bin(self) -> int:
        return self._world.objects_in_bin()

    def last_placed_count(self) -> int:
        return self._world.last_placed_count

    def reload_bin(self, n_objects: int) -> None:
        self._world.reload(n_objects)
        self._on_reload()

    def last_attempt(self) -> AttemptRecord | None:
        return self._world.attempt

    def attempts(self) -> list[AttemptRecord]:
        return list(self._world.attempts)
