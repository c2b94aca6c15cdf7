"""Simulated gripper and wrist force/torque sensor over the physics world."""

from __future__ import annotations

import numpy as np

from hal.geometry import GripperGeometry
from hal.interfaces import Arm
from hal.sim.config import SimConfig
from hal.sim.grasp import caught_segments
from hal.sim.world import SimWorld
from hal.simulated.faults import FaultInjector
from hal.simulated.gripper import SimulatedGripper
from hal.simulated.wrist import SimulatedWrist

GRAVITY_M_S2 = 9.81


class SimGripper(SimulatedGripper):
    """Closing takes `gripper_close_time_s`; in the physics step nearest its end the fingers weld to whatever
    lies between them."""

    def __init__(
        self, world: SimWorld, clock, arm: Arm, geometry: GripperGeometry, faults: FaultInjector, config: SimConfig
    ):
        super().__init__(clock, arm, geometry, faults, config)
        self._world = world
        self._closing = False  # a close waiting for its end to grasp
        self._force_empty = False
        world.pre_step.append(self._before_step)

    def open(self) -> None:
        self._closing = False
        self._world.release()
        self._world.gripper_closed = False
        if self._world.attempt is not None and self._world.attempt.disposition == "pending":
            self._world.attempt.disposition = "released"
        self._move_to(self._geometry.opening_m)

    def close(self) -> None:
        if self._world.gripper_closed and self._world.held_welds:
            return  # already holding: closing again changes nothing
        self._force_empty = self._faults.take("empty_grasp")
        self._closing = True
        self._world.gripper_closed = True
        self._move_to(0.0)  # towards closed; where the fingers stop is known when they get there

    def is_moving(self) -> bool:
        return self._closing or self._clock.now() < self._end_s - 1e-9  # a close is over once it has grasped

    def _target_m(self) -> float:
        if self._world.gripper_closed and not self._closing:
            return self._world.grip_width_m if self._world.held_welds else 0.0
        return self._to_m

    def is_holding(self) -> bool:
        return self._world.gripper_closed and not self.is_moving() and bool(self._world.held_welds)

    def resync(self) -> None:
        """After a snapshot was restored: fingers at rest where the world says."""
        self._closing = False
        self._start_s = self._end_s = self._clock.now()
        self._from_m = self._to_m = self._world.grip_width_m if self._world.gripper_closed else self._geometry.opening_m

    def _before_step(self, t_next: float) -> None:
        # the step nearest the close's end grasps: the physics keeps within half a step of the clock, so that
        # step has run once the clock reads the end, also for a close that starts off the step grid (after a
        # planner-timed motion). Judged one step later, the fingers read as stopped on nothing meanwhile
        if self._closing and t_next >= self._end_s - self._world.model.opt.timestep / 2:
            self._closing = False
            self._grasp()

    def _grasp(self) -> None:
        world, pose = self._world, self._world.tcp
        caught = (
            []
            if self._force_empty
            else caught_segments(
                world, pose, self._geometry, self._config.grasp_centre_tolerance_m, self._config.block_grip_depth_m
            )
        )
        if caught:
            world.weld([(index, k) for index, k, _ in caught])
        widths: dict[int, float] = {}
        for index, _, width in caught:
            widths[index] = max(widths.get(index, 0.0), width)
        world.grip_width_m = min(sum(widths.values()), self._geometry.opening_m)
        self._to_m = world.grip_width_m
        world.start_attempt(pose, world.held_ids())


class SimForceTorque(SimulatedWrist):
    """Wrist F/T: the gripper's own weight plus what the welds pull (filtered over `ft_filter_time_s`)."""

    def __init__(self, world: SimWorld, clock, faults: FaultInjector, config: SimConfig, seed: int):
        super().__init__(clock, faults, config, seed)
        self._world = world

    def hanging_load(self) -> tuple[np.ndarray, float]:
        gripper_weight = np.array([0.0, 0.0, -self._config.gripper_mass_kg * GRAVITY_M_S2])
        return self._world.load_n + gripper_weight, self._world.tcp.yaw_rad
