"""A commanded motion as a path in time: pose, distance travelled and helix angle at any fraction.

The arm moves from where it is through the waypoints at uniform speed, where a yaw change counts as
path length on a lever of `yaw_path_radius_m` (so a spin in place takes time too).

Helix angle: the angle the path winds around the helix centre c_H (`helix_center_xy_m`, the cell's
helix centre), unwrapped, as executed so far. An elliptic helix started anywhere around c_H has wound
exactly pi, 2 pi, 4 pi after half, one, two turns, however it blends in from the lifted grasp; a vertical
lift winds nothing (the turning of the path's own direction would not: the blend from the grasp onto the
ellipse throws it off by up to a half turn).
"""

from __future__ import annotations

import numpy as np

from core.poses import TcpPose
from hal.simulated.config_fields import ArmMotion
from hal.types import Motion


class MotionPath:
    def __init__(self, motion: Motion, start: TcpPose, duration_s: float, config: ArmMotion):
        self.kind = motion.kind
        self.duration_s = float(duration_s)
        poses = (start, *motion.waypoints)
        self._xyz = np.array([[p.x_m, p.y_m, p.z_m] for p in poses])
        self._yaw = np.array([p.yaw_rad for p in poses])
        steps = np.linalg.norm(np.diff(self._xyz, axis=0), axis=1)
        cost = steps + config.yaw_path_radius_m * np.abs(np.diff(self._yaw))
        if cost.sum() <= 1e-12:
            cost = np.ones_like(cost)  # nowhere to go: spend the time evenly over the waypoints
        self._s = np.concatenate([[0.0], np.cumsum(cost)]) / cost.sum()
        self._travel = np.concatenate([[0.0], np.cumsum(steps)])
        self._helix = _winding(self._xyz[:, :2], np.asarray(config.helix_center_xy_m, float))

    def pose_at(self, fraction: float) -> TcpPose:
        s = min(max(fraction, 0.0), 1.0)
        x, y, z = (float(np.interp(s, self._s, self._xyz[:, k])) for k in range(3))
        return TcpPose(x, y, z, float(np.interp(s, self._s, self._yaw)))

    def travel_at(self, fraction: float) -> float:
        return float(np.interp(min(max(fraction, 0.0), 1.0), self._s, self._travel))

    def helix_angle_at(self, fraction: float) -> float:
        return float(np.interp(min(max(fraction, 0.0), 1.0), self._s, self._helix))

    @property
    def total_helix_angle_rad(self) -> float:
        return float(self._helix[-1])


def _winding(xy: np.ndarray, centre: np.ndarray, min_radius_m: float = 0.01) -> np.ndarray:
    """Angle wound around `centre` up to each point, never decreasing (effort done is not undone)."""
    rel = xy - centre
    angle = np.arctan2(rel[:, 1], rel[:, 0])
    step = (np.diff(angle) + np.pi) % (2 * np.pi) - np.pi
    # points right at the centre have no meaningful bearing
    far = np.linalg.norm(rel, axis=1) > min_radius_m
    step[~(far[:-1] & far[1:])] = 0.0
    wound = np.abs(np.concatenate([[0.0], np.cumsum(step)]))
    return np.maximum.accumulate(wound)
