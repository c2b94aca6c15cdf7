"""A physics-simulated cell: MuJoCo harness piles behind the HAL interfaces.

`build_sim_backend(...)` builds one settled bin and wires the devices to it and to one physics clock
(`sleep(dt)` steps the physics; measured planning time counts on it without stepping). Same seed, same
calls -> the same frames, forces and outcomes, however fast the machine plans.
`SimBackend.snapshot()` / `restore()` replay from a saved physics state (every action on the same pile
and grasp); `load_scene(placements)` puts hand-built harnesses in the bin (`hal.sim.handmade`).

Modules: config (SimConfig), harness (rest shapes, segment trees), drop (initial packing), shuffle (the
stir of a reloaded bin), scene (MjSpec model), world (data, stepping, welds, parking, snapshots), delivery
(what a place took out), clock, camera (mj_multiRay), trajectory (arm motion sources: Cartesian, NEXTAGE
planner), arm, grasp (what the fingers close on), devices (gripper, wrist F/T), referee. What the devices do
alike on the fake cell (state machines, faults, config checks) is in `hal.simulated`.

Physics (MuJoCo 4.x, no plugins): each harness a tree of 6 cm capsules, free root at the first junction,
ball joints with stiffness EI/l towards the coiled rest shape, box connectors the size of the real housings
(what catches on a straight lift) and clip tabs; 4 ms steps,
`discrete` integrator, CG (tolerance 1e-4), elliptic cones, geom solref 8 ms, sleeping islands on,
speculative contacts while a bin settles; a diverged state raises `DeviceFault` (auto-reset off).
"""

from __future__ import annotations

from core.observation import CameraModel
from hal.errors import DeviceFault
from hal.geometry import BinGeometry, GripperGeometry
from hal.sim.arm import SimArm
from hal.sim.camera import SimCamera
from hal.sim.clock import PhysicsClock
from hal.sim.config import HARNESS_KINDS, SimConfig
from hal.sim.devices import SimForceTorque, SimGripper
from hal.sim.referee import SimReferee
from hal.sim.scene import Placement
from hal.sim.trajectory import CartesianSource, NextageSource, TrajectorySource
from hal.sim.world import AttemptRecord, SimWorld, Snapshot
from hal.simulated.backend import SimulatedBackend
from hal.simulated.faults import FAULT_KINDS, FaultInjector

__all__ = [
    "FAULT_KINDS",
    "HARNESS_KINDS",
    "AttemptRecord",
    "CartesianSource",
    "NextageSource",
    "PhysicsClock",
    "SimArm",
    "SimBackend",
    "SimCamera",
    "SimConfig",
    "SimForceTorque",
    "SimGripper",
    "SimReferee",
    "SimWorld",
    "Snapshot",
    "Placement",
    "TrajectorySource",
    "build_sim_backend",
]


class SimBackend(SimulatedBackend):
    """The physics-simulated cell's devices; `world` is its `SimWorld`."""

    def snapshot(self) -> tuple:
        """The whole cell now; only while the arm and gripper are still (a motion is not part of it)."""
        if not self.arm.is_idle or self.gripper.is_moving():
            raise DeviceFault("sim", "snapshot only while the arm and the gripper are still")
        source = self.arm.source.save() if hasattr(self.arm.source, "save") else None
        return self.world.snapshot(), self.clock.save(), source

    def load_scene(self, placements: list[Placement], settle: bool = True) -> None:
        """Replace the bin by exactly these harnesses (hand-built scenes); the gripper lets go."""
        self.world.load(placements, settle)
        self.clock.resync()
        self.arm.resync()
        self.gripper.resync()

    def restore(self, saved: tuple) -> None:
        snapshot, times, source = saved
        if source is not None:
            self.arm.source.load(source)
        self.world.restore(snapshot)
        self.clock.load(times)
        self.arm.resync()
        self.gripper.resync()


def build_sim_backend(
    config: SimConfig,
    camera: CameraModel,
    bin_geometry: BinGeometry,
    gripper: GripperGeometry,
    n_objects: int,
    seed: int,
    trajectory_source: TrajectorySource | None = None,
) -> SimBackend:
    """A settled bin of `n_objects` harnesses and its devices.

    `trajectory_source` overrides the config's (`nextage`: the NEXTAGE planner's IK and timing, the gripper
    driven by forward kinematics; `cartesian`: uniform speed along the waypoints, as the fake arm).
    """
    faults = FaultInjector()
    world = SimWorld(config, bin_geometry, gripper, n_objects, seed)
    clock = PhysicsClock(world)
    source = trajectory_source or _source_from_config(config)
    if hasattr(source, "start_pose"):
        world.set_gripper_pose(source.start_pose())  # the robot's own home, not the config's
    device_time = clock.device_time()  # physics time: planning time does not move the devices
    arm = SimArm(world, device_time, faults, config, source)
    grip = SimGripper(world, device_time, arm, gripper, faults, config)

    def after_reload():
        clock.resync()
        arm.resync()
        grip.resync()

    return SimBackend(
        name="sim",
        camera=SimCamera(world, clock, camera, faults, config, seed, bin_geometry),
        arm=arm,
        gripper=grip,
        wrist=SimForceTorque(world, device_time, faults, config, seed),
        clock=clock,
        referee=SimReferee(world, after_reload),
        world=world,
        faults=faults,
    )


def _source_from_config(config: SimConfig) -> TrajectorySource:
    if config.trajectory_source == "nextage":
        from hal.sim.trajectory import nextage_source

        return nextage_source(config)
    return CartesianSource(config)
