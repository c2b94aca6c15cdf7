"""The simulated arm: checks a motion against its reach box, then moves the gripper's mocap body along it.

Before every physics step the gripper is put where the trajectory says it is at the end of that step, so
whatever the gripper holds is dragged along by its weld. Faults strike halfway, as on the fake arm.
"""

from __future__ import annotations

from core.poses import TcpPose
from hal.errors import DeviceFault, SafetyStop, Unreachable
from hal.fake.faults import FaultInjector
from hal.interfaces import Arm
from hal.sim.config import SimConfig
from hal.sim.trajectory import TcpTrajectory, TrajectorySource
from hal.sim.world import SimWorld
from hal.types import Motion, MotionProgress, MotionState

_FAULT_FRACTION = 0.5  # injected motion faults strike halfway


class SimArm(Arm):
    name = "arm"

    def __init__(self, world: SimWorld, clock, faults: FaultInjector, config: SimConfig, source: TrajectorySource):
        self._world = world
        self._clock = clock
        self._faults = faults
        self._config = config
        self.source = source
        self._state = MotionState.IDLE
        self._trajectory: TcpTrajectory | None = None
        self._start_s = 0.0
        self._fraction = 0.0
        self._fault_kind: str | None = None
        self._error: Exception | None = None
        self.motion_log: list[tuple[float, str]] = []  # (sim time, kind) of every motion started
        world.pre_step.append(self._before_step)
        faults.on_estop(self._emergency_stop)

    # --- Arm interface

    def start_motion(self, motion: Motion) -> None:
        if self._faults.estop_latched:
            raise SafetyStop(self.name, "emergency stop is latched (injected fault estop); reset it first")
        if self._state is MotionState.RUNNING:
            raise DeviceFault(
                self.name, f"cannot start {motion.kind!r}: motion {self._trajectory.kind!r} is still running"
            )
        lo, hi = self._config.reach_min_m, self._config.reach_max_m
        for i, wp in enumerate(motion.waypoints):
            if not all(low <= v <= high for low, v, high in zip(lo, (wp.x_m, wp.y_m, wp.z_m), hi)):
                raise Unreachable(
                    self.name,
                    f"{motion.kind} waypoint {i} {wp.as_list()} is outside the reach box {list(lo)}..{list(hi)}",
                    waypoint_index=i,
                )
        self._trajectory = self.source.plan(motion, self._world.tcp)
        self._start_s = self._clock.now()
        self._fraction = 0.0
        self._error = None
        self._fault_kind = None
        for kind in ("estop", "motion_fault"):
            if self._faults.take(kind, motion.kind):
                self._fault_kind = kind
                break
        self._state = MotionState.RUNNING
        self.motion_log.append((self._start_s, motion.kind))
        if self._trajectory.duration_s <= 0:
            self._finish()

    def poll_motion(self) -> MotionProgress:
        if self._error is not None:
            error, self._error = self._error, None
            raise error
        if self._faults.estop_latched and self._state is not MotionState.DONE and self._trajectory is not None:
            raise SafetyStop(self.name, "emergency stop is latched (injected fault estop)")
        return MotionProgress(self._state, self._trajectory.kind if self._trajectory else None, self._fraction)

    def stop(self) -> None:
        if self._state is MotionState.RUNNING:
            self._state = MotionState.STOPPED
            self._interrupted(self._clock.now() - self._start_s)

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
        self._trajectory, self._error, self._fault_kind, self._fraction = None, None, None, 0.0

    # --- physics step listener

    def _before_step(self, t_next: float) -> None:
        if self._state is not MotionState.RUNNING:
            return
        trajectory = self._trajectory
        elapsed = t_next - self._start_s
        fraction = min(1.0, elapsed / trajectory.duration_s)
        faulted = self._fault_kind is not None and fraction >= _FAULT_FRACTION - 1e-12
        if faulted:
            fraction = _FAULT_FRACTION
            elapsed = fraction * trajectory.duration_s
        self._fraction = fraction
        self._world.set_gripper_pose(trajectory.pose_at(elapsed))
        if faulted:
            self._state = MotionState.STOPPED
            self._interrupted(elapsed)
            if self._fault_kind == "estop":
                self._faults.latch_estop()
                self._error = SafetyStop(self.name, f"emergency stop during {trajectory.kind} (injected fault estop)")
            else:
                self._error = DeviceFault(
                    self.name,
                    f"controller fault during {trajectory.kind} at {fraction:.0%} (injected fault motion_fault)",
                )
            self._fault_kind = None
        elif fraction >= 1.0:
            self._finish()

    def _finish(self) -> None:
        self._fraction = 1.0
        self._world.set_gripper_pose(self._trajectory.pose_at(self._trajectory.duration_s))
        self._state = MotionState.DONE
        self._world.motion_finished(self._trajectory.kind)

    def _interrupted(self, elapsed_s: float) -> None:
        """Tell a source with joints of its own where the arm stopped."""
        if hasattr(self.source, "interrupted"):
            self.source.interrupted(self._trajectory, min(max(elapsed_s, 0.0), self._trajectory.duration_s))

    def _emergency_stop(self) -> None:
        if self._state is MotionState.RUNNING:
            self._state = MotionState.STOPPED
            self._interrupted(self._clock.now() - self._start_s)
            self._error = SafetyStop(self.name, f"emergency stop during {self._trajectory.kind} (injected fault estop)")
