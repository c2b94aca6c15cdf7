"""Where the gripper is at each moment of a motion: the pluggable source of the arm's path.

`NextageSource` (default) runs each motion through the NEXTAGE planner
(`hal.nextage.planner.NextagePlanner`: IK plus time parametrisation under the arm's limits) and drives
the gripper by forward kinematics of the joint trajectory, so that the sim sees the robot's own timing
and reach. `CartesianSource` moves the TCP through the motion's waypoints at uniform speed over the
motion's nominal duration (or the configured per-kind one), exactly as the fake arm does, through the
fake's own `MotionPath`.
Any object with `plan(motion, start) -> TcpTrajectory` can be passed to `SimArm` instead.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from core.poses import TcpPose
from hal.errors import Unreachable
from hal.fake.motion_path import MotionPath
from hal.sim.config import SimConfig
from hal.types import Motion


class TcpTrajectory(Protocol):
    kind: str
    duration_s: float

    def pose_at(self, t_s: float) -> TcpPose:
        """TCP pose `t_s` after the start (held at the end pose beyond `duration_s`)."""


class TrajectorySource(Protocol):
    """Optional, for sources with state of their own (joints): `start_pose()` where the gripper starts,
    `interrupted(trajectory, t_s)` when a motion stops early, `save()` / `load(state)` for snapshots."""

    def plan(self, motion: Motion, start: TcpPose) -> TcpTrajectory:
        """The path the TCP takes from `start` through the motion; raises `Unreachable` (nothing moved)."""


class _UniformPath:
    def __init__(self, path: MotionPath):
        self.kind = path.kind
        self.duration_s = path.duration_s
        self._path = path

    def pose_at(self, t_s: float) -> TcpPose:
        return self._path.pose_at(t_s / self.duration_s if self.duration_s > 0 else 1.0)


class CartesianSource:
    def __init__(self, config: SimConfig):
        self._config = config

    def plan(self, motion: Motion, start: TcpPose) -> TcpTrajectory:
        duration = motion.nominal_duration_s or self._config.duration_for(motion.kind)
        return _UniformPath(MotionPath(motion, start, duration, self._config))


class _JointPath:
    def __init__(self, kind: str, trajectory, tcp_of):
        self.kind = kind
        self.duration_s = float(trajectory.duration_s)
        self.joints = trajectory
        self._tcp_of = tcp_of

    def pose_at(self, t_s: float) -> TcpPose:
        return self._tcp_of(self.joints.q_at(min(max(t_s, 0.0), self.duration_s)))


class NextageSource:
    """Motions planned by the NEXTAGE planner; the gripper follows `planner.tcp_pose(q(t))`.

    The planner is duck-typed: `plan(motion, q_start) -> trajectory` with `duration_s`, `q_at(t)` and the
    final joints `q_end`, and `tcp_pose(q) -> TcpPose`. The source keeps the arm's joints between motions
    (from `q_home`); a motion stopped early leaves them where it stopped, and snapshots carry them.
    """

    def __init__(self, planner, q_home):
        self.planner = planner
        self.q = np.asarray(q_home, dtype=float)

    def plan(self, motion: Motion, start: TcpPose) -> TcpTrajectory:
        try:
            trajectory = self.planner.plan(motion, self.q)
        except Unreachable:
            raise
        except Exception as error:
            raise Unreachable("arm", f"{motion.kind}: the NEXTAGE planner found no path ({error})") from None
        self.q = np.asarray(trajectory.q_end, dtype=float)
        return _JointPath(motion.kind, trajectory, self.planner.tcp_pose)

    def pick_problem(self, pick) -> str | None:
        """As the robot's arm: the whole attempt planned from the joints the arm holds now."""
        return self.planner.pick_problem(pick, self.q)

    def start_pose(self) -> TcpPose:
        """Where the gripper is before the first motion: forward kinematics of the joints."""
        return self.planner.tcp_pose(self.q)

    def interrupted(self, trajectory: TcpTrajectory, t_s: float) -> None:
        self.q = np.asarray(trajectory.joints.q_at(t_s), dtype=float)

    def save(self):
        return self.q.copy()

    def load(self, state) -> None:
        self.q = np.asarray(state, dtype=float).copy()


def nextage_source(config: SimConfig) -> NextageSource:
    """The NEXTAGE planner as the arm's motion source, in the placement that reaches all seven actions over
    the bin (`chest_assisted_config`); a clear error where the planner cannot be loaded."""
    try:
        from hal.nextage.model import chest_assisted_config
        from hal.nextage.planner import NextagePlanner
    except ImportError as missing:
        raise ValueError(f"backend.sim.trajectory_source = 'nextage' needs hal.nextage.planner ({missing})") from None
    planner = NextagePlanner(chest_assisted_config())
    return NextageSource(planner, planner.q_home)
