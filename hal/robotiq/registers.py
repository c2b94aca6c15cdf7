"""The Robotiq 2F gripper's Modbus register map, as its instruction manual gives it.

Commands go to three holding registers from 1000 (0x03E8, written with function 0x10); the status is
three input registers from 2000 (0x07D0, read with function 0x04). Each register carries two bytes,
the first in the high half.
"""

from __future__ import annotations

from dataclasses import dataclass

DEVICE_ID = 9
BAUDRATE = 115200
REQUEST_ADDRESS = 1000
STATUS_ADDRESS = 2000
REGISTER_COUNT = 3
FULL_SCALE = 255  # position, speed and force requests are one byte each

# gSTA: the activation state
ACTIVATION_RESET, ACTIVATION_RUNNING, ACTIVATION_COMPLETE = 0, 1, 3
# gOBJ: what stopped the fingers
OBJECT_MOVING, OBJECT_CONTACT_OPENING, OBJECT_CONTACT_CLOSING, OBJECT_AT_POSITION = 0, 1, 2, 3

# gFLT: the fault codes, with what the operator should do
FAULTS = {
    0x05: "action delayed: the activation must complete first",
    0x07: "the activation bit must be set before an action",
    0x08: "over its maximum operating temperature: let it cool down",
    0x09: "no communication for at least one second: check the RS-485 link",
    0x0A: "under its minimum operating voltage: check the 24 V supply",
    0x0B: "automatic release in progress",
    0x0C: "internal fault: contact Robotiq support",
    0x0D: "activation fault: check that nothing blocks the fingers, then reset",
    0x0E: "overcurrent: reset the gripper",
    0x0F: "automatic release completed: reset and activate the gripper",
}


@dataclass(frozen=True)
class Request:
    """The action request (rACT, rGTO, rATR) with the position, speed and force requests (0-255 each)."""

    activate: bool = False
    go_to: bool = False
    automatic_release: bool = False
    position: int = 0  # 0 open, 255 closed
    speed: int = 0
    force: int = 0

    def to_registers(self) -> list[int]:
        action = int(self.activate) | int(self.go_to) << 3 | int(self.automatic_release) << 4
        for name in ("position", "speed", "force"):
            value = getattr(self, name)
            if not 0 <= value <= FULL_SCALE:
                raise ValueError(f"{name} request {value} is outside 0..{FULL_SCALE}")
        return [action << 8, self.position, self.speed << 8 | self.force]


@dataclass(frozen=True)
class Status:
    """The gripper status registers, decoded."""

    activated: bool  # gACT
    going: bool  # gGTO: a motion request is being followed
    activation: int  # gSTA
    object: int  # gOBJ
    fault: int  # gFLT
    controller_fault: int  # kFLT
    requested_position: int  # gPR, the echo of the position request
    position: int  # gPO, 0 open .. 255 closed
    current: int  # gCU, motor current in units of 10 mA

    @staticmethod
    def from_registers(registers: list[int]) -> Status:
        if len(registers) != REGISTER_COUNT:
            raise ValueError(f"expected {REGISTER_COUNT} status registers, got {len(registers)}")
        gripper, fault_and_request, position_and_current = registers
        status = gripper >> 8
        return Status(
            activated=bool(status & 0x01),
            going=bool(status >> 3 & 0x01),
            activation=status >> 4 & 0x03,
            object=status >> 6 & 0x03,
            fault=fault_and_request >> 8 & 0x0F,
            controller_fault=fault_and_request >> 12 & 0x0F,
            requested_position=fault_and_request & 0xFF,
            position=position_and_current >> 8,
            current=position_and_current & 0xFF,
        )

    def to_registers(self) -> list[int]:
        gripper = int(self.activated) | int(self.going) << 3 | (self.activation & 0x03) << 4 | (self.object & 0x03) << 6
        faults = (self.controller_fault & 0x0F) << 4 | (self.fault & 0x0F)
        return [gripper << 8, faults << 8 | self.requested_position, self.position << 8 | self.current]

    @property
    def holds_object(self) -> bool:
        """The fingers stopped on something before reaching the requested position."""
        return self.object in (OBJECT_CONTACT_OPENING, OBJECT_CONTACT_CLOSING)

    def fault_message(self) -> str | None:
        if self.fault:
            return f"fault 0x{self.fault:02X}: {FAULTS.get(self.fault, 'unknown fault code')}"
        if self.controller_fault:
            return f"controller fault 0x{self.controller_fault:X}: see the gripper's manual"
        return None
