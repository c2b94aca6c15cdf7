"""Safety supervisor between the tree and the arm.

The Python tree is not a safety function (the robot controller and the hardwired e-stop
are), but it must never be the reason the arm does something unsafe. The supervisor wraps
the backend's arm and, for every command:

- refuses a motion whose TCP path leaves the workspace fence (boxes over the bin, the
  transit corridor and the output bin, and never lower than a minimum height over the bin
  floor) before anything moves;
- stops the arm and latches a protective stop when the wrist force exceeds its limit;
- holds the arm when the tree stops ticking while a motion runs (heartbeat watchdog, wall
  clock backends);
- once latched (protective stop, e-stop, watchdog), refuses every motion until an operator
  calls `reset()`: no automatic restart.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from core.poses import TcpPose
from hal.errors import SafetyStop, Unreachable
from hal.geometry import BinGeometry
from hal.interfaces import Arm, ForceTorqueSensor
from hal.primitives import PickGeometry, PickSteps
from hal.types import Motion, MotionProgress, MotionState


class FenceViolation(Unreachable):
    """A commanded TCP path leaves the workspace fence; nothing was moved."""


@dataclass(frozen=True)
class SafetyConfig:
    min_height_over_floor_m: float = 0.0  # fingertips never below the bin floor (FGE grasps a lone cable near it)
    fence_margin_m: float = 0.06  # the bin and output-bin boxes extend this far past them in x and y
    fence_top_m: float = 0.70  # no TCP above this height
    max_force_n: float = 30.0  # wrist force magnitude that triggers a protective stop
    force_read_timeout_s: float = 0.2
    heartbeat_timeout_s: float = 1.0  # tree silent this long while the arm moves: hold (0 = off)
    path_check_step_m: float = 0.01  # TCP paths are checked at least this densely between waypoints


@dataclass(frozen=True)
class Box:
    name: str
    min_m: tuple[float, float, float]
    max_m: tuple[float, float, float]

    def contains(self, p: np.ndarray) -> np.ndarray:
        return np.all((p >= np.array(self.min_m) - 1e-9) & (p <= np.array(self.max_m) + 1e-9), axis=-1)


def workspace_fence(bin_geometry: BinGeometry, pick: PickGeometry, safety: SafetyConfig) -> tuple[Box, ...]:
    """Over the bin (down to the minimum height), over the output bin, and the corridor between at travel height."""
    m, top = safety.fence_margin_m, safety.fence_top_m
    b = bin_geometry
    bin_box = Box(
        "bin",
        (
            b.center_x_m - b.size_x_m / 2 - m,
            b.center_y_m - b.size_y_m / 2 - m,
            b.floor_z_m + safety.min_height_over_floor_m,
        ),
        (b.center_x_m + b.size_x_m / 2 + m, b.center_y_m + b.size_y_m / 2 + m, top),
    )
    place_box = Box(
        "output bin",
        (pick.place_x_m - m, pick.place_y_m - m, pick.place_z_m - 0.05),
        (pick.place_x_m + m, pick.place_y_m + m, top),
    )
    lo = np.minimum(bin_box.min_m, place_box.min_m)
    hi = np.maximum(bin_box.max_m, place_box.max_m)
    corridor = Box("transit corridor", (lo[0], lo[1], pick.travel_height_m - 0.02), (hi[0], hi[1], top))
    return bin_box, place_box, corridor


def first_point_outside(path: np.ndarray, fence: tuple[Box, ...], step_m: float) -> tuple[int, np.ndarray] | None:
    """(segment index, point) of the first point on the polyline `path` (N x 3) outside every box."""
    for i in range(len(path) - 1):
        a, b = path[i], path[i + 1]
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step_m)))
        points = a + (b - a) * (np.arange(n + 1)[:, None] / n)
        inside = np.zeros(len(points), bool)
        for box in fence:
            inside |= box.contains(points)
        if not inside.all():
            return i, points[np.argmin(inside)]
    return None


class SafetySupervisor(Arm):
    """An Arm that checks every command before the wrapped arm sees it."""

    name = "safety"

    def __init__(
        self,
        arm: Arm,
        wrist: ForceTorqueSensor,
        fence: tuple[Box, ...],
        config: SafetyConfig,
        watchdog_thread: bool = False,
        clock=None,
    ):
        self.arm = arm
        self.clock = clock
        self.last_motion_end_s = float("-inf")  # on `clock`: a frame older than this shows a scene since moved
        self.wrist = wrist
        self.fence = fence
        self.config = config
        self.latched_reason: str | None = None
        self._last_heartbeat = time.monotonic()
        self._moving = False
        self._lock = threading.Lock()
        self._watchdog: threading.Thread | None = None
        self._stop_watchdog = threading.Event()
        self._want_watchdog = watchdog_thread and config.heartbeat_timeout_s > 0

    # ---- lifecycle: the watchdog runs while connected. The arm itself is connected by its
    # backend; connect()/disconnect() here are for a supervisor used as the arm on its own.

    def connect(self) -> None:
        self.arm.connect()
        self.connect_watchdog()

    def disconnect(self) -> None:
        self.disconnect_watchdog()
        self.arm.disconnect()

    def connect_watchdog(self) -> None:
        if self._want_watchdog and self._watchdog is None:
            self._stop_watchdog.clear()
            self._watchdog = threading.Thread(target=self._watch, name="heartbeat-watchdog", daemon=True)
            self._watchdog.start()

    def disconnect_watchdog(self) -> None:
        self._stop_watchdog.set()
        if self._watchdog is not None:
            self._watchdog.join(timeout=2.0)
            self._watchdog = None

    # ---- Arm

    def start_motion(self, motion: Motion) -> None:
        self.heartbeat()
        if self.latched_reason:
            raise SafetyStop(self.name, f"{self.latched_reason}; an operator must reset it before anything moves")
        self._check_force()  # a load over the limit while still (a collision, a stuck pull): nothing moves
        self._check_fence(self.arm.tcp_pose(), motion)
        self.arm.start_motion(motion)
        self._moving = True

    def poll_motion(self) -> MotionProgress:
        self.heartbeat()
        if self.latched_reason:
            raise SafetyStop(self.name, self.latched_reason)
        progress = self.arm.poll_motion()
        was_moving, self._moving = self._moving, progress.state is MotionState.RUNNING
        if was_moving and not self._moving and self.clock is not None:
            self.last_motion_end_s = self.clock.now()
        if self._moving:
            self._check_force()
        return progress

    def stop(self) -> None:
        self._moving = False
        self.arm.stop()

    def tcp_pose(self) -> TcpPose:
        return self.arm.tcp_pose()

    def pick_problem(self, pick: PickSteps) -> str | None:
        """The fence on every motion of the attempt as drawn, then the arm's own planning."""
        try:
            for start, motion in pick.nominal_motions(self.arm.tcp_pose()):
                self._check_fence(start, motion)
        except FenceViolation as outside:
            return str(outside)
        return self.arm.pick_problem(pick)

    # ---- the checks

    def heartbeat(self) -> None:
        """The tree is alive (called on every command and poll, i.e. every tick of a motion)."""
        self._last_heartbeat = time.monotonic()

    def check_watchdog(self, now_s: float | None = None) -> bool:
        """Hold the arm if it moves and the tree has been silent too long. True when it tripped."""
        now_s = time.monotonic() if now_s is None else now_s
        silent_s = now_s - self._last_heartbeat
        if self._moving and self.config.heartbeat_timeout_s > 0 and silent_s > self.config.heartbeat_timeout_s:
            self._latch(f"watchdog: the tree stopped ticking for {silent_s:.2f} s while the arm moved")
            return True
        return False

    def reset(self) -> None:
        """Operator reset of a latched stop (after checking the cell)."""
        self.latched_reason = None

    def _check_fence(self, start: TcpPose, motion: Motion) -> None:
        path = np.array([p.position for p in (start, *motion.waypoints)])
        outside = first_point_outside(path, self.fence, self.config.path_check_step_m)
        if outside is not None:
            segment, point = outside
            raise FenceViolation(
                self.name,
                f"{motion.kind} path leaves the workspace fence at "
                f"{np.round(point, 3).tolist()} (towards waypoint {segment}); "
                "nothing was moved",
                waypoint_index=segment,
            )

    def _check_force(self) -> None:
        # A silent sensor raises DeviceTimeout here: no force limit can be kept without it, so the arm stops.
        force_n = self.wrist.read(timeout_s=self.config.force_read_timeout_s).force_magnitude_n
        if force_n > self.config.max_force_n:
            self._latch(f"protective stop: wrist force {force_n:.1f} N over the {self.config.max_force_n:.1f} N limit")
            raise SafetyStop(self.name, self.latched_reason)

    def _latch(self, reason: str) -> None:
        with self._lock:
            if not self.latched_reason:
                self.latched_reason = reason
            self._moving = False
            self.arm.stop()

    def _watch(self) -> None:
        period_s = self.config.heartbeat_timeout_s / 4
        while not self._stop_watchdog.wait(period_s):
            self.check_watchdog()
