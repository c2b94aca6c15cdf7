"""The simulated two-finger gripper's finger travel, shared by the fake and sim grippers.

The fingers move linearly from where they are to a target width over `gripper_close_time_s`; a backend
says what the target is once a close has found (or not found) something between the fingers.
"""

from __future__ import annotations

from hal.interfaces import Gripper


class SimulatedGripper(Gripper):
    name = "gripper"

    def __init__(self, clock, arm, geometry, faults, config):
        self._clock = clock
        self._arm = arm
        self._geometry = geometry
        self._faults = faults
        self._config = config  # gripper_close_time_s
        self._from_m = self._to_m = geometry.opening_m
        self._start_s = self._end_s = 0.0

    def _target_m(self) -> float:
        """The width the fingers end at: where the last open or close sent them, unless the world says better."""
        return self._to_m

    def width_m(self) -> float:
        now = self._clock.now()
        target = self._target_m()
        if now >= self._end_s:
            return target
        share = (now - self._start_s) / (self._end_s - self._start_s)
        return self._from_m + (target - self._from_m) * share

    def _move_to(self, width_m: float) -> None:
        self._from_m = self.width_m()
        self._to_m = width_m
        self._start_s = self._clock.now()
        self._end_s = self._start_s + self._config.gripper_close_time_s
