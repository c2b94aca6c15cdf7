"""Plain values that cross the HAL boundary: motions, wrenches, progress (the pose type is `core.poses`)."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from core.poses import TcpPose


@dataclass(frozen=True)
class Motion:
    """A Cartesian motion: a named primitive and the TCP waypoints it passes through, in order.

    `kind` is one of MOTION_KINDS so that a backend can time or script a primitive;
    the waypoints are what a real arm follows. `nominal_duration_s` is a hint the
    backend may use (the fake backend does; a real one times the path itself).
    """

    kind: str
    waypoints: tuple[TcpPose, ...]
    nominal_duration_s: float | None = None

    def __post_init__(self):
        if self.kind not in MOTION_KINDS:
            raise ValueError(f"unknown motion kind {self.kind!r}; expected one of {MOTION_KINDS}")
        if not self.waypoints:
            raise ValueError(f"motion {self.kind!r} has no waypoints")


MOTION_KINDS = ("approach", "descend", "lift", "helix", "spin", "place", "recover", "home", "waypoints")


class MotionState(enum.Enum):
    IDLE = "idle"  # nothing commanded yet
    RUNNING = "running"
    DONE = "done"
    STOPPED = "stopped"  # stopped before the end (stop() or a fault)


@dataclass(frozen=True)
class MotionProgress:
    state: MotionState
    kind: str | None
    fraction: float  # 0..1 of the commanded motion


@dataclass(frozen=True)
class Wrench:
    """Wrist force (N) and torque (N m) in the sensor frame, bias removed, with a monotonic stamp."""

    force_n: np.ndarray
    torque_nm: np.ndarray
    stamp_s: float

    @property
    def force_magnitude_n(self) -> float:
        return float(np.linalg.norm(self.force_n))
