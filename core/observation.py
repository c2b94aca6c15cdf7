"""What the policy sees: a depth frame and the camera model that maps its pixels to the cell.

These types live on the policy side so that the policy never imports `hal/`; every
camera backend produces a `DepthFrame`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class BadObservation(ValueError):
    """A depth frame that cannot be planned on (empty, wrong shape, no valid pixels...)."""


@dataclass(frozen=True)
class CameraModel:
    """Pinhole camera with its pose in the cell frame.

    Depth is the distance along the optical axis (metres), as depth cameras report it.
    `T_cell_camera` maps camera-frame points (x right, y down, z along the view) into
    the cell frame, whose z axis points up from the bin floor plane.
    """

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    T_cell_camera: np.ndarray = field(repr=False)

    @staticmethod
    def looking_down(
        width_px: int,
        height_px: int,
        focal_px: float,
        position_cell_m: tuple[float, float, float],
        yaw_rad: float = 0.0,
    ) -> CameraModel:
        """A camera at `position_cell_m` looking straight down (image x along cell x for yaw 0)."""
        c, s = np.cos(yaw_rad), np.sin(yaw_rad)
        # camera x -> cell (c, s, 0); camera y -> cell (s, -c, 0); camera z (view) -> cell -z
        R = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = position_cell_m
        return CameraModel(
            width_px, height_px, float(focal_px), float(focal_px), (width_px - 1) / 2.0, (height_px - 1) / 2.0, T
        )

    def pixel_rays_camera(self) -> np.ndarray:
        """(H, W, 3) camera-frame ray directions scaled so that z = 1 (multiply by depth)."""
        u = (np.arange(self.width_px) - self.cx_px) / self.fx_px
        v = (np.arange(self.height_px) - self.cy_px) / self.fy_px
        uu, vv = np.meshgrid(u, v)
        return np.stack([uu, vv, np.ones_like(uu)], axis=-1)

    def points_cell(self, depth_m: np.ndarray) -> np.ndarray:
        """(H, W, 3) cell-frame points of every pixel; NaN where depth is NaN."""
        p_camera = self.pixel_rays_camera() * depth_m[..., None]
        return p_camera @ self.T_cell_camera[:3, :3].T + self.T_cell_camera[:3, 3]

    def pixel_to_cell(self, u_px: float, v_px: float, depth_m: float) -> np.ndarray:
        p_camera = np.array(
            [(u_px - self.cx_px) / self.fx_px * depth_m, (v_px - self.cy_px) / self.fy_px * depth_m, depth_m]
        )
        return self.T_cell_camera[:3, :3] @ p_camera + self.T_cell_camera[:3, 3]

    def cell_to_pixel(self, p_cell: np.ndarray) -> tuple[float, float, float]:
        """(u, v, depth) of a cell-frame point."""
        R, t = self.T_cell_camera[:3, :3], self.T_cell_camera[:3, 3]
        p_camera = R.T @ (np.asarray(p_cell, dtype=float) - t)
        return (
            self.fx_px * p_camera[0] / p_camera[2] + self.cx_px,
            self.fy_px * p_camera[1] / p_camera[2] + self.cy_px,
            float(p_camera[2]),
        )

    def metres_per_pixel(self, depth_m: float) -> float:
        return depth_m / self.fx_px

    def image_angle_to_cell_yaw(self, angle_image_rad: float) -> float:
        """Yaw in the cell frame of a direction drawn at `angle_image_rad` in the image (u right, v down)."""
        d_camera = np.array([np.cos(angle_image_rad), np.sin(angle_image_rad), 0.0])
        d_cell = self.T_cell_camera[:3, :3] @ d_camera
        return float(np.arctan2(d_cell[1], d_cell[0]))


@dataclass(frozen=True)
class DepthFrame:
    """One top-down depth capture: metres along the optical axis, float32 HxW, NaN = no data."""

    depth_m: np.ndarray
    camera: CameraModel
    stamp_s: float  # monotonic clock of the backend that captured it
    sequence: int = 0

    def validate(self) -> None:
        """Raise `BadObservation` naming what is wrong with this frame."""
        d = self.depth_m
        if not isinstance(d, np.ndarray) or d.ndim != 2:
            raise BadObservation(f"depth frame must be a 2-D array, got {getattr(d, 'shape', type(d))}")
        if d.size == 0:
            raise BadObservation("depth frame is empty")
        if d.shape != (self.camera.height_px, self.camera.width_px):
            raise BadObservation(
                f"depth frame is {d.shape[1]}x{d.shape[0]} px but the camera model is "
                f"{self.camera.width_px}x{self.camera.height_px}: check the camera config"
            )
        if d.dtype != np.float32:
            raise BadObservation(f"depth frame must be float32 metres, got {d.dtype}")
        valid = np.isfinite(d)
        if not valid.any():
            raise BadObservation("depth frame has no valid pixel (all NaN): check the camera and its lighting")
        if (d[valid] <= 0).any():
            raise BadObservation("depth frame has non-positive depths: depth must be metres along the view axis")

    def heights_cell(self) -> np.ndarray:
        """(H, W) height of every pixel above the cell's z = 0 plane (the bin floor); NaN where no data."""
        return self.camera.points_cell(self.depth_m)[..., 2].astype(np.float32)
