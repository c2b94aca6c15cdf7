"""The Robotiq 2F driver against a simulated device that implements the gripper's Modbus register map."""

from __future__ import annotations

import time

import pytest

from hal.errors import DeviceFault, DeviceTimeout
from hal.robotiq import registers as reg
from hal.robotiq.driver import RobotiqConfig, RobotiqGripper
from hal.robotiq.simulated import SimulatedRobotiq


@pytest.fixture
def device():
    with SimulatedRobotiq() as simulated:
        yield simulated


@pytest.fixture
def gripper(device):
    driver = RobotiqGripper(RobotiqConfig(port=device.url))
    driver.connect()
    yield driver
    driver.disconnect()


def wait_until_still(gripper, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while gripper.is_moving():
        assert time.monotonic() < deadline, "the fingers never stopped"
        time.sleep(0.02)


def test_requests_and_status_follow_the_register_map():
    request = reg.Request(activate=True, go_to=True, position=0xC8, speed=0xFF, force=0x40)
    assert request.to_registers() == [0x0900, 0x00C8, 0xFF40]
    status = reg.Status.from_registers([0xB900, 0x0EC8, 0xB428])
    assert (status.activated, status.going, status.activation, status.object) == (True, True, 3, 2)
    assert (status.fault, status.requested_position, status.position, status.current) == (0x0E, 0xC8, 0xB4, 0x28)
    assert reg.Status.from_registers(status.to_registers()) == status
    with pytest.raises(ValueError, match="position request 300"):
        reg.Request(position=300).to_registers()


def test_connect_activates_the_gripper(device, gripper):
    status = device.status()
    assert status.activation == reg.ACTIVATION_COMPLETE and status.activated
    assert gripper.width_m() == pytest.approx(0.085)


def test_closing_on_an_object_reports_holding_at_its_width(device, gripper):
    device.object_position = 180
    gripper.close()
    wait_until_still(gripper)
    assert gripper.is_holding()
    assert device.status().object == reg.OBJECT_CONTACT_CLOSING
    assert gripper.width_m() == pytest.approx(0.085 * (1 - 180 / 255), abs=1e-3)


def test_closing_on_nothing_reaches_the_end_and_holds_nothing(device, gripper):
    gripper.close()
    wait_until_still(gripper)
    assert not gripper.is_holding()
    assert device.status().object == reg.OBJECT_AT_POSITION
    gripper.open()
    wait_until_still(gripper)
    assert gripper.width_m() == pytest.approx(0.085)


def test_a_fault_bit_is_a_device_fault_that_names_it(device, gripper):
    device.fault = 0x0E
    with pytest.raises(DeviceFault, match="fault 0x0E: overcurrent"):
        gripper.is_moving()
    device.fault = 0x0A
    with pytest.raises(DeviceFault, match="24 V supply"):
        gripper.close()


def test_a_silent_device_is_a_timeout(device, gripper):
    device.silent = True
    started = time.monotonic()
    with pytest.raises(DeviceTimeout, match="no valid answer from device 9"):
        gripper.is_holding()
    assert time.monotonic() - started < 2.0  # bounded by the timeout and one retry, not a hang


def test_one_corrupt_reply_is_asked_again_and_a_corrupt_link_is_a_timeout(device, gripper):
    device.corrupt_replies = 1
    assert not gripper.is_holding()  # the retry got a good frame
    device.corrupt_replies = 10
    with pytest.raises(DeviceTimeout, match="RS-485 wiring"):
        gripper.is_holding()


def test_a_port_with_no_device_fails_to_connect_with_a_clear_error():
    with SimulatedRobotiq() as simulated:
        url = simulated.url
    with pytest.raises(DeviceTimeout, match="cannot open socket://"):
        RobotiqGripper(RobotiqConfig(port=url, timeout_s=0.05, retries=0)).connect()


def test_commands_before_connect_and_bad_settings_are_refused():
    with pytest.raises(DeviceFault, match="not connected"):
        RobotiqGripper(RobotiqConfig(port="socket://127.0.0.1:9")).close()
    with pytest.raises(ValueError, match="gripper model '2F-60'"):
        RobotiqConfig(model="2F-60").validate()
    with pytest.raises(ValueError, match="gripper force 400"):
        RobotiqConfig(force=400).validate()
