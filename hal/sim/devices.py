"""Simulated gripper and wrist force/torque sensor over the physics world."""

from __future__ import annotations

import math

import numpy as np

from hal.errors import DeviceTimeout
from hal.fake.faults import FaultInjector
from hal.geometry import GripperGeometry
from hal.interfaces import Arm, ForceTorqueSensor, Gripper
from hal.sim.config import SimConfig
from hal.sim.grasp import caught_segments
from hal.sim.world import SimWorld
from hal.types import Wrench

GRAVITY_M_S2 = 9.81


class SimGripper(Gripper):
    """Closing takes `gripper_close_time_s`; at its end the fingers weld to whatever lies between them."""

    name = "gripper"

    def __init__(self, world: SimWorld, clock, arm: Arm, geometry: GripperGeometry, faults: FaultInjector,
                 config: SimConfig):
        self._world = world
        self._clock = clock
        self._arm = arm
        self._geometry = geometry
        self._faults = faults
        self._config = config
        self._from_m = self._to_m = geometry.opening_m
        self._start_s = self._end_s = 0.0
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
        return self._clock.now() < self._end_s - 1e-9

    def width_m(self) -> float:
        now = self._clock.now()
        target = self._to_m
        if self._world.gripper_closed and not self._closing:
            target = self._world.grip_width_m if self._world.held_welds else 0.0
        if now >= self._end_s:
            return target
        share = (now - self._start_s) / (self._end_s - self._start_s)
        return self._from_m + (target - self._from_m) * share

    def is_holding(self) -> bool:
        return self._world.gripper_closed and not self.is_moving() and bool(self._world.held_welds)

    def resync(self) -> None:
        """After a snapshot was restored: fingers at rest where the world says."""
        self._closing = False
        self._start_s = self._end_s = self._clock.now()
        self._from_m = self._to_m = self._world.grip_width_m if self._world.gripper_closed else self._geometry.opening_m

    def _move_to(self, width_m: float) -> None:
        self._from_m = self.width_m()
        self._to_m = width_m
        self._start_s = self._clock.now()
        self._end_s = self._start_s + self._config.gripper_close_time_s

    def _before_step(self, t_next: float) -> None:
        if self._closing and t_next >= self._end_s - 1e-9:
            self._closing = False
            self._grasp()

    def _grasp(self) -> None:
        world, pose = self._world, self._world.tcp
        caught = [] if self._force_empty else caught_segments(world, pose, self._geometry,
                                                               self._config.grasp_centre_tolerance_m)
        if caught:
            world.weld([(index, k) for index, k, _ in caught])
        widths: dict[int, float] = {}
        for index, _, width in caught:
            widths[index] = max(widths.get(index, 0.0), width)
        world.grip_width_m = min(sum(widths.values()), self._geometry.opening_m)
        self._to_m = world.grip_width_m
        world.start_attempt(pose, world.held_ids())


class SimForceTorque(ForceTorqueSensor):
    """Wrist F/T in the sensor frame (z up, x along the gripper's closing direction), bias removed.

    Raw reading: the gripper's own weight, what the welds pull (filtered over `ft_filter_time_s`), a raw
    offset per seed and noise per 100 Hz sample; torques as if the load hung at the TCP below the sensor.
    """

    name = "wrist_ft"

    def __init__(self, world: SimWorld, clock, faults: FaultInjector, config: SimConfig, seed: int):
        self._world = world
        self._clock = clock
        self._faults = faults
        self._config = config
        self._seed = seed
        offset_rng = np.random.default_rng([seed, 3])
        self._raw_offset = np.concatenate([offset_rng.uniform(-1, 1, 3) * config.ft_raw_offset_max_n,
                                           offset_rng.uniform(-1, 1, 3) * config.ft_raw_offset_max_n * 0.05])
        self._bias = np.zeros(6)

    def read(self, timeout_s: float) -> Wrench:
        if self._faults.take("ft_silence"):
            self._clock.sleep(timeout_s)
            raise DeviceTimeout(self.name, f"no sample within {timeout_s:.3f} s (injected fault ft_silence)")
        raw, stamp = self._raw()
        wrench = raw - self._bias
        return Wrench(wrench[:3], wrench[3:], stamp)

    def set_bias(self) -> None:
        self._bias = self._raw()[0]

    def _raw(self) -> tuple[np.ndarray, float]:
        c = self._config
        sample = int(math.floor(self._clock.now() * c.ft_sample_rate_hz + 1e-9))
        stamp = min(sample / c.ft_sample_rate_hz, self._clock.now())  # never stamped in the future
        yaw = self._world.tcp.yaw_rad
        force_cell = self._world.load_n + np.array([0.0, 0.0, -c.gripper_mass_kg * GRAVITY_M_S2])
        cy, sy = math.cos(yaw), math.sin(yaw)
        force = np.array([cy * force_cell[0] + sy * force_cell[1], -sy * force_cell[0] + cy * force_cell[1],
                          force_cell[2]])
        lever = np.array([0.0, 0.0, -c.tcp_offset_m])
        torque = np.cross(lever, force)
        rng = np.random.default_rng([self._seed, 4, sample])
        noise = np.concatenate([rng.normal(0, c.ft_noise_std_n, 3), rng.normal(0, c.ft_torque_noise_std_nm, 3)])
        return np.concatenate([force, torque]) + self._raw_offset + noise, stamp
