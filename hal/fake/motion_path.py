"""A commanded motion as a path in time: pose, distance travelled and helix angle at any fraction.

The arm moves from where it is through the waypoints at uniform speed, where a yaw change counts as
path length on a lever of `yaw_path_radius_m` (so a spin in place takes time too).

Helix angle: the total turning of the path's direction in x-y. For an elliptic helix this equals the
angle swept around its centre c_H after every half turn (pi, 2 pi, 4 pi exactly), it needs no knowledge of
c_H, and it ignores the vertical lift at the start. Corners sharper than `helix_junction_turn_rad` (the
step from the lift onto the ellipse) are junctions, not winding, and do not count.
"""

from __future__ import annotations

import numpy as np

from hal.fake.config import FakeConfig
from hal.types import Motion, TcpPose


class MotionPath:
    def __init__(self, motion: Motion, start: TcpPose, duration_s: float, config: FakeConfig):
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
        self._helix = np.concatenate([[0.0], _turning(self._xyz[:, :2], config.helix_junction_turn_rad)])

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


def _turning(xy: np.ndarray, junction_rad: float) -> np.ndarray:
    """Cumulative |turning| of the x-y direction, per path step (length len(xy) - 1).

    Chords of a sampled curve turn one sample step less than the curve between its first and last
    sample; half a turn is credited on the first and last chord to make that up.
    """
    d = np.diff(xy, axis=0)
    length = np.linalg.norm(d, axis=1)
    heading = np.arctan2(d[:, 1], d[:, 0])
    moving = np.nonzero(length > 1e-4)[0]
    turn_at_step = np.zeros(len(d))
    counted = []
    for last, i in zip(moving[:-1], moving[1:]):
        turn = (heading[i] - heading[last] + np.pi) % (2 * np.pi) - np.pi
        if abs(turn) <= junction_rad:
            turn_at_step[i] = turn
            counted.append((last, i, turn))
    if counted:
        first_chord, _, first_turn = counted[0]
        _, last_chord, last_turn = counted[-1]
        turn_at_step[first_chord] += first_turn / 2
        turn_at_step[last_chord] += last_turn / 2
    # winding in one sense adds up, a wiggle back and forth cancels out; effort done is never undone
    return np.maximum.accumulate(np.abs(np.cumsum(turn_at_step)))
