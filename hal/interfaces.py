"""Hardware interfaces the behaviour tree talks to. Backends (fake, sim, nextage) implement them.

Rules every backend keeps:
- `connect()` before use, `disconnect()` after; both safe to call twice.
- Commands that move (`Arm.start_motion`, `Gripper.open/close`) return at once; progress is polled.
- Blocking reads take a timeout and raise `hal.errors.DeviceTimeout` when it runs out.
- Failures are `hal.errors.HalError` subclasses, never bare exceptions.
"""

from __future__ import annotations

import abc
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

from core.observation import DepthFrame
from core.poses import TcpPose
from hal.types import Motion, MotionProgress, Wrench

if TYPE_CHECKING:
    from hal.primitives import PickSteps


class Device(abc.ABC):
    name = "device"

    def connect(self) -> None:
        """Open the connection and configure the device."""

    def disconnect(self) -> None:
        """Release the device; safe to call when never connected."""


class Clock(abc.ABC):
    """Monotonic time. A real cell runs on the wall clock; fake and sim backends on simulated time."""

    @abc.abstractmethod
    def now(self) -> float: ...

    @abc.abstractmethod
    def sleep(self, duration_s: float) -> None:
        """Let `duration_s` pass: a real sleep, or advancing simulated time (and the world with it)."""

    def add_compute_time(self, duration_s: float) -> None:
        """Account for computation measured on the wall clock (planning; a camera accounts for its own scan).

        A simulated clock advances by it so that PPH counts thinking time too; a wall
        clock has already spent it.
        """
        self.sleep(duration_s)


class WallClock(Clock):
    def now(self) -> float:
        return time.monotonic()

    def sleep(self, duration_s: float) -> None:
        time.sleep(max(0.0, duration_s))

    def add_compute_time(self, duration_s: float) -> None:
        pass


class DepthCamera(Device):
    name = "camera"

    @abc.abstractmethod
    def capture(self, timeout_s: float) -> DepthFrame:
        """One top-down depth frame (metres, float32, NaN where there is no data)."""


class Arm(Device):
    """Moves the TCP through a `Motion`'s waypoints, one motion at a time, without blocking."""

    name = "arm"

    @abc.abstractmethod
    def start_motion(self, motion: Motion) -> None:
        """Check the whole motion and start it; raises `Unreachable` (nothing moved) or `SafetyStop`."""

    @abc.abstractmethod
    def poll_motion(self) -> MotionProgress:
        """Progress of the last motion; raises `DeviceFault` / `SafetyStop` if it failed."""

    @abc.abstractmethod
    def stop(self) -> None:
        """Stop now and hold position. Never raises for an arm that is already still."""

    @abc.abstractmethod
    def tcp_pose(self) -> TcpPose: ...

    def pick_problem(self, pick: PickSteps) -> str | None:
        """Why the whole pick cannot be planned from where the arm is now, or None if it can.

        Lets the policy pass over a grasp the arm cannot carry out before anything moves. This
        default plans nothing ahead (the fake and simulated grippers reach their whole box);
        `start_motion` checks every motion in any case.
        """
        return None


class Gripper(Device):
    name = "gripper"

    @abc.abstractmethod
    def open(self) -> None:
        """Start opening the fingers fully; whatever they held is let go."""

    @abc.abstractmethod
    def close(self) -> None:
        """Start closing the fingers; they stop on what lies between them."""

    @abc.abstractmethod
    def is_moving(self) -> bool:
        """True while the fingers are still travelling after an `open` or `close`."""

    @abc.abstractmethod
    def width_m(self) -> float:
        """The gap between the fingers now."""

    @abc.abstractmethod
    def is_holding(self) -> bool:
        """True when the fingers stopped on something."""

    def after_lift(self) -> None:
        """The arm has lifted what the gripper closed on: a gripper that cannot feel what it holds (no width
        feedback) judges `is_holding` from the wrist load from now on. Others need not do anything."""


class ForceTorqueSensor(Device):
    """The wrist force/torque sensor between the arm's flange and the gripper."""

    name = "wrist_ft"

    @abc.abstractmethod
    def read(self, timeout_s: float) -> Wrench:
        """The newest wrench, bias removed."""

    @abc.abstractmethod
    def set_bias(self) -> None:
        """Take the current reading as zero (done with the gripper empty and still)."""


class BinReferee(abc.ABC):
    """Ground truth a fake or simulated cell knows and a real one does not (there: an operator)."""

    @abc.abstractmethod
    def objects_in_bin(self) -> int: ...

    @abc.abstractmethod
    def last_placed_count(self) -> int:
        """How many harnesses the last `place` motion delivered to the output bin."""

    @abc.abstractmethod
    def reload_bin(self, n_objects: int) -> None:
        """Refill the bin to `n_objects` harnesses and shuffle it (the randomized task)."""


@dataclass
class Backend:
    """One cell's devices, chosen by name from config (`fake`, later `sim`, `nextage`)."""

    name: str
    camera: DepthCamera
    arm: Arm
    gripper: Gripper
    wrist: ForceTorqueSensor
    clock: Clock
    referee: BinReferee | None = None

    def devices(self) -> tuple[Device, ...]:
        return (self.camera, self.arm, self.gripper, self.wrist)

    def connect(self) -> None:
        for device in self.devices():
            device.connect()

    def disconnect(self) -> None:
        for device in self.devices():
            try:
                device.disconnect()
            except Exception:
                pass
