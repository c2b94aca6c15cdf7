"""The bridge's HrpsysController, unchanged, against the robot-side API double: in this process (its
hrpsys conventions, fault knobs, forward kinematics) and as a Python 2.7 server process driven by the
cell's client through a whole motion."""

from __future__ import annotations

import json
import os
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hal.errors import DeviceFault, SafetyStop
from hal.nextage import robot_api_double as double
from hal.nextage.bridge_client import BridgeClient, BridgeConfig
from hal.nextage.bridge_server import FAULT_CONTROLLER, BridgeServer, ControllerError, HrpsysController
from hal.nextage.model import URDF_PATH
from tests.test_bridge import PYTHON2

ROOT = Path(__file__).resolve().parents[1]
SERVER_FILE = ROOT / "hal" / "nextage" / "bridge_server.py"
KEY = b"hrpsys-double-shared-key-0123456789"
DOUBLE = "hal.nextage.robot_api_double"


def controller(**kwargs) -> HrpsysController:
    return HrpsysController(module=DOUBLE, class_name="NextageClient", **kwargs)


@pytest.fixture
def served():
    hrpsys = controller()
    server = BridgeServer(hrpsys, "127.0.0.1", 0, key=KEY).start()
    client = BridgeClient(BridgeConfig(port=server.address[1], reconnect_attempts=0), key=KEY)
    yield hrpsys, client
    server.shutdown()


def test_the_naming_service_is_set_before_the_client_is_created():
    hrpsys = controller()
    assert double.rtm.seen[-1] == ("nextage", 15005)  # what initCORBA found when the constructor ran
    assert hrpsys.robot.init_args == ("RobotHardware0", "/opt/jsk/etc/NEXTAGE/model/main.wrl")
    with pytest.raises(double.CorbaError, match="naming service unreachable at nextage:2809"):
        controller(nameserver_port=2809)
    with pytest.raises(double.CorbaError, match="RTC 'HiroNX"):
        controller(robot_name="HiroNX(Robot)0")  # the simulator's name is not the real robot's


def test_servo_on_is_confirmed_with_is_servo_on(served):
    hrpsys, client = served
    hrpsys.robot.fail_servo_power()
    with pytest.raises(DeviceFault, match="servoOn returned but the servos are off"):
        client.servo_on()
    with pytest.raises(ControllerError) as raised:
        hrpsys.servo_on()
    assert raised.value.code == FAULT_CONTROLLER
    hrpsys.robot.fail_servo_power(False)
    client.servo_on()
    assert client.status().servo_on


def test_chest_and_arm_play_together_busy_is_per_group_and_stop_holds(served, wait_until):
    hrpsys, client = served
    client.connect()
    client.servo_on()
    torso, larm = client.joint_angles("torso"), client.joint_angles("larm")
    client.play("torso", [torso + 0.2], [0.6])
    client.play("larm", [larm + 0.3], [0.6])  # the sequencer is not empty, but larm is idle: accepted
    with pytest.raises(DeviceFault, match="larm is still playing"):
        client.play("larm", [larm], [0.6])
    time.sleep(0.2)
    moved = client.joint_angles("larm")
    assert np.all(moved > larm + 0.01) and client.joint_angles("torso")[0] > torso[0] + 0.01
    client.stop()
    held = client.joint_angles("larm")
    time.sleep(0.1)
    np.testing.assert_allclose(client.joint_angles("larm"), held)
    assert not client.status().moving
    np.testing.assert_allclose(client.commanded_angles("larm"), held)  # the double tracks exactly
    client.play("larm", [larm], [0.1])  # after stop() the group is free again
    assert wait_until(lambda: not client.status().moving)
    np.testing.assert_allclose(client.joint_angles("larm"), larm, atol=1e-9)


def test_an_unknown_group_is_refused_by_the_bridge_the_sequencer_would_ignore_it(served):
    hrpsys, client = served
    client.servo_on()
    assert hrpsys.robot.playPatternOfGroup("tail", [[0.0]], [1.0]) is True  # silently nothing
    with pytest.raises(DeviceFault, match="unknown group"):
        client.play("tail", [[0.0]], [1.0])
    with pytest.raises(double.BadParam):
        hrpsys.robot.playPatternOfGroup("larm", [[0.0] * 5], [1.0])


def test_estop_and_servo_alarm_are_safety_stops(served):
    hrpsys, client = served
    client.servo_on()
    larm = client.joint_angles("larm")
    client.play("larm", [larm + 0.5], [2.0])
    time.sleep(0.1)
    hrpsys.robot.press_estop()
    with pytest.raises(SafetyStop, match="emergency stop"):
        client.status()
    held = client.joint_angles("larm")
    time.sleep(0.1)
    np.testing.assert_allclose(client.joint_angles("larm"), held)  # the brakes hold
    with pytest.raises(SafetyStop):
        client.play("larm", [larm], [1.0])
    with pytest.raises(SafetyStop):
        client.hand_open("left")  # no valve moves while the robot is stopped
    with pytest.raises(DeviceFault, match="servos are off"):
        client.servo_on()  # servoOn cannot power a robot with the e-stop pressed
    hrpsys.robot.release_estop()
    client.servo_on()
    hrpsys.robot.set_servo_alarm(3, 0x40)
    with pytest.raises(SafetyStop, match="joint 3 alarm 0x40"):
        client.status()


def test_hands_go_through_the_hands_object(served):
    hrpsys, client = served
    client.hand_close("left")
    client.hand_open("right")
    assert hrpsys.robot._hands.calls == ["gripper_l_close", "gripper_r_open"]
    assert hrpsys.robot._hands.state == {"left": "closed", "right": "open"}
    assert hrpsys.robot.deprecated_calls == []
    with pytest.raises(DeviceFault, match="unknown hand"):
        client.hand_open("middle")


def test_the_doubles_pose_is_the_urdfs_forward_kinematics(served, wait_until):
    """The start-up check's two sides agree: the double's getCurrentPose and Pinocchio on the project URDF."""
    hrpsys, client = served
    model = pin.buildModelFromUrdf(str(URDF_PATH))
    data = model.createData()
    rng = np.random.default_rng(3)
    for _ in range(5):
        client.servo_on()
        chest, larm, rarm = rng.uniform(-0.8, 0.8, 1), rng.uniform(-0.8, 0.8, 6), rng.uniform(-0.8, 0.8, 6)
        for group, angles in (("torso", chest), ("larm", larm), ("rarm", rarm)):
            client.play(group, [angles], [0.05])
        assert wait_until(lambda: not client.status().moving)
        q = pin.neutral(model)
        names = ["CHEST_JOINT0", *[f"LARM_JOINT{i}" for i in range(6)], *[f"RARM_JOINT{i}" for i in range(6)]]
        for name, angle in zip(names, np.concatenate([chest, larm, rarm]), strict=True):
            q[model.joints[model.getJointId(name)].idx_q] = angle
        pin.framesForwardKinematics(model, data, q)
        for arm, link in (("larm", "LARM_JOINT5_Link"), ("rarm", "RARM_JOINT5_Link")):
            expected = data.oMf[model.getFrameId(link)].homogeneous
            np.testing.assert_allclose(client.tcp_pose(arm), expected, atol=1e-9)
    hrpsys.robot.pose_function = lambda lname, angles: [2.0] * 16  # a test may inject its own pose
    assert client.tcp_pose("larm")[0, 0] == 2.0


# ---- the bridge under Python 2.7, driving the double, from this client ------------------------


def _spawn(key_file, *extra, knobs=None):
    env = dict(os.environ, ROBOT_API_DOUBLE_KNOBS=json.dumps(knobs or {}))
    env.pop("PYTHONPATH", None)  # the robot PC's Python: bridge_server.py and the double beside it
    return subprocess.Popen(
        [PYTHON2, str(SERVER_FILE), "--port", "0", "--key-file", str(key_file), "--robot-module", "robot_api_double"]
        + list(extra),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def _first_line(process, timeout_s=15.0):
    lines = []
    reader = threading.Thread(target=lambda: lines.append(process.stdout.readline()), daemon=True)
    reader.start()
    reader.join(timeout_s)
    return lines[0].strip() if lines else ""


@pytest.fixture
def key_file(tmp_path):
    path = tmp_path / "bridge.key"
    path.write_bytes(KEY)
    path.chmod(0o600)
    return path


@pytest.mark.skipif(PYTHON2 is None, reason="python2.7 is not installed here: the robot PC's bridge is not run")
def test_python27_bridge_drives_the_double_through_a_whole_motion(key_file):
    process = _spawn(key_file, "--watchdog", "2.0")
    try:
        line = _first_line(process)
        assert line.startswith("bridge listening on 127.0.0.1:"), process.stderr.read() if not line else line
        client = BridgeClient(BridgeConfig(port=int(line.rsplit(":", 1)[1])), key=KEY)
        info = client.connect()  # version handshake, session, lease
        assert info["version"] == 2 and info["server"] == "harness-bridge"
        client.servo_on()
        assert client.status().servo_on
        start = client.joint_angles("larm")
        target = start + np.array([0.3, -0.2, 0.2, 0.1, -0.1, 0.2])
        client.play("larm", [start + (target - start) / 2, target], [0.4, 0.4])
        samples = []
        t0 = time.monotonic()
        while time.monotonic() - t0 < 0.6:
            samples.append(client.joint_angles("larm")[0])
            time.sleep(0.05)
        assert len(set(np.round(samples, 6))) >= 4, "the actual angles change over time"
        assert np.all(np.diff(samples) >= -1e-9) and client.status().moving
        client.stop()
        held = client.joint_angles("larm")
        assert not client.status().moving and held[0] < target[0] - 0.01
        time.sleep(0.1)
        np.testing.assert_allclose(client.joint_angles("larm"), held)
        client.hand_close("left")
        client.hand_open("left")
        pose = client.tcp_pose("larm")
        assert pose.shape == (4, 4) and np.allclose(pose[3], [0, 0, 0, 1])
        np.testing.assert_allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-9)
        client.servo_off()
        assert not client.status().servo_on
        client.release()
    finally:
        process.kill()
        process.wait(5)
        process.stdout.close()
        process.stderr.close()


@pytest.mark.skipif(PYTHON2 is None, reason="python2.7 is not installed here: the robot PC's bridge is not run")
def test_python27_bridge_reports_an_unreachable_naming_service_and_an_estop(key_file, wait_until):
    process = _spawn(key_file, "--nameserver-host", "nextage-typo")
    try:
        assert process.wait(20) == 3
        assert "naming service unreachable at nextage-typo:15005" in process.stderr.read()
    finally:
        process.stdout.close()
        process.stderr.close()
    process = _spawn(key_file, "--watchdog", "0", knobs={"estop_after_s": 1.0})
    try:
        line = _first_line(process)
        client = BridgeClient(BridgeConfig(port=int(line.rsplit(":", 1)[1])), key=KEY)
        client.connect()
        client.servo_on()
        client.play("larm", [client.joint_angles("larm") + 0.5], [5.0])
        assert wait_until(lambda: client.status(check=False).safety_stop, timeout_s=5.0)
        with pytest.raises(SafetyStop, match="dropped out"):
            client.status()
    finally:
        process.kill()
        process.wait(5)
        process.stdout.close()
        process.stderr.close()


def test_go_initial_plays_every_group_to_hironxs_initial_pose(served, wait_until):
    hrpsys, client = served
    client.servo_on()
    client.go_initial(0.2)
    with pytest.raises(DeviceFault, match="busy"):
        client.play("larm", [client.joint_angles("larm")], [0.1])
    assert wait_until(lambda: not client.status().moving)
    np.testing.assert_allclose(np.degrees(client.joint_angles("larm")), double.INITIAL_POSE_DEG[3], atol=1e-9)
    np.testing.assert_allclose(np.degrees(client.joint_angles("rarm")), double.INITIAL_POSE_DEG[2], atol=1e-9)
