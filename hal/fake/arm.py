"""The fake arm: checks a motion against its reach box, then runs it in simulated time.

The TCP follows the waypoints at uniform speed; the world hears every step (the held harness comes along,
disentangling effort accrues, `place` delivers, `recover` puts back) from the clock, so the effects land
at the right simulated moment whether or not anybody polls.
"""

from __future__ import annotations

from core.poses import TcpPose
from hal.errors import DeviceFault, SafetyStop, Unreachable
from hal.fake.bin import BinWorld
from hal.fake.clock import SimClock
from hal.fake.config import FakeConfig
from hal.fake.faults import FaultInjector
from hal.fake.motion_path import MotionPath
from hal.interfaces import Arm
from hal.types import Motion, MotionProgress, MotionState

_FAULT_FRACTION = 0.5  # injected motion faults strike halfway


class FakeArm(Arm):
    name = "arm"

    def __init__(self, clock: SimClock, world: BinWorld, faults: FaultInjector, config: FakeConfig):
        self._clock = clock
        self._world = world
        self._faults = faults
        self._config = config
        self._pose = TcpPose(*config.home_pose)
        self._state = MotionState.IDLE
        self._path: MotionPath | None = None
        self._start_s = 0.0
        self._fraction = 0.0
        self._fault_kind: str | None = None  # an injected fault waiting for this motion's midpoint
        self._error: Exception | None = None  # raised by the next poll
        self.motion_log: list[tuple[float, str]] = []  # (sim time, kind) of every motion started
        clock.add_listener(self)
        faults.on_estop(self._emergency_stop)

    # --- Arm interface

    def start_motion(self, motion: Motion) -> None:
        if self._faults.estop_latched:
            raise SafetyStop(self.name, "emergency stop is latched (injected fault estop); reset it first")
        if self._state is MotionState.RUNNING:
            raise DeviceFault(self.name, f"cannot start {motion.kind!r}: motion {self._path.kind!r} is still running")
        lo, hi = self._config.reach_min_m, self._config.reach_max_m
        for i, wp in enumerate(motion.waypoints):
            if not all(low <= v <= high for low, v, high in zip(lo, (wp.x_m, wp.y_m, wp.z_m), hi)):
                raise Unreachable(
                    self.name,
                    f"{motion.kind} waypoint {i} {wp.as_list()} is outside the reach box {list(lo)}..{list(hi)}",
                    waypoint_index=i,
                )
        duration = motion.nominal_duration_s or self._config.duration_for(motion.kind)
        self._path = MotionPath(motion, self._pose, duration, self._config)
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
        self._world.motion_started(self._path)

    def poll_motion(self) -> MotionProgress:
        if self._error is not None:
            error, self._error = self._error, None
            raise error
        if self._faults.estop_latched and self._state is not MotionState.DONE and self._path is not None:
            raise SafetyStop(self.name, "emergency stop is latched (injected fault estop)")
        return MotionProgress(self._state, self._path.kind if self._path else None, self._fraction)

    def stop(self) -> None:
        if self._state is MotionState.RUNNING:
            self._state = MotionState.STOPPED

    def tcp_pose(self) -> TcpPose:
        return self._pose

    # --- clock listener

    def next_event_s(self) -> float | None:
        if self._state is not MotionState.RUNNING:
            return None
        end = 1.0 if self._fault_kind is None else _FAULT_FRACTION
        return self._start_s + end * self._path.duration_s

    def advance_to(self, now_s: float) -> None:
        if self._state is not MotionState.RUNNING:
            return
        path = self._path
        fraction = min(1.0, (now_s - self._start_s) / path.duration_s) if path.duration_s > 0 else 1.0
        faulted = self._fault_kind is not None and fraction >= _FAULT_FRACTION - 1e-12
        if faulted:
            fraction = _FAULT_FRACTION
        previous, self._fraction = self._fraction, fraction
        self._pose = path.pose_at(fraction)
        self._world.motion_progress(path, previous, fraction, self._pose)
        if faulted:
            self._state = MotionState.STOPPED
            if self._fault_kind == "estop":
                self._faults.latch_estop()
                self._error = SafetyStop(self.name, f"emergency stop during {path.kind} (injected fault estop)")
            else:
                self._error = DeviceFault(
                    self.name, f"controller fault during {path.kind} at {fraction:.0%} (injected fault motion_fault)"
                )
            self._fault_kind = None
        elif fraction >= 1.0:
            self._state = MotionState.DONE
            self._world.motion_finished(path)

    def _emergency_stop(self) -> None:
        if self._state is MotionState.RUNNING:
            self._state = MotionState.STOPPED
            self._error = SafetyStop(self.name, f"emergency stop during {self._path.kind} (injected fault estop)")
