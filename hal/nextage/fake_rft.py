"""A fake Robotous RFT sensor on python-can's `virtual` interface, in the driver's process.

It answers the commands the driver sends (start/stop streaming, read once, bias, output rate),
streams samples at `rate_hz` from a scripted `wrench_fn(t_s) -> (force_n, torque_nm)`, and can
go silent or send malformed frames on request, to test the driver against what a real bus does.
The two halves of a sample carry bus timestamps `frame_gap_s` apart, as on a 1 Mbit/s bus.
"""

from __future__ import annotations

import threading
import time
from collections import deque

import can
import numpy as np

from hal.nextage.rft import CMD_BIAS, CMD_READ_ONCE, CMD_SET_RATE, CMD_START, CMD_STOP, OUTPUT_RATE_CODES, RftDivisors

INJECTIONS = ("short", "foreign_id", "bad_echo", "lone_first", "lone_second", "swapped")
_RATE_OF_CODE = {code: hz for hz, code in OUTPUT_RATE_CODES.items()} | {5: 200}


def _zero_wrench(t_s):
    return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)


class FakeRftSensor:
    """Call `close()` when done (joins its thread, leaves the virtual channel)."""

    def __init__(
        self,
        channel: str,
        wrench_fn=_zero_wrench,
        rate_hz: float = 1000.0,
        divisors: RftDivisors = RftDivisors(),
        command_id: int = 0x64,
        first_id: int = 0x01,
        second_id: int = 0x02,
        rated_force_n: float | None = None,
        rated_torque_nm: float | None = None,
        frame_gap_s: float = 0.00013,
    ):
        self.wrench_fn = wrench_fn
        self.rate_hz = float(rate_hz)
        self.divisors = divisors
        self.ids = (command_id, first_id, second_id)
        self.rated = (rated_force_n, rated_torque_nm)
        self.frame_gap_s = frame_gap_s
        self.streaming = False
        self.silent = False
        self.samples_sent = 0  # complete, well-formed samples put on the bus
        self.commands: list[tuple[int, int]] = []
        self._bias_raw = np.zeros(6, dtype=np.int64)
        self._injections: deque[str] = deque()
        self._lock = threading.Lock()
        self._t0 = time.monotonic()
        self._bus = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True, receive_own_messages=False)
        self._closing = threading.Event()
        self._thread = threading.Thread(target=self._run, name="fake-rft", daemon=True)
        self._thread.start()

    # ---- scripting ---------------------------------------------------------------------------

    def go_silent(self) -> None:
        self.silent = True

    def resume(self) -> None:
        self.silent = False

    def inject(self, kind: str, count: int = 1) -> None:
        """Replace the next `count` samples by a malformed or broken pair (see INJECTIONS)."""
        if kind not in INJECTIONS:
            raise ValueError(f"unknown injection {kind!r}; expected one of {INJECTIONS}")
        with self._lock:
            self._injections.extend([kind] * count)

    def pending_injections(self) -> int:
        with self._lock:
            return len(self._injections)

    def close(self, timeout_s: float = 1.0) -> None:
        self._closing.set()
        self._thread.join(timeout_s)
        self._bus.shutdown()

    # ---- the device --------------------------------------------------------------------------

    def raw_counts(self, t_s: float) -> tuple[np.ndarray, int]:
        """int16 counts of the six axes at `t_s` (sensor bias removed) and the overload byte."""
        force_n, torque_nm = self.wrench_fn(t_s)
        value = np.concatenate([np.asarray(force_n, float), np.asarray(torque_nm, float)])
        counts = np.rint(value * np.repeat([self.divisors.force, self.divisors.torque], 3)).astype(np.int64)
        counts -= self._bias_raw
        rated_force, rated_torque = self.rated
        over = (counts < -32768) | (counts > 32767)
        if rated_force is not None:
            over[:3] |= np.abs(value[:3]) > rated_force
        if rated_torque is not None:
            over[3:] |= np.abs(value[3:]) > rated_torque
        overload = int(sum(1 << i for i in range(6) if over[i]))
        return np.clip(counts, -32768, 32767), overload

    def field(self, echo: int, t_s: float) -> bytes:
        counts, overload = self.raw_counts(t_s)
        axes = b"".join(int(c).to_bytes(2, "big", signed=True) for c in counts)
        return bytes([echo]) + axes + bytes([overload, 0, 0])

    def _run(self) -> None:
        next_due = time.monotonic()
        while not self._closing.is_set():
            now = time.monotonic()
            wait_s = min(0.02, max(0.0, next_due - now)) if self.streaming else 0.02
            try:
                message = self._bus.recv(timeout=wait_s)
            except can.CanError:
                return
            if message is not None:
                self._on_command(message)
                if self.streaming and next_due < time.monotonic() - 1.0 / self.rate_hz:
                    next_due = time.monotonic()  # (re)started: no burst for the time it was off
            if not self.streaming:
                continue
            now = time.monotonic()
            burst = 0
            while next_due <= now and burst < 20:  # catch up on a late wake-up, a little at a time
                if not self.silent:
                    self._send_sample(CMD_START, now - self._t0)
                next_due += 1.0 / self.rate_hz
                burst += 1
            if now - next_due > 0.05:  # far behind (a loaded machine): skip rather than flood
                next_due = now

    def _on_command(self, message: can.Message) -> None:
        command_id = self.ids[0]
        if message.arbitration_id != command_id or len(message.data) != 8:
            return
        command, argument = message.data[0], message.data[1]
        self.commands.append((command, argument))
        if command == CMD_START:
            self.streaming = True
        elif command == CMD_STOP:
            self.streaming = False
        elif command == CMD_READ_ONCE and not self.silent:
            self._send_sample(CMD_READ_ONCE, time.monotonic() - self._t0)
        elif command == CMD_BIAS:
            self._bias_raw = np.zeros(6, dtype=np.int64)
            if argument == 1:
                self._bias_raw = self.raw_counts(time.monotonic() - self._t0)[0]
        elif command == CMD_SET_RATE and argument in _RATE_OF_CODE:
            self.rate_hz = float(_RATE_OF_CODE[argument])

    def _frame(self, can_id: int, data: bytes, stamp: float) -> can.Message:
        return can.Message(arbitration_id=can_id, data=data, is_extended_id=False, timestamp=stamp)

    def _send_sample(self, echo: int, t_s: float) -> None:
        with self._lock:
            kind = self._injections.popleft() if self._injections else None
        _, first_id, second_id = self.ids
        data = self.field(echo, t_s)
        stamp = time.time()
        first = self._frame(first_id, data[:8], stamp)
        second = self._frame(second_id, data[8:], stamp + self.frame_gap_s)
        if kind is None:
            frames = [first, second]
            self.samples_sent += 1
        elif kind == "short":
            frames = [self._frame(first_id, data[:5], stamp), second]
        elif kind == "foreign_id":
            frames = [self._frame(0x321, data[:8], stamp), first, second]
            self.samples_sent += 1
        elif kind == "bad_echo":
            frames = [self._frame(first_id, bytes([0x55]) + data[1:8], stamp), second]
        elif kind == "lone_first":
            frames = [first]
        elif kind == "lone_second":
            frames = [second]
        else:  # swapped
            frames = [second, first]
        for frame in frames:
            self._bus.send(frame)
