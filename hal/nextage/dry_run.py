"""`--dry-run` for the NEXTAGE backend: a whole task with every motion planned and played for real.

The bin, camera, gripper and wrist are the fake cell's; the arm is a `DryRunArm`: each
motion is first planned by the NEXTAGE planner (IK, toppra, limit checks), sent over the
XML-RPC bridge (authenticated with a key generated for the run) to a simulated hrpsys
controller on loopback and played there (faster than
real time by `time_scale`), and checked to arrive at the trajectory's end; only then does
the fake arm run it, for the planned duration, so the bin and the cell clock follow the
NEXTAGE timing. Playing blocks the tick for duration / time_scale: acceptable in a dry run,
which is a check, not a cell.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

import numpy as np

from hal.errors import DeviceFault, DeviceTimeout
from hal.interfaces import Arm, WallClock
from hal.nextage.arm import ARRIVED_RAD, NextageArm
from hal.nextage.bridge_client import BridgeClient, BridgeConfig
from hal.nextage.bridge_server import BridgeServer
from hal.nextage.planner import NextagePlanner
from hal.nextage.sim_controller import INITIAL_POSE_DEG, SimController
from hal.types import Motion


@dataclass
class DryRunReport:
    motions: int = 0
    planned_s: dict = field(default_factory=dict)  # motion kind -> planned durations (s)
    max_arrival_error_rad: float = 0.0


class DryRunArm(Arm):
    name = "arm"

    def __init__(self, fake_arm: Arm, nextage_arm: NextageArm, play_timeout_margin_s: float = 2.0):
        self.fake_arm = fake_arm
        self.nextage_arm = nextage_arm
        self.play_timeout_margin_s = play_timeout_margin_s
        self.report = DryRunReport()

    def connect(self) -> None:
        self.nextage_arm.connect()
        self.fake_arm.connect()

    def disconnect(self) -> None:
        self.fake_arm.disconnect()
        self.nextage_arm.disconnect()

    def start_motion(self, motion: Motion) -> None:
        self.nextage_arm.start_motion(motion)  # plans and checks first: raises before anything plays
        deadline = time.monotonic() + self.nextage_arm.planned_duration_s() + self.play_timeout_margin_s
        while self.nextage_arm.poll_motion().state.value == "running":
            if time.monotonic() > deadline:
                self.nextage_arm.stop()
                raise DeviceTimeout(
                    self.name,
                    f"simulated controller still playing {motion.kind} past its "
                    f"planned {self.nextage_arm.planned_duration_s():.2f} s",
                )
            time.sleep(0.005)
        trajectory = self.nextage_arm.last_trajectory
        error = float(np.abs(self.nextage_arm.joint_angles() - trajectory.end).max())
        if error > ARRIVED_RAD:
            raise DeviceFault(self.name, f"{motion.kind} ended {error:.3f} rad from its planned end")
        self.report.motions += 1
        self.report.planned_s.setdefault(motion.kind, []).append(trajectory.duration_s)
        self.report.max_arrival_error_rad = max(self.report.max_arrival_error_rad, error)
        self.fake_arm.start_motion(Motion(motion.kind, motion.waypoints, trajectory.duration_s))

    def pick_problem(self, pick):
        return self.nextage_arm.pick_problem(pick)

    def poll_motion(self):
        return self.fake_arm.poll_motion()

    def stop(self) -> None:
        self.fake_arm.stop()
        self.nextage_arm.stop()

    def tcp_pose(self):
        return self.fake_arm.tcp_pose()


class LoopbackController:
    """A simulated hrpsys controller behind the real bridge server on 127.0.0.1 (ephemeral port)."""

    def __init__(self, planner: NextagePlanner, control_period_s: float):
        # the other groups keep the controller's own initial pose; the arm starts where the planner's home is
        home = {g: np.radians(pose).tolist() for g, pose in INITIAL_POSE_DEG.items()}
        q_home = np.asarray(planner.home_q, dtype=float)
        if planner.config.use_chest_joint:
            home["torso"], q_home = q_home[:1].tolist(), q_home[1:]
        home["larm"] = q_home.tolist()
        self.controller = SimController(control_period_s=control_period_s, initial_pose_rad=home)
        key = os.urandom(32)  # a key of this process's own: the loopback bridge authenticates like the real one
        self.server = BridgeServer(self.controller, host="127.0.0.1", port=0, key=key)
        self.server.start()
        host, port = self.server.address
        self.client = BridgeClient(BridgeConfig(host=host, port=port), key=key)

    def close(self) -> None:
        self.server.shutdown()
        self.controller.close()


def dry_run_arm(fake_arm: Arm, planner: NextagePlanner, time_scale: float) -> tuple[DryRunArm, LoopbackController]:
    loopback = LoopbackController(planner, planner.config.control_period_s)
    arm = NextageArm(planner, loopback.client, WallClock(), time_scale=time_scale)
    return DryRunArm(fake_arm, arm), loopback


def with_dry_run_arm(backend, planner: NextagePlanner, time_scale: float):
    """`backend` (the fake cell) with its arm replaced by a DryRunArm; disconnecting closes the loopback."""
    arm, loopback = dry_run_arm(backend.arm, planner, time_scale)
    backend.arm = arm
    backend.name = "nextage-dry-run"
    disconnect = backend.disconnect

    def disconnect_and_close():
        try:
            disconnect()
        finally:
            loopback.close()

    backend.disconnect = disconnect_and_close
    return backend
