"""A simulated Robotiq 2F gripper: a pymodbus RTU server that implements the gripper's register map.

It serves RTU frames over TCP (`socket://127.0.0.1:PORT`), so the driver runs unchanged against it. The
fingers move in real time at the requested speed and stop on an object placed at `object_position`;
`fault`, `silent` and `corrupt_replies` inject the failures a real link and device show.
"""

from __future__ import annotations

import asyncio
import socket
import threading
import time

from pymodbus import FramerType
from pymodbus.server import ModbusSerialServer
from pymodbus.simulator import DataType, SimData, SimDevice

from hal.robotiq import registers as reg

FULL_TRAVEL_S = 0.6  # open to closed at full speed
SLOWEST_TRAVEL_S = 3.0  # open to closed at speed 0


class SimulatedRobotiq:
    def __init__(self, device_id: int = reg.DEVICE_ID, activation_s: float = 0.1):
        self.device_id = device_id
        self.activation_s = activation_s
        self.object_position: int | None = None  # where closing fingers meet an object (0-255), None: nothing
        self.fault = 0  # gFLT to report
        self.silent = False  # answer nothing: a cut cable or a device without power
        self.corrupt_replies = 0  # this many next replies get a bad CRC
        self.requests = 0
        self._lock = threading.Lock()
        self._request = reg.Request()
        self._activation_started_s: float | None = None
        self._position = 0.0
        self._moved_at_s = time.monotonic()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._server: ModbusSerialServer | None = None
        self.port = 0

    # ---------------------------------------------------------------- server
    @property
    def url(self) -> str:
        return f"socket://127.0.0.1:{self.port}"

    def start(self) -> SimulatedRobotiq:
        with socket.socket() as probe:  # a free port for the server
            probe.bind(("127.0.0.1", 0))
            self.port = probe.getsockname()[1]
        device = SimDevice(
            id=self.device_id,
            simdata=[
                SimData(reg.REQUEST_ADDRESS, count=reg.REGISTER_COUNT, values=0, datatype=DataType.REGISTERS),
                SimData(reg.STATUS_ADDRESS, count=reg.REGISTER_COUNT, values=0, datatype=DataType.REGISTERS),
            ],
            action=self._on_access,
        )
        ready = threading.Event()

        def serve():
            self._loop = asyncio.new_event_loop()
            asyncio.set_event_loop(self._loop)

            async def main():
                self._server = ModbusSerialServer(
                    device, framer=FramerType.RTU, port=self.url, baudrate=reg.BAUDRATE, trace_packet=self._on_packet
                )
                ready.set()
                await self._server.serve_forever()

            self._loop.run_until_complete(main())

        threading.Thread(target=serve, name="simulated-robotiq", daemon=True).start()
        ready.wait(5.0)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:  # until it listens
            try:
                socket.create_connection(("127.0.0.1", self.port), timeout=0.2).close()
                return self
            except OSError:
                time.sleep(0.02)
        raise RuntimeError("the simulated gripper did not start listening")

    def stop(self) -> None:
        if self._server is not None and self._loop is not None:
            asyncio.run_coroutine_threadsafe(self._server.shutdown(), self._loop).result(5.0)
            self._server = None

    def __enter__(self) -> SimulatedRobotiq:
        return self.start()

    def __exit__(self, *_exc) -> None:
        self.stop()

    # ---------------------------------------------------------------- the device
    def status(self) -> reg.Status:
        with self._lock:
            return self._status(time.monotonic())

    def _status(self, now_s: float) -> reg.Status:
        request = self._request
        activation = reg.ACTIVATION_RESET
        if request.activate and self._activation_started_s is not None:
            done = now_s - self._activation_started_s >= self.activation_s
            activation = reg.ACTIVATION_COMPLETE if done else reg.ACTIVATION_RUNNING
        going = request.go_to and activation == reg.ACTIVATION_COMPLETE
        target = float(request.position)
        stop_at = self.object_position if self.object_position is not None else None
        if going:
            travel_s = SLOWEST_TRAVEL_S - (SLOWEST_TRAVEL_S - FULL_TRAVEL_S) * request.speed / reg.FULL_SCALE
            step = (now_s - self._moved_at_s) * reg.FULL_SCALE / travel_s
            if target > self._position:
                limit = min(target, stop_at) if stop_at is not None and stop_at >= self._position else target
                self._position = min(limit, self._position + step)
            else:
                self._position = max(target, self._position - step)
        self._moved_at_s = now_s
        obj = reg.OBJECT_MOVING
        if going and abs(self._position - target) < 0.5:
            obj = reg.OBJECT_AT_POSITION
        elif going and stop_at is not None and target > stop_at and abs(self._position - stop_at) < 0.5:
            obj = reg.OBJECT_CONTACT_CLOSING
        return reg.Status(
            activated=activation == reg.ACTIVATION_COMPLETE,
            going=going,
            activation=activation,
            object=obj if going else reg.OBJECT_MOVING,
            fault=self.fault,
            controller_fault=0,
            requested_position=request.position,
            position=round(self._position),
            current=min(255, 40 if obj == reg.OBJECT_CONTACT_CLOSING else 0),
        )

    async def _on_access(self, function_code, start_address, address, count, registers, set_values):
        now_s = time.monotonic()
        with self._lock:
            self.requests += 1
            self._status(now_s)  # the fingers move up to now under the old request
            if set_values is not None and address == reg.REQUEST_ADDRESS:
                action, position, speed_force = list(set_values)[: reg.REGISTER_COUNT]
                request = reg.Request(
                    activate=bool(action >> 8 & 0x01),
                    go_to=bool(action >> 11 & 0x01),
                    automatic_release=bool(action >> 12 & 0x01),
                    position=position & 0xFF,
                    speed=speed_force >> 8,
                    force=speed_force & 0xFF,
                )
                if request.activate and not self._request.activate:
                    self._activation_started_s = now_s
                if not request.activate:
                    self._activation_started_s = None
                self._request = request
            status = self._status(now_s).to_registers()
            offset = reg.STATUS_ADDRESS - start_address
            registers[offset : offset + reg.REGISTER_COUNT] = status
        return None

    def _on_packet(self, sending: bool, data: bytes) -> bytes:
        if not sending:
            return data
        if self.silent:
            return b""
        if self.corrupt_replies > 0:
            self.corrupt_replies -= 1
            return data[:-1] + bytes([data[-1] ^ 0xFF])
        return data
