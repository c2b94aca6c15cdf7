"""Simulated time that is physics time: `sleep(dt)` steps the MuJoCo world by dt."""

from __future__ import annotations

from hal.interfaces import Clock
from hal.sim.world import SimWorld


class PhysicsClock(Clock):
    """The cell's clock: seconds of physics time plus the planning time measured on the wall clock.

    The physics runs in whole timesteps; `physics_now()` is the time asked for, which the physics keeps within
    half a step of (either side), so many short sleeps equal one long one. Planning time (`add_compute_time`) counts
    on `now()` (PPH includes it) but is not physics time: nothing moves while the cell plans, so a run's
    physics comes out the same however fast this machine plans. The devices run on `device_time()`, physics time.
    """

    def __init__(self, world: SimWorld, start_s: float = 0.0):
        self._world = world
        self._physics_s = float(start_s)
        self._compute_s = 0.0
        world.data.time = self._physics_s

    def now(self) -> float:
        return self._physics_s + self._compute_s

    def physics_now(self) -> float:
        return self._physics_s

    def sleep(self, duration_s: float) -> None:
        self._physics_s += max(0.0, float(duration_s))
        self._world.advance_to(self._physics_s)

    def advance(self, duration_s: float) -> None:
        self.sleep(duration_s)

    def add_compute_time(self, duration_s: float) -> None:
        self._compute_s += max(0.0, float(duration_s))

    def device_time(self) -> DeviceTime:
        return DeviceTime(self)

    def save(self) -> tuple[float, float]:
        return self._physics_s, self._compute_s

    def load(self, saved: tuple[float, float]) -> None:
        """Back to a restored snapshot's time (the physics time came with the snapshot)."""
        self._physics_s, self._compute_s = saved

    def resync(self) -> None:
        """After a reload the physics restarts at the clock's time."""
        self._world.data.time = self._physics_s


class DeviceTime(Clock):
    """The clock as the simulated devices keep their schedules: physics time only."""

    def __init__(self, clock: PhysicsClock):
        self._clock = clock

    def now(self) -> float:
        return self._clock.physics_now()

    def sleep(self, duration_s: float) -> None:
        self._clock.sleep(duration_s)

    def add_compute_time(self, duration_s: float) -> None:
        self._clock.add_compute_time(duration_s)  # on the cell's clock: planning never steps the physics
