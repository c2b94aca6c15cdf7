"""Robotous RFT wrist force/torque sensor over CAN (python-can).

Protocol (RFT series CAN interface, 1 Mbit/s by default):

- The host sends 8-byte commands to `command_id` (0x64): byte 0 the command, byte 1 its
  argument, zero padding. 0x0A read once, 0x0B start streaming, 0x0C stop, 0x11 bias
  (argument 1 set, 0 clear), 0x0F output rate (argument: a code, see OUTPUT_RATE_CODES).
- The sensor answers each sample with two 8-byte frames, `first_id` (0x01) then `second_id`
  (0x02), forming one 16-byte field: byte 0 echoes the command (0x0A or 0x0B), bytes 1-12 are
  Fx Fy Fz Tx Ty Tz as big-endian int16 (Tx straddles the two frames), byte 13 the overload
  status (non-zero: an axis beyond its range), bytes 14-15 unused. Force = raw / 50 N and
  torque = raw / 2000 N m on the RFT40/60; other models divide differently: `RftDivisors`.

The protocol has no sample counter, so pairing rests on order and timing: a second half pairs
only with the first half just before it, within `pair_window_s` of bus time (the two frames of
one sample are sent back to back, ~0.13 ms apart at 1 Mbit/s). Anything else is dropped and
counted, never mis-paired.
"""

from __future__ import annotations

import math
import struct
import threading
import time
from collections import deque
from dataclasses import dataclass

import can
import numpy as np

from hal.errors import DeviceFault, DeviceTimeout, HalError
from hal.interfaces import ForceTorqueSensor
from hal.types import Wrench

CMD_READ_ONCE = 0x0A
CMD_START = 0x0B
CMD_STOP = 0x0C
CMD_SET_RATE = 0x0F
CMD_BIAS = 0x11
DATA_ECHOES = (CMD_READ_ONCE, CMD_START)  # what byte 0 of a data field may hold
OUTPUT_RATE_CODES = {200: 0, 10: 1, 20: 2, 50: 3, 100: 4, 333: 6, 500: 7, 1000: 8}  # Hz -> 0x0F argument

_FIELD = struct.Struct(">6hB")  # bytes 1..13 of the field


class RftFrameError(DeviceFault):
    """A pair of CAN frames that is not an RFT data field."""


@dataclass(frozen=True)
class RftDivisors:
    force: float = 50.0  # raw counts per N
    torque: float = 2000.0  # raw counts per N m

    def __post_init__(self):
        for name in ("force", "torque"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"RftDivisors.{name} must be a finite number > 0, got {value!r}")


def decode_rft_field(
    first8: bytes, second8: bytes, divisors: RftDivisors = RftDivisors(), device: str = "wrist_ft"
) -> tuple[np.ndarray, np.ndarray, int]:
    """(force_n (3,), torque_nm (3,), overload status byte) of one sample's two frames.

    Raises `RftFrameError` for anything but two 8-byte frames whose byte 0 echoes a data command.
    """
    if not isinstance(divisors, RftDivisors):
        raise ValueError(f"divisors must be RftDivisors, got {type(divisors).__name__}")
    halves = []
    for name, half in (("first", first8), ("second", second8)):
        if not isinstance(half, (bytes, bytearray, memoryview)):
            raise RftFrameError(device, f"{name} frame must be bytes, got {type(half).__name__}")
        half = bytes(half)
        if len(half) != 8:
            raise RftFrameError(device, f"{name} frame holds {len(half)} bytes, expected 8")
        halves.append(half)
    field = halves[0] + halves[1]
    if field[0] not in DATA_ECHOES:
        raise RftFrameError(device, f"byte 0 is 0x{field[0]:02x}, not a data answer (0x0A or 0x0B)")
    *raw, overload = _FIELD.unpack_from(field, 1)
    force_n = np.array(raw[:3], dtype=float) / divisors.force
    torque_nm = np.array(raw[3:], dtype=float) / divisors.torque
    return force_n, torque_nm, int(overload)


@dataclass(frozen=True)
class RftConfig:
    """How to reach the sensor and judge its stream. `None` for interface/channel/bitrate takes
    python-can's own configuration (~/.canrc, CAN_INTERFACE...) for that field."""

    interface: str | None = "socketcan"
    channel: str | int | None = "can0"
    bitrate: int | None = 1_000_000
    bus_options: tuple[tuple[str, object], ...] = ()  # further can.Bus keyword arguments
    command_id: int = 0x64
    first_id: int = 0x01
    second_id: int = 0x02
    divisors: RftDivisors = RftDivisors()
    output_rate_hz: int | None = None  # sent as 0x0F at connect; None leaves the sensor's setting
    frame_timeout_s: float = 0.05  # newest sample older than this: the sensor is silent
    connect_timeout_s: float = 1.0  # the first sample must arrive within this after start
    send_timeout_s: float = 0.05
    pair_window_s: float = 0.0005  # most bus time between the two halves of one sample; raise it for an
    # adapter that stamps frames on the host in batches (USB, 1 ms frames) if dropped_halves climbs
    malformed_limit: int = 20  # this many bad frames in a row without a good sample: DeviceFault
    reject_foreign_ids: bool = True  # frames on other ids count as malformed (a bus of its own)
    software_bias: bool = True  # set_bias() averages samples and subtracts them here
    sensor_bias: bool = False  # set_bias() also sends 0x11 so the sensor zeroes itself first
    bias_samples: int = 50
    bias_settle_samples: int = 5  # samples skipped after 0x11 while the sensor applies it
    bias_timeout_s: float = 1.0
    history_size: int = 4096  # samples kept for drain()
    poll_period_s: float = 0.02  # the reader thread wakes at least this often
    name: str = "wrist_ft"

    def __post_init__(self):
        for name in ("command_id", "first_id", "second_id"):
            value = getattr(self, name)
            if not (isinstance(value, int) and 0 <= value <= 0x7FF):
                raise ValueError(f"RftConfig.{name} must be an 11-bit CAN id, got {value!r}")
        if len({self.command_id, self.first_id, self.second_id}) != 3:
            raise ValueError("RftConfig command_id, first_id and second_id must differ")
        for name in (
            "frame_timeout_s",
            "connect_timeout_s",
            "send_timeout_s",
            "pair_window_s",
            "bias_timeout_s",
            "poll_period_s",
        ):
            if not getattr(self, name) > 0:
                raise ValueError(f"RftConfig.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("malformed_limit", "bias_samples", "history_size"):
            if not getattr(self, name) >= 1:
                raise ValueError(f"RftConfig.{name} must be >= 1, got {getattr(self, name)!r}")
        if self.bias_settle_samples < 0:
            raise ValueError("RftConfig.bias_settle_samples must be >= 0")
        if not (self.software_bias or self.sensor_bias):
            raise ValueError("RftConfig: set_bias needs software_bias or sensor_bias")
        if self.output_rate_hz is not None and self.output_rate_hz not in OUTPUT_RATE_CODES:
            raise ValueError(
                f"RftConfig.output_rate_hz must be one of {sorted(OUTPUT_RATE_CODES)}, got {self.output_rate_hz!r}"
            )
        if not isinstance(self.divisors, RftDivisors):
            raise ValueError("RftConfig.divisors must be RftDivisors")

    def bus_kwargs(self) -> dict:
        kwargs = {
            k: v
            for k, v in (("interface", self.interface), ("channel", self.channel), ("bitrate", self.bitrate))
            if v is not None
        }
        kwargs.update(dict(self.bus_options))
        return kwargs


@dataclass(frozen=True)
class RftSample:
    wrench: Wrench  # software bias removed (as it stands when read), host monotonic stamp
    overload: int  # status byte 13: non-zero when an axis is beyond its range
    echo: int  # CMD_START for streamed samples, CMD_READ_ONCE for an answer to read_once()
    sequence: int  # 1, 2, ... since connect


@dataclass(frozen=True)
class RftStats:
    samples: int
    dropped_halves: int  # a half frame without its partner (lost, out of order, too far apart)
    malformed_frames: int  # wrong length, remote/error frames, foreign ids, bad echo byte
    overloaded_samples: int
    history_overflow: int  # samples drain() never saw because nobody drained in time
    last_malformed: str


@dataclass(frozen=True)
class _Raw:
    force_n: np.ndarray
    torque_nm: np.ndarray
    overload: int
    echo: int
    stamp_s: float
    sequence: int


class RftForceTorqueSensor(ForceTorqueSensor):
    """Streams the RFT in a background thread; `read()` returns the newest sample.

    Pass `bus` to share an open python-can bus (it is then not shut down here); on a bus shared
    with other devices set `reject_foreign_ids=False`, or their frames count as malformed.
    """

    def __init__(self, config: RftConfig = RftConfig(), bus: can.BusABC | None = None):
        self.config = config
        self.name = config.name
        self._given_bus = bus
        self._bus: can.BusABC | None = None
        self._thread: threading.Thread | None = None
        self._stop_reading = threading.Event()
        self._cond = threading.Condition()
        self._offset_force = np.zeros(3)
        self._offset_torque = np.zeros(3)
        self._reset_stream_state()

    # ---- lifecycle ---------------------------------------------------------------------------

    def connect(self) -> None:
        if self._bus is not None:
            return
        cfg = self.config
        if self._given_bus is not None:
            bus = self._given_bus
        else:
            try:
                bus = can.Bus(**cfg.bus_kwargs())
            except (can.CanError, OSError, ValueError, ImportError, NotImplementedError) as error:
                raise DeviceFault(self.name, f"cannot open CAN bus {cfg.bus_kwargs()}: {error}") from None
        if not cfg.reject_foreign_ids and self._given_bus is None:  # let the interface drop other traffic
            bus.set_filters(
                [{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in (cfg.first_id, cfg.second_id)]
            )
        self._bus = bus
        self._reset_stream_state()
        self._stop_reading = threading.Event()
        self._thread = threading.Thread(
            target=self._read_loop, args=(bus, self._stop_reading), name=f"{self.name}-rft-reader", daemon=True
        )
        self._thread.start()
        try:
            if cfg.output_rate_hz is not None:
                self._send(CMD_SET_RATE, OUTPUT_RATE_CODES[cfg.output_rate_hz])
            self.start_streaming()
            self._wait_for_samples(1, time.monotonic() + cfg.connect_timeout_s, "connect")
        except HalError:
            self.disconnect()
            raise

    def disconnect(self) -> None:
        if self._bus is None:
            return
        try:
            self.stop_streaming()
        except HalError:
            pass  # the bus is already gone: nothing to stop
        self._stop_reading.set()
        if self._thread is not None:
            self._thread.join(self.config.poll_period_s * 5 + 1.0)
        if self._given_bus is None:
            self._bus.shutdown()
        self._bus, self._thread = None, None

    # ---- commands ----------------------------------------------------------------------------

    def start_streaming(self) -> None:
        self._send(CMD_START)

    def stop_streaming(self) -> None:
        self._send(CMD_STOP)

    def read_once(self, timeout_s: float) -> Wrench:
        """Ask for one sample (0x0A) and wait for its answer."""
        with self._cond:
            after = self._sequence
        self._send(CMD_READ_ONCE)
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                self._raise_if_unhealthy()
                answers = [r for r in self._recent if r.sequence > after and r.echo == CMD_READ_ONCE]
                if answers:
                    return self._public(answers[-1]).wrench
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise DeviceTimeout(self.name, f"no answer to read-once within {timeout_s:g} s")
                self._cond.wait(remaining)

    # ---- ForceTorqueSensor -------------------------------------------------------------------

    def read(self, timeout_s: float) -> Wrench:
        return self.read_sample(timeout_s).wrench

    def read_sample(self, timeout_s: float) -> RftSample:
        """The newest sample, waiting up to `timeout_s` for one fresher than `frame_timeout_s`."""
        self._check_connected()
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                self._raise_if_unhealthy()
                now = time.monotonic()
                latest = self._latest
                if latest is not None and now - latest.stamp_s <= self.config.frame_timeout_s:
                    return self._public(latest)
                if now >= deadline:
                    raise DeviceTimeout(self.name, self._silence(now))
                self._cond.wait(deadline - now)

    def set_bias(self) -> None:
        """Zero the current load: sensor-side (0x11) and/or averaged in software, per config."""
        self._check_connected()
        cfg = self.config
        deadline = time.monotonic() + cfg.bias_timeout_s
        if cfg.sensor_bias:
            self._send(CMD_BIAS, 1)
            self._wait_for_samples(cfg.bias_settle_samples, deadline, "set_bias")
        if cfg.software_bias:
            samples = self._wait_for_samples(cfg.bias_samples, deadline, "set_bias")
            with self._cond:
                self._offset_force = np.mean([s.force_n for s in samples], axis=0)
                self._offset_torque = np.mean([s.torque_nm for s in samples], axis=0)

    def clear_bias(self) -> None:
        if self.config.sensor_bias and self._bus is not None:
            self._send(CMD_BIAS, 0)
        with self._cond:
            self._offset_force, self._offset_torque = np.zeros(3), np.zeros(3)

    # ---- what else the stream tells ----------------------------------------------------------

    @property
    def overload(self) -> int:
        """Overload status byte of the newest sample (0: none, or no sample yet)."""
        with self._cond:
            return self._latest.overload if self._latest is not None else 0

    @property
    def overloaded(self) -> bool:
        return self.overload != 0

    def drain(self) -> list[RftSample]:
        """Every sample since the last drain (at most `history_size`), oldest first."""
        with self._cond:
            raws, self._unread = list(self._unread), deque(maxlen=self.config.history_size)
            return [self._public(r) for r in raws]

    def stats(self) -> RftStats:
        with self._cond:
            return RftStats(
                self._sequence,
                self._dropped_halves,
                self._malformed,
                self._overloaded,
                self._history_overflow,
                self._last_malformed,
            )

    # ---- internals ---------------------------------------------------------------------------

    def _reset_stream_state(self) -> None:
        cfg = self.config
        self._pending: can.Message | None = None
        self._latest: _Raw | None = None
        self._recent: deque[_Raw] = deque(maxlen=max(cfg.bias_samples, cfg.bias_settle_samples, 16))
        self._unread: deque[_Raw] = deque(maxlen=cfg.history_size)
        self._sequence = 0
        self._dropped_halves = 0
        self._malformed = 0
        self._malformed_run = 0
        self._overloaded = 0
        self._history_overflow = 0
        self._last_malformed = ""
        self._failure: HalError | None = None

    def _check_connected(self) -> None:
        if self._bus is None:
            raise DeviceFault(self.name, "RFT sensor is not connected: call connect() first")

    def _send(self, command: int, argument: int = 0) -> None:
        self._check_connected()
        message = can.Message(
            arbitration_id=self.config.command_id,
            is_extended_id=False,
            data=bytes([command, argument, 0, 0, 0, 0, 0, 0]),
        )
        try:
            self._bus.send(message, timeout=self.config.send_timeout_s)
        except can.CanTimeoutError as error:
            raise DeviceTimeout(self.name, f"CAN send of command 0x{command:02x} timed out: {error}") from None
        except can.CanError as error:
            raise DeviceFault(self.name, f"CAN bus error sending command 0x{command:02x}: {error}") from None

    def _public(self, raw: _Raw) -> RftSample:
        wrench = Wrench(raw.force_n - self._offset_force, raw.torque_nm - self._offset_torque, raw.stamp_s)
        return RftSample(wrench, raw.overload, raw.echo, raw.sequence)

    def _raise_if_unhealthy(self) -> None:
        if self._failure is not None:
            raise self._failure
        if self._malformed_run >= self.config.malformed_limit:
            raise DeviceFault(
                self.name,
                f"{self._malformed_run} malformed CAN frames in a row and no good sample "
                f"(last: {self._last_malformed}): check the ids, bitrate and sensor model",
            )

    def _silence(self, now: float) -> str:
        age = "no sample yet" if self._latest is None else f"last sample {now - self._latest.stamp_s:.3f} s ago"
        return (
            f"RFT sensor silent: {age} (frame timeout {self.config.frame_timeout_s:g} s); "
            f"{self._dropped_halves} half frames dropped, {self._malformed} malformed"
        )

    def _wait_for_samples(self, count: int, deadline: float, why: str) -> list[_Raw]:
        with self._cond:
            start = self._sequence
            while self._sequence < start + count:
                self._raise_if_unhealthy()
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise DeviceTimeout(
                        self.name,
                        f"{why}: {self._sequence - start} of {count} samples arrived "
                        f"in time; {self._silence(time.monotonic())}",
                    )
                self._cond.wait(remaining)
            return list(self._recent)[-count:] if count else []

    def _read_loop(self, bus: can.BusABC, stop: threading.Event) -> None:
        while not stop.is_set():
            try:
                message = bus.recv(timeout=self.config.poll_period_s)
            except can.CanError as error:
                if not stop.is_set():
                    with self._cond:
                        self._failure = DeviceFault(self.name, f"CAN bus error while reading: {error}")
                        self._cond.notify_all()
                return
            if message is not None:
                self._on_frame(message, time.monotonic())

    def _bad(self, why: str, breaks_pair: bool = True) -> None:
        self._malformed += 1
        self._malformed_run += 1
        self._last_malformed = why
        if breaks_pair:
            self._pending = None
        if self._malformed_run >= self.config.malformed_limit:
            self._cond.notify_all()

    def _on_frame(self, message: can.Message, now: float) -> None:
        cfg = self.config
        with self._cond:
            ident = message.arbitration_id
            if message.is_error_frame:
                self._bad("CAN error frame", breaks_pair=False)
                return
            if message.is_extended_id or ident not in (cfg.first_id, cfg.second_id):
                if cfg.reject_foreign_ids:
                    self._bad(f"frame on unexpected id 0x{ident:x}", breaks_pair=False)
                return
            if message.is_remote_frame or len(message.data) != 8:
                self._bad(f"{len(message.data)}-byte frame on id 0x{ident:02x}, expected 8")
                return
            if ident == cfg.first_id:
                if message.data[0] not in DATA_ECHOES:
                    self._bad(f"byte 0 is 0x{message.data[0]:02x}, not a data answer")
                    return
                if self._pending is not None:
                    self._dropped_halves += 1  # its second half never came
                self._pending = message
                return
            first, self._pending = self._pending, None
            if first is None:
                self._dropped_halves += 1  # a second half without a first: lost or out of order
                return
            if abs(message.timestamp - first.timestamp) > cfg.pair_window_s:
                self._dropped_halves += 2  # halves of two different samples
                return
            try:
                force_n, torque_nm, overload = decode_rft_field(first.data, message.data, cfg.divisors, self.name)
            except RftFrameError as error:
                self._bad(error.message)
                return
            self._sequence += 1
            raw = _Raw(force_n, torque_nm, overload, first.data[0], now, self._sequence)
            self._malformed_run = 0
            self._overloaded += overload != 0
            self._latest = raw
            self._recent.append(raw)
            if len(self._unread) == self._unread.maxlen:
                self._history_overflow += 1
            self._unread.append(raw)
            self._cond.notify_all()
