"""`hal.interfaces.Gripper` for a Robotiq 2F-85 / 2F-140 on Modbus RTU (pymodbus).

The port is a serial device (`/dev/ttyUSB0`) or a pyserial URL (`socket://host:port`, which the tests and
the rehearsal use with the simulated device). Every call is one Modbus round trip with a timeout; a
missing or corrupt answer is a `DeviceTimeout`, a fault bit a `DeviceFault` that names the fault.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymodbus import FramerType
from pymodbus.client import ModbusSerialClient
from pymodbus.exceptions import ModbusException

from hal.errors import DeviceFault, DeviceTimeout
from hal.interfaces import Clock, Gripper, WallClock
from hal.robotiq import registers as reg

STROKES_M = {"2F-85": 0.085, "2F-140": 0.140}


@dataclass(frozen=True)
class RobotiqConfig:
    port: str = "/dev/ttyUSB0"
    model: str = "2F-85"
    device_id: int = reg.DEVICE_ID
    baudrate: int = reg.BAUDRATE
    timeout_s: float = 0.1  # one Modbus round trip
    retries: int = 1  # a frame lost to noise is asked again once
    speed: int = 255  # request bytes 0-255, the gripper's own scale
    force: int = 100  # low: a harness is light and its insulation soft
    activation_timeout_s: float = 5.0
    poll_s: float = 0.02

    def validate(self) -> RobotiqConfig:
        if self.model not in STROKES_M:
            raise ValueError(f"gripper model {self.model!r} is not one of {sorted(STROKES_M)}")
        for name in ("speed", "force"):
            if not 0 <= getattr(self, name) <= reg.FULL_SCALE:
                raise ValueError(f"gripper {name} {getattr(self, name)} is outside 0..{reg.FULL_SCALE}")
        return self


class RobotiqGripper(Gripper):
    name = "gripper"

    def __init__(self, config: RobotiqConfig = RobotiqConfig(), clock: Clock | None = None):
        self.config = config.validate()
        self.clock = clock or WallClock()
        self._client: ModbusSerialClient | None = None

    # ---------------------------------------------------------------- connection
    def connect(self) -> None:
        c = self.config
        self._client = ModbusSerialClient(
            c.port, framer=FramerType.RTU, baudrate=c.baudrate, timeout=c.timeout_s, retries=c.retries
        )
        if not self._client.connect():
            raise DeviceTimeout(self.name, f"cannot open {c.port}: check the cable and the port name")
        self.activate()

    def disconnect(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None

    def activate(self) -> None:
        """Reset, then activate, and wait until the activation completes (the fingers sweep once)."""
        if self.status().activation == reg.ACTIVATION_COMPLETE:
            return
        self._write(reg.Request())
        self._write(reg.Request(activate=True))
        deadline = self.clock.now() + self.config.activation_timeout_s
        while (status := self.status()).activation != reg.ACTIVATION_COMPLETE:
            if self.clock.now() > deadline:
                raise DeviceTimeout(
                    self.name, f"activation did not complete within {self.config.activation_timeout_s} s"
                )
            self.clock.sleep(self.config.poll_s)
        self._raise_on_fault(status)

    # ---------------------------------------------------------------- Gripper
    def open(self) -> None:
        self._go_to(0)

    def close(self) -> None:
        self._go_to(reg.FULL_SCALE)

    def is_moving(self) -> bool:
        status = self.status()
        return status.going and status.object == reg.OBJECT_MOVING

    def width_m(self) -> float:
        # the position byte is close to linear in the finger opening
        stroke_m = STROKES_M[self.config.model]
        return stroke_m * (1.0 - self.status().position / reg.FULL_SCALE)

    def is_holding(self) -> bool:
        return self.status().holds_object

    def status(self) -> reg.Status:
        """The status registers; raises DeviceFault on a fault bit."""
        response = self._call(
            "read the status",
            lambda client: client.read_input_registers(
                reg.STATUS_ADDRESS, count=reg.REGISTER_COUNT, device_id=self.config.device_id
            ),
        )
        status = reg.Status.from_registers(list(response.registers))
        self._raise_on_fault(status)
        return status

    # ---------------------------------------------------------------- helpers
    def _go_to(self, position: int) -> None:
        if self.status().activation != reg.ACTIVATION_COMPLETE:
            raise DeviceFault(self.name, "not activated: connect() activates it; reset it if it lost power")
        c = self.config
        self._write(reg.Request(activate=True, go_to=True, position=position, speed=c.speed, force=c.force))

    def _write(self, request: reg.Request) -> None:
        registers = request.to_registers()
        self._call(
            "send a request",
            lambda client: client.write_registers(reg.REQUEST_ADDRESS, registers, device_id=self.config.device_id),
        )

    def _call(self, what: str, call):
        if self._client is None:
            raise DeviceFault(self.name, f"cannot {what}: not connected (call connect() first)")
        c = self.config
        try:
            response = call(self._client)
        except ModbusException as lost:
            raise DeviceTimeout(
                self.name,
                f"no valid answer from device {c.device_id} on {c.port} within {c.timeout_s} s "
                f"({lost}): check the RS-485 wiring, the 24 V supply and the device id",
            ) from lost
        if response.isError():
            raise DeviceFault(self.name, f"device {c.device_id} refused to {what}: {response}")
        return response

    def _raise_on_fault(self, status: reg.Status) -> None:
        message = status.fault_message()
        if message:
            raise DeviceFault(self.name, message)
