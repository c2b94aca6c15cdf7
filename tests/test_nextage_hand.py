"""The NEXTAGE hand as a Gripper: valve commands over the bridge, a timed stroke, holding judged from the wrist."""

from __future__ import annotations

import numpy as np
import pytest

from hal.errors import DeviceFault, DeviceTimeout, SafetyStop
from hal.interfaces import Clock, ForceTorqueSensor
from hal.nextage.bridge_client import BridgeClient, BridgeConfig, BridgeLeaseHeld
from hal.nextage.bridge_server import BridgeServer, DryRunController, HrpsysController
from hal.nextage.hand import NextageHand, NextageHandConfig
from hal.types import Wrench

KEY = b"nextage-hand-test-key-0123456789"


class ManualClock(Clock):
    def __init__(self):
        self.t = 100.0

    def now(self) -> float:
        return self.t

    def sleep(self, duration_s: float) -> None:
        self.t += duration_s


class Wrist(ForceTorqueSensor):
    def __init__(self):
        self.force_n = np.zeros(3)
        self.reads = 0
        self.dead = False

    def read(self, timeout_s: float) -> Wrench:
        if self.dead:
            raise DeviceTimeout(self.name, f"no wrench within {timeout_s} s")
        self.reads += 1
        return Wrench(self.force_n.copy(), np.zeros(3), 0.0)

    def set_bias(self) -> None:
        pass


@pytest.fixture
def rig():
    controller = DryRunController()
    server = BridgeServer(controller, "127.0.0.1", 0, key=KEY).start()
    bridge = BridgeClient(BridgeConfig(port=server.address[1], reconnect_attempts=0), key=KEY)
    clock, wrist = ManualClock(), Wrist()
    config = NextageHandConfig(stroke_time_s=0.4, open_width_m=0.05, closed_width_m=0.001)
    hand = NextageHand(bridge, clock, wrist, load_threshold_n=1.0, config=config)
    hand.connect()
    yield hand, controller, clock, wrist, server
    server.shutdown()


def test_commands_reach_the_hand_and_the_stroke_is_timed(rig):
    hand, controller, clock, wrist, _ = rig
    assert not hand.is_moving() and hand.width_m() == 0.05  # unknown state: the open width, nominally
    hand.close()
    assert controller.hands["left"] == "closed"
    assert hand.is_moving() and hand.width_m() == 0.001  # nominal: no feedback, even mid-stroke
    clock.sleep(0.39)
    assert hand.is_moving()
    clock.sleep(0.02)
    assert not hand.is_moving()
    hand.open()
    assert controller.hands["left"] == "open" and hand.is_moving() and hand.width_m() == 0.05


def test_holding_is_presumed_before_the_lift_and_judged_from_the_load_after_it(rig):
    hand, _, clock, wrist, _ = rig
    assert not hand.is_holding()  # never closed
    hand.close()
    assert not hand.is_holding()  # still closing
    clock.sleep(0.5)
    assert hand.is_holding() and not hand.holding_known  # presumed: the object still rests in the bin
    assert wrist.reads == 0
    wrist.force_n = np.array([0.0, 0.3, -1.5])  # the harness hangs from the hand
    assert hand.after_lift() is True and hand.holding_known
    assert hand.last_load_n == pytest.approx(np.hypot(0.3, 1.5))
    wrist.force_n = np.array([0.0, 0.0, -0.2])  # it slipped out
    assert hand.is_holding() is False
    hand.open()
    assert not hand.is_holding() and not hand.holding_known and hand.last_load_n is None


def test_an_empty_grasp_is_seen_after_the_lift(rig):
    hand, _, clock, wrist, _ = rig
    hand.close()
    clock.sleep(0.5)
    wrist.force_n = np.array([0.0, 0.0, -0.99])  # just under the 1 N threshold
    assert hand.after_lift() is False
    wrist.dead = True
    with pytest.raises(DeviceTimeout):
        hand.is_holding()  # a wrist that does not answer is an error, not a verdict
    hand.open()
    with pytest.raises(DeviceFault, match="hand open"):
        hand.after_lift()


def test_the_right_hand_and_a_second_cell(rig):
    hand, controller, clock, wrist, server = rig
    right = NextageHand(hand.bridge, clock, wrist, 1.0, NextageHandConfig(side="right"))
    right.close()
    assert controller.hands == {"left": "open", "right": "closed"}
    other = NextageHand(
        BridgeClient(BridgeConfig(port=server.address[1], reconnect_attempts=0), key=KEY), clock, wrist, 1.0
    )
    with pytest.raises(BridgeLeaseHeld):
        other.close()
    assert not other.is_moving()  # nothing was commanded


def test_a_stopped_robot_refuses_hand_commands():
    hrpsys = HrpsysController(module="hal.nextage.robot_api_double", class_name="NextageClient")
    server = BridgeServer(hrpsys, "127.0.0.1", 0, key=KEY).start()
    try:
        bridge = BridgeClient(BridgeConfig(port=server.address[1], reconnect_attempts=0), key=KEY)
        hand = NextageHand(bridge, ManualClock(), Wrist(), 1.0)
        hand.close()
        assert hrpsys.robot._hands.calls == ["gripper_l_close"]
        hrpsys.robot.set_servo_alarm(0, 1)
        with pytest.raises(SafetyStop, match="alarm"):
            hand.open()
        assert hand.width_m() == NextageHandConfig().closed_width_m  # the command did not go out
    finally:
        server.shutdown()


def test_config_is_checked():
    with pytest.raises(ValueError, match="side"):
        NextageHandConfig(side="both")
    with pytest.raises(ValueError, match="stroke_time_s"):
        NextageHandConfig(stroke_time_s=0)
    with pytest.raises(ValueError, match="open_width_m"):
        NextageHandConfig(open_width_m=0.01, closed_width_m=0.02)
    with pytest.raises(ValueError, match="load_threshold_n"):
        NextageHand(None, ManualClock(), Wrist(), load_threshold_n=0.0)
