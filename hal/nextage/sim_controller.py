"""A simulated hrpsys controller for the bridge: plays joint-angle sequences in real time.

It speaks what the real controller speaks through `bridge_server.BridgeServer` (servo, play per
group with a duration per point, stop, read-back, status), so the cell's client runs unchanged
against it. A control thread steps every `control_period_s`, interpolating linearly between
points; `stop()` freezes every group at its last commanded angles, so nothing moves after it
returns (well within one control period).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from hal.nextage.bridge_server import FAULT_BAD_REQUEST, FAULT_BUSY, FAULT_SAFETY_STOP, FAULT_SERVO_OFF, ControllerError

GROUP_SIZES = {"torso": 1, "head": 2, "rarm": 6, "larm": 6}

# The paper's lab initial pose (reference/nextage/README.md), degrees.
INITIAL_POSE_DEG = {
    "torso": (0.0,),
    "head": (0.0, 0.0),
    "rarm": (-10.0, -25.7, -127.5, 0.0, 0.0, 0.0),
    "larm": (23.0, -25.7, -127.5, -7.0, 0.0, 0.0),
}


@dataclass
class _Playback:
    start_rad: np.ndarray
    points_rad: np.ndarray  # (n, joints)
    ends_s: np.ndarray  # cumulative end time of each point since start
    started_s: float

    def at(self, now_s: float) -> tuple[np.ndarray, bool]:
        """Commanded angles at `now_s` and whether the sequence is over."""
        t = now_s - self.started_s
        if t >= self.ends_s[-1]:
            return self.points_rad[-1].copy(), True
        i = int(np.searchsorted(self.ends_s, t, side="right"))
        begin_s = self.ends_s[i - 1] if i > 0 else 0.0
        previous = self.points_rad[i - 1] if i > 0 else self.start_rad
        fraction = (t - begin_s) / (self.ends_s[i] - begin_s)
        return previous + fraction * (self.points_rad[i] - previous), False


class SimController:
    """Thread-safe stand-in for hrpsys. Starts with the servos off, at the initial pose.

    `joint_limits_rad` (group -> (lower, upper) arrays) makes `play` refuse points outside them,
    as the real controller's soft limits would; without it nothing is checked.
    """

    def __init__(
        self,
        control_period_s: float = 0.005,
        initial_pose_rad: dict | None = None,
        joint_limits_rad: dict | None = None,
        clock=time.monotonic,
    ):
        if control_period_s <= 0:
            raise ValueError("control_period_s must be > 0")
        self.control_period_s = control_period_s
        self._clock = clock
        pose = initial_pose_rad or {g: np.radians(a) for g, a in INITIAL_POSE_DEG.items()}
        self._initial = {g: np.array(pose[g], dtype=float) for g in GROUP_SIZES}
        self._limits = {
            g: (np.asarray(lo, float), np.asarray(hi, float)) for g, (lo, hi) in (joint_limits_rad or {}).items()
        }
        self._angles = {g: a.copy() for g, a in self._initial.items()}
        self._playing: dict[str, _Playback] = {}
        self._servo_on = False
        self._fault = ""
        self._safety_stop = ""
        self.ticks = 0
        self._lock = threading.Lock()
        self._closing = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sim-controller", daemon=True)
        self._thread.start()

    def close(self, timeout_s: float = 1.0) -> None:
        self._closing.set()
        self._thread.join(timeout_s)

    # ---- the controller protocol (see bridge_server.BridgeServer) ----------------------------

    def group_sizes(self) -> dict[str, int]:
        return dict(GROUP_SIZES)

    def servo_on(self) -> None:
        with self._lock:
            if self._safety_stop:
                raise ControllerError(FAULT_SAFETY_STOP, self._safety_stop)
            self._servo_on = True

    def servo_off(self) -> None:
        with self._lock:
            self._playing.clear()  # the brakes hold the arm where it is
            self._servo_on = False

    def go_initial(self, duration_s: float) -> None:
        with self._lock:
            self._check_can_move(GROUP_SIZES)
            for group, target in self._initial.items():
                self._start(group, target[None, :], np.array([duration_s]))

    def play(self, group: str, angles_rad: list, durations_s: list) -> None:
        points = np.asarray(angles_rad, dtype=float)
        if group not in GROUP_SIZES or points.ndim != 2 or points.shape[1] != GROUP_SIZES[group]:
            raise ControllerError(FAULT_BAD_REQUEST, f"play: {group!r} needs points of {GROUP_SIZES.get(group)} angles")
        if group in self._limits:
            lower, upper = self._limits[group]
            outside = np.argwhere((points < lower) | (points > upper))
            if len(outside):
                i, j = outside[0]
                raise ControllerError(
                    FAULT_BAD_REQUEST,
                    f"point {i} joint {j} of {group} at {points[i, j]:.4f} rad "
                    f"is outside [{lower[j]:.4f}, {upper[j]:.4f}]",
                )
        with self._lock:
            self._check_can_move((group,))
            self._start(group, points, np.asarray(durations_s, dtype=float))

    def stop(self) -> None:
        with self._lock:
            self._playing.clear()

    def joint_angles(self, group: str) -> list[float]:
        with self._lock:
            return [float(a) for a in self._angles[group]]

    def status(self) -> dict:
        with self._lock:
            return {
                "moving": bool(self._playing),
                "servo_on": self._servo_on,
                "fault": self._fault,
                "safety_stop": self._safety_stop,
            }

    # ---- what only a simulation can do -------------------------------------------------------

    def trigger_safety_stop(self, reason: str = "emergency stop pressed") -> None:
        """A protective stop: motion halts, servos drop out, it latches until `reset_safety_stop`."""
        with self._lock:
            self._playing.clear()
            self._servo_on = False
            self._safety_stop = reason

    def reset_safety_stop(self) -> None:
        with self._lock:
            self._safety_stop = ""

    def set_fault(self, text: str) -> None:
        """Report a controller fault in status() (empty text clears it)."""
        with self._lock:
            self._fault = text

    # ---- internals ---------------------------------------------------------------------------

    def _check_can_move(self, groups) -> None:
        if self._safety_stop:
            raise ControllerError(FAULT_SAFETY_STOP, self._safety_stop)
        if not self._servo_on:
            raise ControllerError(FAULT_SERVO_OFF, "servos are off: call servo_on first")
        busy = [g for g in groups if g in self._playing]
        if busy:
            raise ControllerError(FAULT_BUSY, f"{', '.join(busy)} still moving: stop first")

    def _start(self, group: str, points: np.ndarray, durations_s: np.ndarray) -> None:
        if len(points) != len(durations_s) or (durations_s <= 0).any():
            raise ControllerError(FAULT_BAD_REQUEST, "one duration > 0 s per point is needed")
        self._playing[group] = _Playback(self._angles[group].copy(), points, np.cumsum(durations_s), self._clock())

    def _run(self) -> None:
        next_tick = self._clock()
        while not self._closing.is_set():
            now = self._clock()
            with self._lock:
                for group, playback in list(self._playing.items()):
                    self._angles[group], done = playback.at(now)
                    if done:
                        del self._playing[group]
                self.ticks += 1
            next_tick += self.control_period_s
            if next_tick < now:  # fell behind (a loaded machine): do not burst to catch up
                next_tick = now + self.control_period_s
            self._closing.wait(max(0.0, next_tick - self._clock()))
