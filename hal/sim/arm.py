"""The simulated arm: checks a motion against its reach box, then moves the gripper's mocap body along it.

Before every physics step the gripper is put where the trajectory says it is at the end of that step, so
whatever the gripper holds is dragged along by its weld. Faults strike halfway, as on the fake arm.
"""

from __future__ import annotations

from core.poses import TcpPose
from hal.sim.config import SimConfig
from hal.sim.trajectory import TcpTrajectory, TrajectorySource
from hal.sim.world import SimWorld
from hal.simulated.arm import SimulatedArm
from hal.simulated.faults import FaultInjector
from hal.types import Motion, MotionState


class SimArm(SimulatedArm):
    def __init__(self, world: SimWorld, clock, faults: FaultInjector, config: SimConfig, source: TrajectorySource):
        super().__init__(clock, faults, config)
        self._world = world
        self.source = source
        world.pre_step.append(self._advance)  # to the time the coming step ends at

    def tcp_pose(self) -> TcpPose:
        return self._world.tcp

    def pick_problem(self, pick) -> str | None:
        """The motion source's own check when it has one (the NEXTAGE planner's); else reachable."""
        check = getattr(self.source, "pick_problem", None)
        return check(pick) if check else None

    @property
    def is_idle(self) -> bool:
        return self._state is not MotionState.RUNNING

    def resync(self) -> None:
        """Forget any motion (after a snapshot was restored): the arm stands where the gripper is."""
        self._state = MotionState.IDLE
        self._motion, self._error, self._fault_kind, self._fraction = None, None, None, 0.0

    def _plan(self, motion: Motion) -> TcpTrajectory:
        return self.source.plan(motion, self._world.tcp)

    def _started(self) -> None:
        if self._motion.duration_s <= 0:
            self._finish()

    def _move_to(self, previous: float, fraction: float, elapsed_s: float) -> None:
        self._world.set_gripper_pose(self._motion.pose_at(elapsed_s))

    def _finish(self) -> None:
        self._fraction = 1.0
        self._world.set_gripper_pose(self._motion.pose_at(self._motion.duration_s))
        self._state = MotionState.DONE
        self._world.motion_finished(self._motion.kind)

    def _interrupted(self, elapsed_s: float) -> None:
        """Tell a source with joints of its own where the arm stopped."""
        if hasattr(self.source, "interrupted"):
            self.source.interrupted(self._motion, min(max(elapsed_s, 0.0), self._motion.duration_s))
