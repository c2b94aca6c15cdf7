"""Rendered views of the calibration marker: a camera's image (and depth) of the plate on the gripper.

For tests and rehearsals of `hal.marker_calibration`: a known camera renders the views, the fit must find it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np

from core.observation import CameraModel
from core.poses import TcpPose
from hal.calibration import Intrinsics
from hal.marker_calibration import MarkerSpec, MarkerView, as_intrinsics, tool_pose_matrix

# ---- rendering -----------------------------------------------------------------------------------


def render_marker_view(
    camera: Intrinsics | CameraModel,
    T_camera_marker: np.ndarray,
    marker: MarkerSpec,
    noise_sigma_grey: float = 0.0,
    rng: np.random.Generator | int | None = None,
    background_grey: int = 70,
    supersample: int = 4,
) -> np.ndarray:
    """(H, W) uint8 greyscale image of the marker (on its white margin) as a pinhole camera sees it.

    `T_camera_marker`: the marker frame (OpenCV's: centre, x right, y up on the print, z toward the
    viewer) in the camera frame. Drawn supersampled and averaged down, so that edges are anti-aliased
    as a real sensor's are; `noise_sigma_grey` adds Gaussian noise per pixel (grey levels).
    """
    intrinsics = as_intrinsics(camera)
    width, height = int(intrinsics.width_px), int(intrinsics.height_px)
    T = np.asarray(T_camera_marker, dtype=float)
    image = np.full((height, width), float(background_grey))
    cells = marker.aruco_dictionary().markerSize + 2  # data bits plus the black border
    texel_px = 16
    side_px = cells * texel_px
    margin_px = int(round(marker.margin_m / marker.side_m * side_px))
    texture = np.full((side_px + 2 * margin_px,) * 2, 255, dtype=np.uint8)
    texture[margin_px : margin_px + side_px, margin_px : margin_px + side_px] = cv2.aruco.generateImageMarker(
        marker.aruco_dictionary(), marker.marker_id, side_px, borderBits=1
    )
    texture = np.where(texture > 127, 225, 25).astype(np.uint8)  # printed black and white under light
    plate_m = marker.side_m / 2 + marker.margin_m
    plate = np.array([[-plate_m, plate_m, 0], [plate_m, plate_m, 0], [plate_m, -plate_m, 0], [-plate_m, -plate_m, 0]])
    in_camera = plate @ T[:3, :3].T + T[:3, 3]
    if (in_camera[:, 2] <= 1e-3).any():
        raise ValueError("render_marker_view: the marker is (partly) behind the camera")
    u = intrinsics.fx_px * in_camera[:, 0] / in_camera[:, 2] + intrinsics.cx_px
    v = intrinsics.fy_px * in_camera[:, 1] / in_camera[:, 2] + intrinsics.cy_px
    x0, x1 = max(int(math.floor(u.min())) - 2, 0), min(int(math.ceil(u.max())) + 3, width)
    y0, y1 = max(int(math.floor(v.min())) - 2, 0), min(int(math.ceil(v.max())) + 3, height)
    if x0 < x1 and y0 < y1:
        s = int(supersample)
        # output pixel (u, v) -> supersampled pixel (s (u - x0) + (s - 1) / 2, ...): pixel centres at integers
        target = np.column_stack([s * (u - x0) + (s - 1) / 2, s * (v - y0) + (s - 1) / 2]).astype(np.float32)
        n = texture.shape[0]
        source = np.array([[-0.5, -0.5], [n - 0.5, -0.5], [n - 0.5, n - 0.5], [-0.5, n - 0.5]], dtype=np.float32)
        H = cv2.getPerspectiveTransform(source, target)
        size = ((x1 - x0) * s, (y1 - y0) * s)
        # bilinear with a zero border: the plate's colour weighted by its coverage, so the edge blends
        drawn = cv2.warpPerspective(texture.astype(np.float32), H, size, flags=cv2.INTER_LINEAR, borderValue=0)
        coverage = cv2.warpPerspective(
            np.ones(texture.shape, np.float32), H, size, flags=cv2.INTER_LINEAR, borderValue=0
        )
        drawn = drawn + (1.0 - coverage) * background_grey
        image[y0:y1, x0:x1] = cv2.resize(drawn, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
    if noise_sigma_grey > 0:
        image = image + np.random.default_rng(rng).normal(0.0, noise_sigma_grey, image.shape)
    return np.clip(np.round(image), 0, 255).astype(np.uint8)


def render_marker_depth(
    camera: Intrinsics | CameraModel,
    T_camera_marker: np.ndarray,
    marker: MarkerSpec,
    noise_sigma_m: float = 0.0,
    rng: np.random.Generator | int | None = None,
) -> np.ndarray:
    """(H, W) float32 depth (metres along the view) of the marker's plate, NaN elsewhere (`render_marker_view`)."""
    intrinsics = as_intrinsics(camera)
    T = np.asarray(T_camera_marker, dtype=float)
    width, height = int(intrinsics.width_px), int(intrinsics.height_px)
    uu, vv = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    rays = np.stack([(uu - intrinsics.cx_px) / intrinsics.fx_px, (vv - intrinsics.cy_px) / intrinsics.fy_px], -1)
    normal, origin = T[:3, 2], T[:3, 3]
    denominator = rays @ normal[:2] + normal[2]  # ray (x, y, 1) . n
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = (origin @ normal) / denominator
    points = np.concatenate([rays * depth[..., None], depth[..., None]], -1)
    local = (points - origin) @ T[:3, :3]  # into the marker frame
    plate_m = marker.side_m / 2 + marker.margin_m
    on_plate = (np.abs(local[..., 0]) <= plate_m) & (np.abs(local[..., 1]) <= plate_m) & (depth > 0)
    if noise_sigma_m > 0:
        depth = depth + np.random.default_rng(rng).normal(0.0, noise_sigma_m, depth.shape)
    return np.where(on_plate, depth, np.nan).astype(np.float32)


# ---- rehearsal -----------------------------------------------------------------------------------


def plate_in_tool(marker: MarkerSpec) -> np.ndarray:
    """4x4 T_tool_marker of a plate facing up at the camera: marker x along tool x, marker z up (tool z down)."""
    T = np.diag([1.0, -1.0, -1.0, 1.0])
    T[:3, 3] = marker.offset_tool_m
    return T


def spread_tool_poses(
    n: int,
    seed: int,
    low_m: tuple[float, float, float] = (0.3, -0.2, 0.1),
    high_m: tuple[float, float, float] = (0.6, 0.2, 0.35),
    tilt_deg: tuple[float, float] = (3.0, 10.0),
) -> list[np.ndarray]:
    """`n` T_cell_tool in the box `low_m`..`high_m` (cell frame), yaw varied, tilted about a random horizontal
    axis: the spread of poses an operator should teach (an offset error shows only where the orientation varies)."""
    rng = np.random.default_rng(seed)
    poses = []
    for _ in range(n):
        x, y, z = rng.uniform(low_m, high_m)
        T = tool_pose_matrix(TcpPose(x, y, z, rng.uniform(-math.pi / 2, math.pi / 2)))
        axis = np.array([*rng.normal(size=2), 0.0])
        T[:3, :3] = _rotation(axis / np.linalg.norm(axis), math.radians(rng.uniform(*tilt_deg))) @ T[:3, :3]
        poses.append(T)
    return poses


def rendered_views(
    T_cell_camera: np.ndarray,
    intrinsics: Intrinsics | CameraModel,
    marker: MarkerSpec,
    tool_poses: Sequence[np.ndarray],
    noise_sigma_grey: float = 2.0,
    depth_noise_sigma_m: float | None = 0.0003,
) -> list[MarkerView]:
    """What a camera at `T_cell_camera` sees of the marker plate at each tool pose (named "view 1".. ),
    with image noise and, unless `depth_noise_sigma_m` is None, a depth map."""
    views = []
    for i, T_cell_tool in enumerate(tool_poses):
        T_camera_marker = np.linalg.inv(T_cell_camera) @ T_cell_tool @ plate_in_tool(marker)
        image = render_marker_view(intrinsics, T_camera_marker, marker, noise_sigma_grey=noise_sigma_grey, rng=i)
        depth = None
        if depth_noise_sigma_m is not None:
            depth = render_marker_depth(intrinsics, T_camera_marker, marker, depth_noise_sigma_m, rng=100 + i)
        views.append(MarkerView(f"view {i + 1}", image, T_cell_tool, depth))
    return views


def _rotation(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle_rad) * K + (1 - math.cos(angle_rad)) * K @ K
