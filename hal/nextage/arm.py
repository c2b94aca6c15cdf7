"""The NEXTAGE left arm as a HAL Arm: Cartesian motions planned (IK + toppra), sent over the bridge.

Every motion is planned whole before anything is sent: an unreachable waypoint or a
trajectory over the limits raises before the controller sees a point. Progress is the
controller's own report (moving or not) against the planned duration; arrival and the TCP pose
come from the ACTUAL joint angles the controller measures (forward kinematics of them).
"""

from __future__ import annotations

import numpy as np

from core.poses import TcpPose
from hal.errors import DeviceFault
from hal.interfaces import Arm, Clock
from hal.nextage.bridge_client import BridgeClient
from hal.nextage.planner import NextagePlanner
from hal.nextage.trajectory import JointTrajectory
from hal.types import Motion, MotionProgress, MotionState

ARM_GROUP = "larm"
CHEST_GROUP = "torso"  # hrpsys's group holding CHEST_JOINT0
# the controller has stopped at the trajectory's end when every joint is this close to it
ARRIVED_RAD = 0.01


class NextageArm(Arm):
    name = "arm"

    def __init__(self, planner: NextagePlanner, bridge: BridgeClient, clock: Clock, time_scale: float = 1.0):
        self.planner = planner
        self.with_chest = planner.config.use_chest_joint  # then joints are (CHEST_JOINT0, LARM_JOINT0..5)
        self.bridge = bridge
        self.clock = clock
        self.time_scale = time_scale  # > 1 plays trajectories faster (dry runs only)
        self.last_trajectory: JointTrajectory | None = None
        self._kind: str | None = None
        self._started_s = 0.0
        self._state = MotionState.IDLE

    def connect(self) -> None:
        self.bridge.connect()
        self.bridge.servo_on()

    def disconnect(self) -> None:
        try:
            self.stop()
        finally:
            self.bridge.release()  # another cell may take the bridge over now

    def joint_angles(self) -> np.ndarray:
        arm = self.bridge.joint_angles(ARM_GROUP)
        return np.concatenate([self.bridge.joint_angles(CHEST_GROUP), arm]) if self.with_chest else arm

    def start_motion(self, motion: Motion) -> None:
        if self.bridge.status().moving:  # raises SafetyStop when the controller is stopped
            raise DeviceFault(self.name, f"cannot start {motion.kind}: the controller is still moving")
        trajectory = self.planner.plan(motion, self.joint_angles())  # raises Unreachable: nothing sent
        durations = np.diff(trajectory.times_s) / self.time_scale
        points = trajectory.positions_rad[1:]
        if self.with_chest:
            # two sequences of the same timing, sent back to back: the chest and the arm move together
            self.bridge.play(CHEST_GROUP, points[:, :1], durations)
            points = points[:, 1:]
        self.bridge.play(ARM_GROUP, points, durations)
        self.last_trajectory = trajectory
        self._kind, self._started_s, self._state = motion.kind, self.clock.now(), MotionState.RUNNING

    def pick_problem(self, pick) -> str | None:
        """Plans the whole attempt (IK and timing of every motion) from the joints the controller reports."""
        return self.planner.pick_problem(pick, self.joint_angles())  # a bridge fault is a fault, not a reason

    def planned_duration_s(self) -> float:
        return self.last_trajectory.duration_s / self.time_scale if self.last_trajectory else 0.0

    def poll_motion(self) -> MotionProgress:
        if self._state is not MotionState.RUNNING:
            return MotionProgress(self._state, self._kind, 1.0 if self._state is MotionState.DONE else 0.0)
        duration = max(self.planned_duration_s(), 1e-9)
        fraction = min(1.0, (self.clock.now() - self._started_s) / duration)
        if self.bridge.status().moving:  # raises SafetyStop / DeviceFault from the controller
            return MotionProgress(MotionState.RUNNING, self._kind, min(fraction, 0.999))
        error = np.abs(self.joint_angles() - self.last_trajectory.end).max()
        self._state = MotionState.DONE if error <= ARRIVED_RAD else MotionState.STOPPED
        return MotionProgress(self._state, self._kind, 1.0 if self._state is MotionState.DONE else fraction)

    def stop(self) -> None:
        self.bridge.stop()
        if self._state is MotionState.RUNNING:
            self._state = MotionState.STOPPED

    def tcp_pose(self) -> TcpPose:
        return self.planner.tcp_pose(self.joint_angles())
