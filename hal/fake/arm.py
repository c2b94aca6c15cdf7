"""The fake arm: checks a motion against its reach box, then runs it in simulated time.

The TCP follows the waypoints at uniform speed; the world hears every step (the held harness comes along,
disentangling effort accrues, `place` delivers, `recover` puts back) from the clock, so the effects land
at the right simulated moment whether or not anybody polls.
"""

from __future__ import annotations

from core.poses import TcpPose
from hal.fake.bin import BinWorld
from hal.fake.clock import SimClock
from hal.fake.config import FakeConfig
from hal.fake.motion_path import MotionPath
from hal.simulated.arm import SimulatedArm
from hal.simulated.faults import FaultInjector
from hal.types import Motion, MotionState


class FakeArm(SimulatedArm):
    def __init__(self, clock: SimClock, world: BinWorld, faults: FaultInjector, config: FakeConfig):
        super().__init__(clock, faults, config)
        self._world = world
        self._pose = TcpPose(*config.home_pose)
        clock.add_listener(self)

    def tcp_pose(self) -> TcpPose:
        return self._pose

    def _plan(self, motion: Motion) -> MotionPath:
        duration = motion.nominal_duration_s or self._config.duration_for(motion.kind)
        return MotionPath(motion, self._pose, duration, self._config)

    def _started(self) -> None:
        self._world.motion_started(self._motion)

    def _move_to(self, previous: float, fraction: float, elapsed_s: float) -> None:
        self._pose = self._motion.pose_at(fraction)
        self._world.motion_progress(self._motion, previous, fraction, self._pose)

    def _finish(self) -> None:
        self._state = MotionState.DONE
        self._world.motion_finished(self._motion)

    # --- clock listener

    def next_event_s(self) -> float | None:
        return self._fault_due_s()

    def advance_to(self, now_s: float) -> None:
        self._advance(now_s)
