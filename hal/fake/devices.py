"""Fake camera, gripper and wrist force/torque sensor over the simulated bin."""

from __future__ import annotations

import numpy as np

from core.observation import CameraModel
from hal.fake.bin import BinWorld
from hal.fake.clock import SimClock
from hal.fake.config import FakeConfig
from hal.fake.render import DepthRenderer
from hal.geometry import GripperGeometry
from hal.interfaces import Arm
from hal.simulated.camera import SimulatedCamera
from hal.simulated.faults import FaultInjector
from hal.simulated.gripper import SimulatedGripper
from hal.simulated.wrist import SimulatedWrist


class FakeCamera(SimulatedCamera):
    def __init__(
        self,
        clock: SimClock,
        world: BinWorld,
        camera: CameraModel,
        faults: FaultInjector,
        config: FakeConfig,
        seed: int,
        bin_geometry,
    ):
        self.renderer = DepthRenderer(camera, bin_geometry, config)
        super().__init__(clock, camera, faults, config, seed, effects=self.renderer)
        self._world = world
        self._cache: tuple[int, np.ndarray, np.ndarray] | None = None  # (world version, depth, ids)

    def render_clean(self) -> tuple[np.ndarray, np.ndarray]:
        """Noise-free depth and harness-id map of the bin as it is now (cached while nothing changes)."""
        version = self._world.version
        if self._cache is None or self._cache[0] != version:
            depth, ids = self.renderer.render_clean(self._world.visible_harnesses())
            self._cache = (version, depth, ids)
        self._world.last_id_map = self._cache[2]
        return self._cache[1], self._cache[2]


class FakeGripper(SimulatedGripper):
    def __init__(
        self,
        clock: SimClock,
        world: BinWorld,
        arm: Arm,
        geometry: GripperGeometry,
        faults: FaultInjector,
        config: FakeConfig,
    ):
        super().__init__(clock, arm, geometry, faults, config)
        self._world = world
        self._closed = False
        self._grip_width_m = 0.0

    def open(self) -> None:
        self._world.open_at(self._arm.tcp_pose())
        self._closed = False
        self._move_to(self._geometry.opening_m)

    def close(self) -> None:
        if self._closed and self._world.held_ids:
            return  # already holding: closing again changes nothing
        force_empty = self._faults.take("empty_grasp")
        self._grip_width_m = self._world.close_at(self._arm.tcp_pose(), force_empty=force_empty)
        self._closed = True
        self._move_to(self._grip_width_m)

    def is_moving(self) -> bool:
        return self._clock.now() < self._end_s

    def _target_m(self) -> float:
        if self._closed and not self._world.held_ids:
            return 0.0  # what it held left the fingers (placed, slipped): they close fully
        return self._to_m

    def is_holding(self) -> bool:
        return self._closed and not self.is_moving() and bool(self._world.held_ids)


class FakeForceTorque(SimulatedWrist):
    """Wrist F/T: the weight of what hangs from the gripper and the pull of what it still drags."""

    def __init__(
        self, clock: SimClock, world: BinWorld, arm: Arm, faults: FaultInjector, config: FakeConfig, seed: int
    ):
        super().__init__(clock, faults, config, seed)
        self._world = world
        self._arm = arm

    def hanging_load(self) -> tuple[np.ndarray, float]:
        pose = self._arm.tcp_pose()
        return self._world.hanging_force_n(pose), pose.yaw_rad
