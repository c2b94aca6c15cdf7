"""The cell's client for the controller bridge (`bridge_server.py` on the robot PC).

Every call opens its own HTTP connection with a socket timeout, so a dropped link is
reconnected on the next call and calls from several threads do not share a socket.
Failures become the HAL's typed errors:

- no answer within the call's timeout -> `DeviceTimeout` (not retried: the call may have run);
- link refused or dropped -> retried `reconnect_attempts` times `reconnect_delay_s` apart when
  the call is safe to repeat (everything but `play` and `go_initial`, which are retried only
  when the connection was refused, i.e. nothing was sent), then `DeviceFault`;
- a server Fault -> `SafetyStop` for an active protective/emergency stop, else `DeviceFault`;
- `status()` reporting a stop or a fault -> the same errors, unless asked for the raw status.
"""

from __future__ import annotations

import http.client
import time
import xmlrpc.client
from dataclasses import dataclass
from xml.parsers.expat import ExpatError

import numpy as np

from hal.errors import DeviceFault, DeviceTimeout, SafetyStop
from hal.nextage.bridge_server import (
    FAULT_BAD_REQUEST,
    FAULT_BUSY,
    FAULT_CONTROLLER,
    FAULT_INTERNAL,
    FAULT_SAFETY_STOP,
    FAULT_SERVO_OFF,
    PROTOCOL_VERSION,
    SERVER_NAME,
)

_FAULT_NAMES = {
    FAULT_BAD_REQUEST: "bad request",
    FAULT_SERVO_OFF: "servo off",
    FAULT_BUSY: "busy",
    FAULT_CONTROLLER: "controller error",
    FAULT_INTERNAL: "bridge error",
}
_NOT_IDEMPOTENT = frozenset({"play", "go_initial"})


@dataclass(frozen=True)
class BridgeConfig:
    host: str = "127.0.0.1"
    port: int = 8765
    call_timeout_s: float = 1.0
    servo_on_timeout_s: float = 60.0  # hrpsys asks the operator to confirm servo on at the robot PC
    reconnect_attempts: int = 3  # further tries after the first, for a dropped or refused link
    reconnect_delay_s: float = 0.2
    device: str = "arm"  # the name HAL errors carry

    def __post_init__(self):
        for name in ("call_timeout_s", "servo_on_timeout_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"BridgeConfig.{name} must be > 0, got {getattr(self, name)!r}")
        if self.reconnect_attempts < 0 or self.reconnect_delay_s < 0:
            raise ValueError("BridgeConfig.reconnect_attempts and reconnect_delay_s must be >= 0")
        if not 0 < self.port < 65536:
            raise ValueError(f"BridgeConfig.port must be 1..65535, got {self.port!r}")


@dataclass(frozen=True)
class ControllerStatus:
    moving: bool
    servo_on: bool
    fault: str  # "" when none
    safety_stop: str  # "" when none


class _TimeoutTransport(xmlrpc.client.Transport):
    def __init__(self, timeout_s: float):
        super().__init__()
        self.timeout_s = timeout_s

    def make_connection(self, host):
        connection = super().make_connection(host)
        connection.timeout = self.timeout_s  # applied when the socket connects, and to every read
        return connection


class BridgeClient:
    def __init__(self, config: BridgeConfig = BridgeConfig()):
        self.config = config
        self._url = f"http://{config.host}:{config.port}/RPC2"
        self.server_info: dict | None = None

    @property
    def where(self) -> str:
        return f"bridge at {self.config.host}:{self.config.port}"

    def connect(self) -> dict:
        """Check that a bridge of our protocol version answers; returns its ping()."""
        info = self.ping()
        if info.get("server") != SERVER_NAME or info.get("version") != PROTOCOL_VERSION:
            raise DeviceFault(
                self.config.device,
                f"{self.where} is {info.get('server')!r} version "
                f"{info.get('version')!r}, expected {SERVER_NAME!r} version {PROTOCOL_VERSION}",
            )
        self.server_info = info
        return info

    # ---- the protocol ------------------------------------------------------------------------

    def ping(self) -> dict:
        return self._call("ping")

    def groups(self) -> dict[str, int]:
        return self._call("groups")

    def servo_on(self) -> None:
        self._call("servo_on", timeout_s=self.config.servo_on_timeout_s)

    def servo_off(self) -> None:
        self._call("servo_off")

    def go_initial(self, duration_s: float) -> None:
        self._call("go_initial", float(duration_s))

    def play(self, group: str, angles_rad, durations_s) -> None:
        """Start a joint-angle sequence: `angles_rad` (n, joints), `durations_s` (n,) per point."""
        points = np.asarray(angles_rad, dtype=float)
        durations = np.asarray(durations_s, dtype=float)
        if points.ndim != 2 or durations.shape != (len(points),):
            raise ValueError(f"play needs (n, joints) angles and n durations, got {points.shape}, {durations.shape}")
        self._call("play", group, points.tolist(), durations.tolist())

    def stop(self) -> None:
        self._call("stop")

    def joint_angles(self, group: str) -> np.ndarray:
        raw = self._call("joint_angles", group)
        try:
            return np.array(raw, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise DeviceFault(self.config.device, f"{self.where} sent joint angles {raw!r}") from None

    def status(self, check: bool = True) -> ControllerStatus:
        """The controller's state; with `check` an active stop or fault raises instead."""
        raw = self._call("status")
        try:
            status = ControllerStatus(
                bool(raw["moving"]), bool(raw["servo_on"]), str(raw["fault"]), str(raw["safety_stop"])
            )
        except (KeyError, TypeError):
            raise DeviceFault(self.config.device, f"{self.where} sent a malformed status {raw!r}") from None
        if check and status.safety_stop:
            raise SafetyStop(self.config.device, f"controller reports a stop: {status.safety_stop}")
        if check and status.fault:
            raise DeviceFault(self.config.device, f"controller fault: {status.fault}")
        return status

    # ---- one call ----------------------------------------------------------------------------

    def _call(self, method: str, *args, timeout_s: float | None = None):
        timeout_s = timeout_s or self.config.call_timeout_s
        device, attempts = self.config.device, 1 + self.config.reconnect_attempts
        for attempt in range(attempts):
            proxy = xmlrpc.client.ServerProxy(self._url, transport=_TimeoutTransport(timeout_s))
            try:
                with proxy:
                    return getattr(proxy, method)(*args)
            except xmlrpc.client.Fault as fault:
                raise self._fault_error(method, fault) from None
            except TimeoutError:
                raise DeviceTimeout(device, f"{self.where} did not answer {method} within {timeout_s:g} s") from None
            except (ConnectionError, http.client.HTTPException, OSError) as error:
                refused = isinstance(error, ConnectionRefusedError)
                if attempt + 1 >= attempts or (method in _NOT_IDEMPOTENT and not refused):
                    raise DeviceFault(
                        device,
                        f"link to the {self.where} is down: {method} failed after "
                        f"{attempt + 1} attempt(s) ({type(error).__name__}: {error})",
                    ) from None
                time.sleep(self.config.reconnect_delay_s)
            except (xmlrpc.client.ProtocolError, xmlrpc.client.ResponseError, ExpatError) as error:
                raise DeviceFault(device, f"{self.where} answered {method} with a broken reply: {error}") from None

    def _fault_error(self, method: str, fault: xmlrpc.client.Fault):
        if fault.faultCode == FAULT_SAFETY_STOP:
            return SafetyStop(self.config.device, f"{method} refused, stop active: {fault.faultString}")
        kind = _FAULT_NAMES.get(fault.faultCode, f"fault {fault.faultCode}")
        return DeviceFault(self.config.device, f"{self.where} refused {method} ({kind}): {fault.faultString}")
