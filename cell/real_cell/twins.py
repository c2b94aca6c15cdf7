"""The rehearsal's pairs: each real driver with its twin in the fake bin, and the clock they share.

The fake bin decides what the gripper holds and what the wrist feels; these wrappers drive it along with the
real code path, so that the real drivers see what a real cell would show them.
"""

from __future__ import annotations

import time

import numpy as np

from hal.interfaces import Arm, Clock, Gripper
from hal.robotiq import registers
from hal.robotiq.driver import STROKES_M, RobotiqGripper
from hal.robotiq.simulated import SimulatedRobotiq
from hal.types import Motion, MotionProgress, MotionState


class PacedClock(Clock):
    """The fake bin's simulated clock, advanced with the wall clock (`speed` simulated seconds per second);
    after each step it refreshes the wrist load the simulated sensor streams."""

    def __init__(self, sim_clock, speed: float, on_step=None):
        self.sim_clock, self.speed, self.on_step = sim_clock, speed, on_step

    def now(self) -> float:
        return self.sim_clock.now()

    def sleep(self, duration_s: float) -> None:
        time.sleep(max(0.0, duration_s) / self.speed)
        self.sim_clock.sleep(duration_s)
        if self.on_step is not None:
            self.on_step()

    def add_compute_time(self, duration_s: float) -> None:
        self.sim_clock.sleep(duration_s)  # the wall clock has spent it already


class Paired:
    """A real device's driver, and its twin in the fake bin driven along with it."""

    def __init__(self, real, fake):
        self.real, self.fake = real, fake

    def connect(self) -> None:
        self.real.connect()
        self.fake.connect()

    def disconnect(self) -> None:
        try:
            self.real.disconnect()
        finally:
            self.fake.disconnect()


class RehearsalArm(Paired, Arm):
    """The real arm's code path (`NextageArm` to the robot PC double); the fake arm moves the fake bin along."""

    name = "arm"

    def joint_angles(self) -> np.ndarray:
        return self.real.joint_angles()

    def start_motion(self, motion: Motion) -> None:
        self.real.start_motion(motion)  # plans and sends first: raises before the fake bin moves
        self.fake.start_motion(Motion(motion.kind, motion.waypoints, self.real.last_trajectory.duration_s))

    def poll_motion(self) -> MotionProgress:
        real, fake = self.real.poll_motion(), self.fake.poll_motion()
        if real.state is MotionState.DONE and fake.state is MotionState.RUNNING:
            return fake  # the robot has arrived; the fake bin's arm finishes the same motion
        return real

    def stop(self) -> None:
        try:
            self.real.stop()
        finally:
            self.fake.stop()

    def tcp_pose(self):
        return self.real.tcp_pose()

    def pick_problem(self, pick):
        return self.real.pick_problem(pick)


class RehearsalGripper(Paired, Gripper):
    """A gripper driver over its double; the fake gripper closes in the fake bin, which decides what it holds."""

    name = "gripper"

    def open(self) -> None:
        self.fake.open()
        self.real.open()

    def close(self) -> None:
        self.fake.close()
        self.real.close()

    def is_moving(self) -> bool:
        return self.real.is_moving() or self.fake.is_moving()

    def width_m(self) -> float:
        return self.real.width_m()

    def is_holding(self) -> bool:
        return self.real.is_holding()

    def after_lift(self) -> None:
        self.real.after_lift()


class RehearsalRobotiq(RehearsalGripper):
    """The Robotiq driver against its simulated device, whose fingers stop where the fake bin's harness is."""

    def __init__(self, driver: RobotiqGripper, fake: Gripper, device: SimulatedRobotiq, world):
        super().__init__(driver, fake)
        self.device, self.world = device, world
        self._stroke_m = STROKES_M[driver.config.model]

    def close(self) -> None:
        self.fake.close()
        self._follow_fake_bin()
        self.real.close()

    def is_moving(self) -> bool:
        self._follow_fake_bin()
        return super().is_moving()

    def is_holding(self) -> bool:
        self._follow_fake_bin()
        return super().is_holding()

    def _follow_fake_bin(self) -> None:
        # a harness between the fingers stops them at its width; once it is gone (placed, slipped) they close
        if self.world.held_ids:
            share = 1.0 - min(1.0, self.fake.width_m() / self._stroke_m)
            self.device.object_position = int(round(registers.FULL_SCALE * share))
        else:
            self.device.object_position = None
