"""The referee over a simulated bin: the world keeps the ground truth, the referee reports it."""

from __future__ import annotations

from collections.abc import Callable

from hal.interfaces import BinReferee


class WorldReferee(BinReferee):
    """Reads a world that counts its objects and keeps an attempt record per grasp.

    `on_reload` runs after each reload (the sim backend resynchronises its devices to the new bin).
    """

    def __init__(self, world, on_reload: Callable[[], None] = lambda: None):
        self._world = world
        self._on_reload = on_reload

    def objects_in_bin(self) -> int:
        return self._world.objects_in_bin()

    def last_placed_count(self) -> int:
        return self._world.last_placed_count

    def reload_bin(self, n_objects: int) -> None:
        self._world.reload(n_objects)
        self._on_reload()

    def last_attempt(self):
        """Hidden outcome record of the latest grasp, or None before the first."""
        return self._world.attempt

    def attempts(self) -> list:
        return list(self._world.attempts)
