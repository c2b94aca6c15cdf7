"""The simulated arm's motion state machine and its injected faults, shared by the fake and sim arms.

A backend says how a motion is planned and what moving along it does (`_plan`, `_move_to`, `_finish`);
this class checks the reach box, times the motion, and makes injected faults strike halfway.
"""

from __future__ import annotations

from hal.errors import DeviceFault, SafetyStop, Unreachable
from hal.interfaces import Arm
from hal.types import Motion, MotionProgress, MotionState

FAULT_FRACTION = 0.5  # injected motion faults strike halfway


class SimulatedArm(Arm):
    """An arm running one planned motion at a time (anything with `kind` and `duration_s`) on a clock."""

    name = "arm"

    def __init__(self, clock, faults, config):
        self._clock = clock
        self._faults = faults
        self._config = config  # reach_min_m, reach_max_m
        self._state = MotionState.IDLE
        self._motion = None  # the running (or last) planned motion
        self._start_s = 0.0
        self._fraction = 0.0
        self._fault_kind: str | None = None  # an injected fault waiting for this motion's midpoint
        self._error: Exception | None = None  # raised by the next poll
        self.motion_log: list[tuple[float, str]] = []  # (sim time, kind) of every motion started
        faults.on_estop(self._emergency_stop)

    # --- what a backend supplies

    def _plan(self, motion: Motion):
        """The planned motion to run (has `kind` and `duration_s`)."""
        raise NotImplementedError

    def _started(self) -> None:
        """Called once a motion runs."""

    def _move_to(self, previous: float, fraction: float, elapsed_s: float) -> None:
        """Put the arm `fraction` of the way along the motion (`elapsed_s` after its start)."""
        raise NotImplementedError

    def _finish(self) -> None:
        """The motion reached its end: the state becomes DONE."""
        raise NotImplementedError

    def _interrupted(self, elapsed_s: float) -> None:
        """The motion stopped `elapsed_s` after its start, short of its end."""

    # --- Arm interface

    def start_motion(self, motion: Motion) -> None:
        if self._faults.estop_latched:
            raise SafetyStop(self.name, "emergency stop is latched (injected fault estop); reset it first")
        if self._state is MotionState.RUNNING:
            raise DeviceFault(self.name, f"cannot start {motion.kind!r}: motion {self._motion.kind!r} is still running")
        lo, hi = self._config.reach_min_m, self._config.reach_max_m
        for i, wp in enumerate(motion.waypoints):
            if not all(low <= v <= high for low, v, high in zip(lo, (wp.x_m, wp.y_m, wp.z_m), hi)):
                raise Unreachable(
                    self.name,
                    f"{motion.kind} waypoint {i} {wp.as_list()} is outside the reach box {list(lo)}..{list(hi)}",
                    waypoint_index=i,
                )
        self._motion = self._plan(motion)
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
        self._started()

    def poll_motion(self) -> MotionProgress:
        if self._error is not None:
            error, self._error = self._error, None
            raise error
        if self._faults.estop_latched and self._state is not MotionState.DONE and self._motion is not None:
            raise SafetyStop(self.name, "emergency stop is latched (injected fault estop)")
        return MotionProgress(self._state, self._motion.kind if self._motion else None, self._fraction)

    def stop(self) -> None:
        if self._state is MotionState.RUNNING:
            self._state = MotionState.STOPPED
            self._interrupted(self._clock.now() - self._start_s)

    # --- time passing

    def _fault_due_s(self) -> float | None:
        """When the running motion ends or its injected fault strikes; None when nothing runs."""
        if self._state is not MotionState.RUNNING:
            return None
        end = 1.0 if self._fault_kind is None else FAULT_FRACTION
        return self._start_s + end * self._motion.duration_s

    def _advance(self, now_s: float) -> None:
        """Move the running motion on to `now_s`: to its end, or to where an injected fault stops it."""
        if self._state is not MotionState.RUNNING:
            return
        motion = self._motion
        elapsed = now_s - self._start_s
        fraction = min(1.0, elapsed / motion.duration_s) if motion.duration_s > 0 else 1.0
        faulted = self._fault_kind is not None and fraction >= FAULT_FRACTION - 1e-12
        if faulted:
            fraction = FAULT_FRACTION
            elapsed = fraction * motion.duration_s
        previous, self._fraction = self._fraction, fraction
        self._move_to(previous, fraction, elapsed)
        if faulted:
            self._state = MotionState.STOPPED
            self._interrupted(elapsed)
            if self._fault_kind == "estop":
                self._faults.latch_estop()
                self._error = SafetyStop(self.name, f"emergency stop during {motion.kind} (injected fault estop)")
            else:
                self._error = DeviceFault(
                    self.name, f"controller fault during {motion.kind} at {fraction:.0%} (injected fault motion_fault)"
                )
            self._fault_kind = None
        elif fraction >= 1.0:
            self._finish()

    def _emergency_stop(self) -> None:
        if self._state is MotionState.RUNNING:
            self._state = MotionState.STOPPED
            self._interrupted(self._clock.now() - self._start_s)
            self._error = SafetyStop(self.name, f"emergency stop during {self._motion.kind} (injected fault estop)")
