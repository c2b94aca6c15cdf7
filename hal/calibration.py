"""Camera-to-cell calibration: a rigid fit from corresponding points, its residual, its file.

Measure the same points (markers, a probe on the TCP) in the camera frame and in the cell frame;
`fit_rigid_transform` finds T_cell_camera by SVD (Kabsch), proper rotations only: a reflection,
which the bare SVD may give for noisy or planar points, is flipped out.

Calibration file (TOML; `save_calibration` writes it, `load_calibration` reads it back):

    format = "harness-cell camera calibration"
    version = 1
    n_points = 12
    rms_residual_m = 0.0004         # of the fit, over its own points
    max_residual_m = 0.0009
    # maps camera-frame points (x right, y down, z along the view; metres) into the cell frame
    T_cell_camera = [[r00, r01, r02, x], [r10, r11, r12, y], [r20, r21, r22, z], [0.0, 0.0, 0.0, 1.0]]

    [intrinsics]                    # optional: the pinhole model the points were measured with
    width_px = 1032
    height_px = 772
    fx_px = 1100.0
    fy_px = 1100.0
    cx_px = 515.5
    cy_px = 385.5

`camera_model(calibration, intrinsics)` turns it into the `CameraModel` the policy maps pixels with.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.observation import CameraModel
from hal.errors import DeviceFault

FORMAT = "harness-cell camera calibration"
VERSION = 1
_INTRINSIC_KEYS = ("width_px", "height_px", "fx_px", "fy_px", "cx_px", "cy_px")


class DegenerateCalibration(ValueError):
    """The points cannot fix a rigid transform (too few, collinear, mismatched, not finite)."""


class CalibrationFileError(DeviceFault):
    """A calibration file that is missing or cannot be used; the message names the file."""

    def __init__(self, path: str | Path, problem: str):
        super().__init__("camera calibration", f"{path}: {problem}")
        self.path = Path(path)


@dataclass(frozen=True)
class Intrinsics:
    """The pinhole part of a `CameraModel` (its pose left out), as a calibration file stores it."""

    width_px: int  # image size
    height_px: int
    fx_px: float  # focal lengths
    fy_px: float
    cx_px: float  # principal point
    cy_px: float

    def __post_init__(self):
        for name in _INTRINSIC_KEYS:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"Intrinsics.{name} must be a finite number, got {value!r}")
        if self.width_px <= 0 or self.height_px <= 0 or self.fx_px <= 0 or self.fy_px <= 0:
            raise ValueError("Intrinsics width_px, height_px, fx_px and fy_px must be > 0")
        if int(self.width_px) != self.width_px or int(self.height_px) != self.height_px:
            raise ValueError("Intrinsics width_px and height_px must be whole pixels")

    @staticmethod
    def of(camera: CameraModel) -> Intrinsics:
        """The pinhole part of `camera`."""
        return Intrinsics(camera.width_px, camera.height_px, camera.fx_px, camera.fy_px, camera.cx_px, camera.cy_px)


@dataclass(frozen=True)
class CameraCalibration:
    T_cell_camera: np.ndarray  # 4x4, metres
    rms_residual_m: float
    max_residual_m: float
    n_points: int
    intrinsics: Intrinsics | None = None

    def residuals_m(self, p_camera, p_cell) -> np.ndarray:
        """Distance (m) between each cell point and its camera point mapped through the fit."""
        return rigid_residuals_m(self.T_cell_camera, p_camera, p_cell)


def rigid_residuals_m(T_cell_camera: np.ndarray, p_camera, p_cell) -> np.ndarray:
    p_camera, p_cell = np.asarray(p_camera, float), np.asarray(p_cell, float)
    mapped = p_camera @ T_cell_camera[:3, :3].T + T_cell_camera[:3, 3]
    return np.linalg.norm(mapped - p_cell, axis=1)


def _spread_across_line_m(points: np.ndarray) -> float:
    """RMS distance of the points from their best-fit line: ~0 for collinear points."""
    singular = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    return float(singular[1] / math.sqrt(len(points)))


def fit_rigid_transform(
    p_camera, p_cell, min_spread_m: float = 0.005, intrinsics: Intrinsics | None = None
) -> CameraCalibration:
    """T_cell_camera best mapping `p_camera` (N, 3) onto `p_cell` (N, 3), least squares, with its residual.

    Raises `DegenerateCalibration` for fewer than 3 pairs, mismatched or non-finite input, or points
    that lie within `min_spread_m` of one line (the rotation about that line would be a guess).
    """
    p_camera, p_cell = np.asarray(p_camera, dtype=float), np.asarray(p_cell, dtype=float)
    if p_camera.ndim != 2 or p_camera.shape[1:] != (3,) or p_camera.shape != p_cell.shape:
        raise DegenerateCalibration(
            f"need two (N, 3) point sets of the same N, got {p_camera.shape} and {p_cell.shape}"
        )
    if len(p_camera) < 3:
        raise DegenerateCalibration(f"need at least 3 point pairs, got {len(p_camera)}")
    if not (np.isfinite(p_camera).all() and np.isfinite(p_cell).all()):
        raise DegenerateCalibration("points must be finite (a marker was not seen?)")
    for name, points in (("camera", p_camera), ("cell", p_cell)):
        spread = _spread_across_line_m(points)
        if spread < min_spread_m:
            raise DegenerateCalibration(
                f"the {name} points are (nearly) collinear: {spread * 1e3:.2f} mm RMS off "
                f"their line, need {min_spread_m * 1e3:.1f} mm; add points off the line"
            )
    centre_camera, centre_cell = p_camera.mean(axis=0), p_cell.mean(axis=0)
    H = (p_camera - centre_camera).T @ (p_cell - centre_cell)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0  # -1: the SVD's best fit is a reflection
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = centre_cell - R @ centre_camera
    residuals = rigid_residuals_m(T, p_camera, p_cell)
    return CameraCalibration(
        T, float(np.sqrt(np.mean(residuals**2))), float(residuals.max()), len(p_camera), intrinsics
    )


def camera_points(intrinsics: Intrinsics, u_px, v_px, depth_m) -> np.ndarray:
    """(N, 3) camera-frame points of pixels (u, v) at depth (metres along the view): markers seen in depth."""
    u, v, z = (np.asarray(a, dtype=float) for a in (u_px, v_px, depth_m))
    return np.stack(
        [(u - intrinsics.cx_px) / intrinsics.fx_px * z, (v - intrinsics.cy_px) / intrinsics.fy_px * z, z], axis=-1
    )


def camera_model(calibration: CameraCalibration, intrinsics: Intrinsics | None = None) -> CameraModel:
    """The pixel <-> cell mapping the policy uses, from a calibration and the camera's intrinsics."""
    intrinsics = intrinsics or calibration.intrinsics
    if intrinsics is None:
        raise ValueError("camera_model needs intrinsics: none given and none stored in the calibration")
    return CameraModel(
        int(intrinsics.width_px),
        int(intrinsics.height_px),
        float(intrinsics.fx_px),
        float(intrinsics.fy_px),
        float(intrinsics.cx_px),
        float(intrinsics.cy_px),
        np.array(calibration.T_cell_camera, dtype=float),
    )


# ---- the file ------------------------------------------------------------------------------------


def _toml_float(value: float) -> str:
    return repr(float(value))  # round-trips exactly; TOML reads Python's float syntax


def save_calibration(calibration: CameraCalibration, path: str | Path) -> Path:
    path = Path(path)
    rows = ",\n  ".join("[" + ", ".join(_toml_float(x) for x in row) + "]" for row in calibration.T_cell_camera)
    lines = [
        "# Camera-to-cell calibration (hal/calibration.py). Metres.",
        f'format = "{FORMAT}"',
        f"version = {VERSION}",
        f"n_points = {calibration.n_points}",
        f"rms_residual_m = {_toml_float(calibration.rms_residual_m)}",
        f"max_residual_m = {_toml_float(calibration.max_residual_m)}",
        "# maps camera-frame points (x right, y down, z along the view) into the cell frame",
        f"T_cell_camera = [\n  {rows},\n]",
    ]
    if calibration.intrinsics is not None:
        lines += ["", "[intrinsics]"]
        for key in _INTRINSIC_KEYS:
            value = getattr(calibration.intrinsics, key)
            lines.append(f"{key} = {int(value) if key in ('width_px', 'height_px') else _toml_float(value)}")
    path.write_text("\n".join(lines) + "\n")
    return path


def load_calibration(path: str | Path) -> CameraCalibration:
    """Read a calibration file; `CalibrationFileError` naming the file and the problem if it cannot be used."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise CalibrationFileError(path, "calibration file does not exist: calibrate the camera first") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise CalibrationFileError(path, f"corrupt calibration file ({error})") from None
    known = {"format", "version", "n_points", "rms_residual_m", "max_residual_m", "T_cell_camera", "intrinsics"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise CalibrationFileError(path, f"unknown key(s) {', '.join(unknown)}")
    if data.get("format") != FORMAT or data.get("version") != VERSION:
        raise CalibrationFileError(
            path,
            f"not a {FORMAT!r} version {VERSION} file (format {data.get('format')!r}, version {data.get('version')!r})",
        )
    for key in ("n_points", "rms_residual_m", "max_residual_m", "T_cell_camera"):
        if key not in data:
            raise CalibrationFileError(path, f"missing key {key}")
    try:
        T = np.array(data["T_cell_camera"], dtype=float)
    except (TypeError, ValueError):
        T = None
    if T is None or T.shape != (4, 4) or not np.isfinite(T).all():
        raise CalibrationFileError(path, "T_cell_camera must be a 4x4 array of finite numbers")
    R = T[:3, :3]
    if not np.allclose(T[3], [0, 0, 0, 1]) or not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise CalibrationFileError(
            path,
            "T_cell_camera is not a rigid transform (rotation not orthonormal, a reflection, or last row not 0 0 0 1)",
        )
    residuals = []
    for key in ("rms_residual_m", "max_residual_m"):
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
            raise CalibrationFileError(path, f"{key} must be a number >= 0, got {value!r}")
        residuals.append(float(value))
    if not isinstance(data["n_points"], int) or data["n_points"] < 3:
        raise CalibrationFileError(path, f"n_points must be an integer >= 3, got {data['n_points']!r}")
    intrinsics = None
    if "intrinsics" in data:
        table = data["intrinsics"]
        if not isinstance(table, dict) or set(table) != set(_INTRINSIC_KEYS):
            raise CalibrationFileError(path, f"[intrinsics] needs exactly {', '.join(_INTRINSIC_KEYS)}")
        try:
            intrinsics = Intrinsics(**table)
        except ValueError as error:
            raise CalibrationFileError(path, f"[intrinsics]: {error}") from None
    return CameraCalibration(T, residuals[0], residuals[1], data["n_points"], intrinsics)
