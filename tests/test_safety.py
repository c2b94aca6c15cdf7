"""The safety supervisor: fence, force limit, latching, watchdog."""

import time

import numpy as np
import pytest

from cell.config import CellConfig
from cell.safety import FenceViolation, SafetyConfig, SafetySupervisor, first_point_outside, workspace_fence
from core.actions import ACTIONS
from core.poses import TcpPose
from hal import primitives
from hal.errors import SafetyStop
from hal.interfaces import Arm, ForceTorqueSensor
from hal.types import Motion, MotionProgress, MotionState, Wrench

CONFIG = CellConfig()
FENCE = workspace_fence(CONFIG.bin, CONFIG.pick, SafetyConfig())


class ScriptedArm(Arm):
    """Records commands; runs until told otherwise."""

    def __init__(self, pose=TcpPose(0.45, 0.0, 0.45, 0.0)):
        self.pose, self.started, self.stops, self.state = pose, [], 0, MotionState.IDLE

    def start_motion(self, motion):
        self.started.append(motion.kind)
        self.state = MotionState.RUNNING

    def poll_motion(self):
        return MotionProgress(self.state, self.started[-1] if self.started else None, 0.5)

    def stop(self):
        self.stops += 1
        self.state = MotionState.STOPPED

    def tcp_pose(self):
        return self.pose


class ScriptedWrist(ForceTorqueSensor):
    def __init__(self, force_n=0.8):
        self.force_n = force_n

    def read(self, timeout_s):
        return Wrench(np.array([0.0, 0.0, self.force_n]), np.zeros(3), time.monotonic())

    def set_bias(self):
        pass


def supervisor(force_n=0.8, config=SafetyConfig()):
    arm, wrist = ScriptedArm(), ScriptedWrist(force_n)
    return SafetySupervisor(arm, wrist, FENCE, config), arm, wrist


def test_every_action_of_a_pick_over_the_bin_stays_inside_the_fence():
    helix = CONFIG.helix
    for x in np.linspace(0.35, 0.70, 5):
        for y in np.linspace(-0.13, 0.26, 5):
            grasp = TcpPose(x, y, 0.01, 0.3)
            lifted = TcpPose(x, y, helix.start_height_m, 0.3)
            for action in ACTIONS[1:]:
                path = np.array(
                    [p.position for p in (lifted, *primitives.helix_path(lifted, helix, action.helix_angle_rad))]
                )
                assert first_point_outside(path, FENCE, 0.01) is None, (x, y, action.name)
            place = primitives.place(lifted, CONFIG.pick)
            path = np.array([p.position for p in (lifted, *place.waypoints)])
            assert first_point_outside(path, FENCE, 0.01) is None
            approach = primitives.approach(TcpPose(0.3, 0.45, 0.25, 0.0), grasp, CONFIG.pick)
            path = np.array([p.position for p in (TcpPose(0.3, 0.45, 0.25, 0.0), *approach.waypoints)])
            assert first_point_outside(path, FENCE, 0.01) is None


@pytest.mark.parametrize(
    "target, why",
    [
        (TcpPose(0.525, 0.065, -0.01, 0.0), "into the bin floor"),
        (TcpPose(1.2, 0.065, 0.3, 0.0), "far in front of the bin"),
        (TcpPose(0.30, 0.45, 0.05, 0.0), "down to the table beside the output bin"),
    ],
)
def test_paths_leaving_the_fence_are_refused_before_moving(target, why):
    safety, arm, _ = supervisor()
    with pytest.raises(FenceViolation, match="leaves the workspace fence"):
        safety.start_motion(Motion("waypoints", (target,)))
    assert arm.started == [], why


def test_a_chord_through_forbidden_space_is_refused_even_with_legal_ends():
    safety, arm, _ = supervisor()
    arm.pose = TcpPose(0.525, 0.065, 0.02, 0.0)  # low in the bin: the straight line to the output bin cuts the wall
    with pytest.raises(FenceViolation):
        safety.start_motion(Motion("waypoints", (TcpPose(0.30, 0.45, 0.25, 0.0),)))
    assert arm.started == []


def test_wrist_force_over_the_limit_stops_and_latches():
    safety, arm, wrist = supervisor(force_n=0.8)
    safety.start_motion(primitives.lift(TcpPose(0.5, 0.05, 0.02, 0.0), CONFIG.helix))
    assert safety.poll_motion().state is MotionState.RUNNING
    wrist.force_n = 45.0
    with pytest.raises(SafetyStop, match="protective stop: wrist force 45.0 N"):
        safety.poll_motion()
    assert arm.stops == 1
    wrist.force_n = 0.8
    with pytest.raises(SafetyStop, match="operator must reset"):  # latched: no automatic restart
        safety.start_motion(primitives.lift(TcpPose(0.5, 0.05, 0.02, 0.0), CONFIG.helix))
    safety.reset()
    safety.start_motion(primitives.lift(TcpPose(0.5, 0.05, 0.02, 0.0), CONFIG.helix))
    assert arm.started == ["lift", "lift"]


def test_watchdog_holds_the_arm_when_the_tree_stops_ticking():
    safety, arm, _ = supervisor(config=SafetyConfig(heartbeat_timeout_s=0.5))
    safety.start_motion(primitives.lift(TcpPose(0.5, 0.05, 0.02, 0.0), CONFIG.helix))
    assert not safety.check_watchdog(time.monotonic() + 0.2)
    assert safety.check_watchdog(time.monotonic() + 0.8)
    assert arm.stops == 1 and "watchdog" in safety.latched_reason


def test_watchdog_thread_trips_on_wall_time():
    safety, arm, _ = supervisor(config=SafetyConfig(heartbeat_timeout_s=0.1))
    safety._want_watchdog = True
    safety.connect()
    try:
        safety.start_motion(primitives.lift(TcpPose(0.5, 0.05, 0.02, 0.0), CONFIG.helix))
        deadline = time.monotonic() + 2.0
        while arm.stops == 0 and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        safety.disconnect()
    assert arm.stops >= 1 and "watchdog" in safety.latched_reason


def test_an_idle_arm_never_trips_the_watchdog():
    safety, arm, _ = supervisor(config=SafetyConfig(heartbeat_timeout_s=0.5))
    assert not safety.check_watchdog(time.monotonic() + 10.0)
    assert arm.stops == 0
