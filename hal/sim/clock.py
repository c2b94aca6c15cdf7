"""Simulated time that is physics time: `sleep(dt)` steps the MuJoCo world by dt."""

from __future__ import annotations

from hal.interfaces import Clock
from hal.sim.world import SimWorld


class PhysicsClock(Clock):
    """Seconds of simulated time. The physics runs in whole timesteps; `now()` is the time asked for,
    which the physics trails by less than one step, so many short sleeps equal one long one."""

    def __init__(self, world: SimWorld, start_s: float = 0.0):
        self._world = world
        self._now_s = float(start_s)
        world.data.time = self._now_s

    def now(self) -> float:
        return self._now_s

    def sleep(self, duration_s: float) -> None:
        self._now_s += max(0.0, float(duration_s))
        self._world.advance_to(self._now_s)

    def advance(self, duration_s: float) -> None:
        self.sleep(duration_s)

    def reset_to(self, now_s: float) -> None:
        """Set the clock to a restored snapshot's time (the physics time came with the snapshot)."""
        self._now_s = float(now_s)

    def resync(self) -> None:
        """After a reload the physics restarts at the clock's time."""
        self._world.data.time = self._now_s
