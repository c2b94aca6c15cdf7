"""The gripper pose in the cell frame: what a grasp plan hands to the arm."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TcpPose:
    """Gripper tool-centre point in the cell frame, gripper pointing straight down.

    `yaw_rad` is the direction in which the fingers close, about the cell z axis.
    """

    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float

    @property
    def position(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m, self.z_m])

    def as_list(self) -> list[float]:
        return [round(self.x_m, 4), round(self.y_m, 4), round(self.z_m, 4), round(self.yaw_rad, 4)]
