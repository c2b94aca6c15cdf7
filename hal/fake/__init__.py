"""A deterministic fake cell: a simulated bin of wire harnesses behind the HAL interfaces.

`build_fake_backend(...)` wires the devices to one simulated clock and one bin world. Same seed, same
calls -> the same frames, forces and outcomes.
"""

from __future__ import annotations

from core.observation import CameraModel
from hal.fake.arm import FakeArm
from hal.fake.bin import BinWorld
from hal.fake.clock import SimClock
from hal.fake.config import FakeConfig
from hal.fake.devices import FakeCamera, FakeForceTorque, FakeGripper
from hal.fake.referee import FakeReferee
from hal.geometry import BinGeometry, GripperGeometry
from hal.simulated.backend import SimulatedBackend
from hal.simulated.faults import FAULT_KINDS, FaultInjector

__all__ = [
    "FAULT_KINDS",
    "BinWorld",
    "FakeArm",
    "FakeBackend",
    "FakeCamera",
    "FakeConfig",
    "FakeForceTorque",
    "FakeGripper",
    "FakeReferee",
    "FaultInjector",
    "SimClock",
    "build_fake_backend",
]


class FakeBackend(SimulatedBackend):
    """The fake cell's devices; `world` is its `BinWorld`."""


def build_fake_backend(
    config: FakeConfig,
    camera: CameraModel,
    bin_geometry: BinGeometry,
    gripper: GripperGeometry,
    n_objects: int,
    seed: int,
) -> FakeBackend:
    clock = SimClock()
    faults = FaultInjector()
    world = BinWorld(config, bin_geometry, gripper, n_objects, seed, now=clock.now)
    arm = FakeArm(clock, world, faults, config)
    return FakeBackend(
        name="fake",
        camera=FakeCamera(clock, world, camera, faults, config, seed, bin_geometry),
        arm=arm,
        gripper=FakeGripper(clock, world, arm, gripper, faults, config),
        wrist=FakeForceTorque(clock, world, arm, faults, config, seed),
        clock=clock,
        referee=FakeReferee(world),
        world=world,
        faults=faults,
    )
