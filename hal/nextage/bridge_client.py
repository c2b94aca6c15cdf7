"""The cell's client for the controller bridge (`bridge_server.py` on the robot PC), protocol 2.

Every call opens its own HTTP connection with a socket timeout, so a dropped link is
reconnected on the next call and calls from several threads do not share a socket.

Connecting is a handshake: ping() checks the server's name and protocol version, challenge()
hands out a session id, hello() (signed) tells the server ours, acquire() takes the lease that
makes this client the one controlling cell. Every call after ping/challenge is signed
(HMAC-SHA256 with the shared key over session, counter and request body; see bridge_server's
docstring). A call made before connect() handshakes first (without taking the lease: a call
that needs it takes it when it is free). A server that forgot the session (it restarted) is
handshaken again once, and the call sent again: it had not run.

Failures become the HAL's typed errors:

- no answer within the call's timeout -> `DeviceTimeout` (not retried: the call may have run);
- link refused or dropped -> retried `reconnect_attempts` times `reconnect_delay_s` apart when
  the call is safe to repeat (everything but `play`, `go_initial` and the hand commands, which
  are retried only when the connection was refused, i.e. nothing was sent), then `DeviceFault`;
- a server Fault -> `SafetyStop` for an active protective/emergency stop; `BridgeAuthError`
  (a wrong or missing key, a replay), `BridgeVersionError`, `BridgeLeaseHeld` (another cell
  holds the bridge), all `DeviceFault`s; else `DeviceFault`;
- `status()` reporting a stop or a fault -> the same errors, unless asked for the raw status.
"""

from __future__ import annotations

import http.client
import itertools
import threading
import time
import xmlrpc.client
from dataclasses import dataclass
from xml.parsers.expat import ExpatError

import numpy as np

from hal.errors import DeviceFault, DeviceTimeout, SafetyStop
from hal.nextage.bridge_server import (
    FAULT_AUTH,
    FAULT_BAD_REQUEST,
    FAULT_BUSY,
    FAULT_CONTROLLER,
    FAULT_INTERNAL,
    FAULT_LEASE_HELD,
    FAULT_REPLAY,
    FAULT_SAFETY_STOP,
    FAULT_SERVO_OFF,
    FAULT_SESSION,
    FAULT_VERSION,
    HEADER_COUNTER,
    HEADER_MAC,
    HEADER_SESSION,
    MIN_KEY_BYTES,
    PROTOCOL_VERSION,
    SERVER_NAME,
    KeyFileError,
    load_key,
    sign,
)


class BridgeAuthError(DeviceFault):
    """The bridge refused the request's signature (no key, a wrong key), or the key file is unusable."""


class BridgeReplayError(BridgeAuthError):
    """The bridge saw the request's counter before: a replayed (or duplicated) request."""


class BridgeVersionError(DeviceFault):
    """The bridge on the robot PC speaks another protocol version than this client."""


class BridgeLeaseHeld(DeviceFault):
    """Another cell holds the bridge's lease; it lapses when that cell goes quiet or releases it."""


class _SessionLost(Exception):
    """The server does not know our session (it restarted): handshake again."""


_FAULT_NAMES = {
    FAULT_BAD_REQUEST: "bad request",
    FAULT_SERVO_OFF: "servo off",
    FAULT_BUSY: "busy",
    FAULT_CONTROLLER: "controller error",
    FAULT_INTERNAL: "bridge error",
}
_NOT_IDEMPOTENT = frozenset({"play", "go_initial", "hand_open", "hand_close"})
_UNSIGNED = frozenset({"ping", "challenge"})
_TYPED_FAULTS = {
    FAULT_AUTH: BridgeAuthError,
    FAULT_REPLAY: BridgeReplayError,
    FAULT_VERSION: BridgeVersionError,
    FAULT_LEASE_HELD: BridgeLeaseHeld,
}


@dataclass(frozen=True)
class BridgeConfig:
    host: str = "127.0.0.1"
    port: int = 8765
    call_timeout_s: float = 1.0
    servo_on_timeout_s: float = 60.0  # hrpsys asks the operator to confirm servo on at the robot PC
    reconnect_attempts: int = 3  # further tries after the first, for a dropped or refused link
    reconnect_delay_s: float = 0.2
    device: str = "arm"  # the name HAL errors carry
    key_file: str | None = None  # the shared key (same file as the robot PC's, mode 600)
    client_name: str = "harness-cell"  # shown in the bridge's log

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
    """A socket timeout on every call; with `signer`, the request's authentication headers."""

    def __init__(self, timeout_s: float, signer=None):
        super().__init__()
        self.timeout_s = timeout_s
        self.signer = signer  # body -> [(header, value)], called once per request sent

    def make_connection(self, host):
        connection = super().make_connection(host)
        connection.timeout = self.timeout_s  # applied when the socket connects, and to every read
        return connection

    def send_content(self, connection, request_body):
        if self.signer is not None:
            for name, value in self.signer(request_body):  # signed as sent: a retry gets a new counter
                connection.putheader(name, value)
        super().send_content(connection, request_body)


class BridgeClient:
    """`key` (bytes) is the shared secret; without it the key is read from `config.key_file`."""

    def __init__(self, config: BridgeConfig = BridgeConfig(), key: bytes | None = None):
        self.config = config
        self._url = f"http://{config.host}:{config.port}/RPC2"
        self.server_info: dict | None = None
        self._key = key
        if key is not None and len(key) < MIN_KEY_BYTES:
            raise ValueError(f"the bridge key must hold at least {MIN_KEY_BYTES} bytes")
        self._session: str | None = None
        self._counter = itertools.count(1)
        self._sign_lock = threading.Lock()
        self._handshake_lock = threading.Lock()

    @property
    def where(self) -> str:
        return f"bridge at {self.config.host}:{self.config.port}"

    def connect(self) -> dict:
        """Handshake (version check, session) and take the lease; returns the server's ping().

        Raises BridgeVersionError, BridgeAuthError, or BridgeLeaseHeld when another cell holds it.
        """
        self._handshake()
        self.acquire()
        return self.server_info

    def authenticated_transport(self, timeout_s: float | None = None) -> xmlrpc.client.Transport:
        """A transport that signs every request in this client's session (for raw ServerProxy use)."""
        if self._session is None:
            self._handshake()
        return _TimeoutTransport(timeout_s or self.config.call_timeout_s, self._signer(self._session))

    # ---- the protocol ------------------------------------------------------------------------

    def ping(self) -> dict:
        return self._call("ping", signed=self._session is not None)

    def acquire(self) -> float:
        """Take or renew the lease; its length in s. BridgeLeaseHeld while another cell holds it."""
        return float(self._call("acquire")["lease_s"])

    def release(self) -> None:
        """Give the lease up (the bridge stops any motion first), so that another cell may connect."""
        if self._session is not None:
            self._call("release")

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
        """The group's actual (measured) joint angles, rad."""
        return self._angles("joint_angles", group)

    def commanded_angles(self, group: str) -> np.ndarray:
        """The angles the controller commands the group to, rad (ahead of the actual ones while moving)."""
        return self._angles("commanded_angles", group)

    def tcp_pose(self, arm: str = "larm") -> np.ndarray:
        """The controller's own 4x4 pose of the arm's wrist link (JOINT5) in the WAIST frame, m."""
        raw = self._call("tcp_pose", arm)
        try:
            return np.array(raw, dtype=float).reshape(4, 4)
        except (TypeError, ValueError):
            raise DeviceFault(self.config.device, f"{self.where} sent a pose {raw!r}") from None

    def hand_open(self, side: str = "left") -> None:
        self._call("hand_open", side)

    def hand_close(self, side: str = "left") -> None:
        self._call("hand_close", side)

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

    def _angles(self, method: str, group: str) -> np.ndarray:
        raw = self._call(method, group)
        try:
            return np.array(raw, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise DeviceFault(self.config.device, f"{self.where} sent joint angles {raw!r}") from None

    # ---- handshake and signing ---------------------------------------------------------------

    def _load_key(self) -> bytes:
        if self._key is None:
            if self.config.key_file is None:
                raise BridgeAuthError(self.config.device, "no bridge key: set BridgeConfig.key_file")
            try:
                self._key = load_key(self.config.key_file)
            except KeyFileError as error:
                raise BridgeAuthError(self.config.device, str(error)) from None
        return self._key

    def _handshake(self, stale: str | None = None) -> None:
        """ping (version), challenge (a session id), hello (signed: key and version checked there too)."""
        key = self._load_key()  # a key problem is told before anything goes on the wire
        with self._handshake_lock:
            if self._session is not None and self._session != stale:
                return  # another thread handshook meanwhile
            info = self._send("ping", (), None, signed=False)
            version = info.get("version") if isinstance(info, dict) else None
            if not isinstance(info, dict) or info.get("server") != SERVER_NAME:
                raise DeviceFault(self.config.device, f"{self.where} is not a {SERVER_NAME}: it answered {info!r}")
            if version != PROTOCOL_VERSION:
                raise BridgeVersionError(
                    self.config.device,
                    f"bridge protocol version {version} on the robot PC, the cell speaks {PROTOCOL_VERSION}: "
                    "update bridge_server.py on the robot PC",
                )
            session = str(self._send("challenge", (), None, signed=False))
            with self._sign_lock:
                self._key, self._session, self._counter = key, session, itertools.count(1)
            try:
                self._send("hello", (PROTOCOL_VERSION, self.config.client_name), None, signed=True)
            except _SessionLost:
                self._session = None
                raise BridgeAuthError(self.config.device, f"{self.where} refused its own challenge") from None
            except Exception:
                self._session = None
                raise
            self.server_info = info

    def _signer(self, session: str):
        def headers(body: bytes):
            with self._sign_lock:
                counter = next(self._counter)
            return [
                (HEADER_SESSION, session),
                (HEADER_COUNTER, str(counter)),
                (HEADER_MAC, sign(self._key, session, counter, body)),
            ]

        return headers

    # ---- one call ----------------------------------------------------------------------------

    def _call(self, method: str, *args, timeout_s: float | None = None, signed: bool | None = None):
        signed = method not in _UNSIGNED if signed is None else signed
        if signed and self._session is None:
            self._handshake()
        try:
            return self._send(method, args, timeout_s, signed)
        except _SessionLost:
            self._handshake(stale=self._session)  # refused before it ran: safe to send again
            try:
                return self._send(method, args, timeout_s, signed)
            except _SessionLost:
                raise BridgeAuthError(self.config.device, f"{self.where} forgot the session again") from None

    def _send(self, method: str, args: tuple, timeout_s: float | None, signed: bool):
        timeout_s = timeout_s or self.config.call_timeout_s
        device, attempts = self.config.device, 1 + self.config.reconnect_attempts
        signer = self._signer(self._session) if signed else None
        for attempt in range(attempts):
            proxy = xmlrpc.client.ServerProxy(self._url, transport=_TimeoutTransport(timeout_s, signer))
            try:
                with proxy:
                    return getattr(proxy, method)(*args)
            except xmlrpc.client.Fault as fault:
                if fault.faultCode == FAULT_SESSION:
                    raise _SessionLost() from None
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
        typed = _TYPED_FAULTS.get(fault.faultCode)
        if typed is not None:
            return typed(self.config.device, f"{self.where} refused {method}: {fault.faultString}")
        kind = _FAULT_NAMES.get(fault.faultCode, f"fault {fault.faultCode}")
        return DeviceFault(self.config.device, f"{self.where} refused {method} ({kind}): {fault.faultString}")
