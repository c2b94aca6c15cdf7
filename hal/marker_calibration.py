"""Camera-to-cell calibration from an ArUco marker on the gripper: views -> point pairs -> checked fit.

The arm carries a printed ArUco marker (a predefined dictionary, e.g. DICT_4X4_50) at a known offset
from its TCP and shows it to the camera at N poses. Each view gives one point pair:

- camera frame: the marker's centre. Its four corners are found in the greyscale (intensity) image
  with sub-pixel refinement; `cv2.solvePnP` (IPPE_SQUARE, the marker's side length, the intrinsics)
  gives the centre's ray and distance. Where the view also has a depth map, the distance along the
  view comes from the depth over the marker's inner area instead (median), on the PnP ray: the
  image pins the ray to ~0.1 px, but PnP's distance is the weak axis (its error grows as
  z^2 / (focal * side), ~1 mm for a 5 cm marker at 0.8 m), while a structured-light scanner's depth
  on the flat marker is better than that and does not depend on the printed size being exact.
- cell frame: the TCP pose of the view composed with the marker's offset from the TCP (tool frame).

`fit_rigid_transform` (hal/calibration.py, SVD) fits T_cell_camera to the pairs; every pair's
residual is kept. `write_checked` refuses to write a fit whose RMS or max residual is over its
limits. Vary yaw and tilt between the views: with the gripper always pointing straight down at one
yaw, an error in the marker offset shifts every cell point alike and hides in the translation.

A file of point pairs (CSV or TOML, metres) takes the place of the views where the points were
measured otherwise (`calibrate_from_point_pairs`).

`hal.marker_rendering` draws the marker as a pinhole camera sees it (tests, rehearsals).

Note: `core.observation.DepthFrame` holds depth only; the intensity image must come from the camera
separately (the PhoXi sends one as its texture component).
"""

from __future__ import annotations

import csv
import math
import os
import tempfile
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import cv2
import numpy as np

from core.observation import CameraModel
from core.poses import TcpPose
from hal.calibration import CameraCalibration, Intrinsics, fit_rigid_transform, save_calibration

# The tool frame of a TcpPose (as hal/nextage/model.py's tool_target): x_tool along the closing
# direction at `yaw`, z_tool pointing down (the approach), y_tool completing the right-handed frame.
_R_DOWN = np.diag([1.0, -1.0, -1.0])


# ---- errors --------------------------------------------------------------------------------------


class MarkerViewError(ValueError):
    """One view cannot give a marker centre; the message names the view and what to do."""

    def __init__(self, view: str, problem: str):
        super().__init__(f"view {view!r}: {problem}")
        self.view = view


class MarkerNotFound(MarkerViewError):
    """The marker was not detected in a view's image."""


class ResidualOverLimit(ValueError):
    """The fit's residual is over its limits: nothing was written. `result` holds the fit and its points."""

    def __init__(self, result: CalibrationResult):
        worst = ", ".join(f"{p.name} ({p.residual_m * 1e3:.2f} mm)" for p in result.worst(3))
        super().__init__(
            f"calibration refused: {'; '.join(result.problems())}. Worst points: {worst}. "
            "Re-take those views (marker fully visible, in focus, arm settled) or drop them, and check the "
            "configured marker offset from the TCP and the marker side length; nothing was written"
        )
        self.result = result


class PointPairsFileError(ValueError):
    """A point-pairs file that cannot be read; the message names the file and the line."""

    def __init__(self, path: str | Path, problem: str, line: int | None = None):
        where = f"{path}" if line is None else f"{path}, line {line}"
        super().__init__(f"{where}: {problem}")
        self.path = Path(path)
        self.line = line


# ---- configuration and input ---------------------------------------------------------------------


@dataclass(frozen=True)
class MarkerSpec:
    """The printed marker and where it sits on the gripper.

    `side_m`: the outer edge of the black square (what OpenCV calls the marker length), measured on the print.
    `offset_tool_m`: the marker centre in the tool frame (x along the closing direction, z down the
    approach; metres). `margin_m`: white border around the black square (for `hal.marker_rendering`;
    detection needs some white around the marker).
    """

    side_m: float
    offset_tool_m: tuple[float, float, float]
    dictionary: str = "DICT_4X4_50"
    marker_id: int = 0
    margin_m: float = 0.01

    def __post_init__(self):
        if not (math.isfinite(self.side_m) and self.side_m > 0):
            raise ValueError(f"MarkerSpec.side_m must be > 0 metres, got {self.side_m!r}")
        if len(self.offset_tool_m) != 3 or not all(math.isfinite(float(x)) for x in self.offset_tool_m):
            raise ValueError(f"MarkerSpec.offset_tool_m must be 3 finite numbers (metres), got {self.offset_tool_m!r}")
        if not hasattr(cv2.aruco, self.dictionary) or not self.dictionary.startswith("DICT_"):
            raise ValueError(f"MarkerSpec.dictionary {self.dictionary!r} is not an OpenCV ArUco dictionary")
        if self.margin_m < 0:
            raise ValueError(f"MarkerSpec.margin_m must be >= 0, got {self.margin_m!r}")

    def aruco_dictionary(self):
        return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))

    def corners_marker_m(self) -> np.ndarray:
        """(4, 3) corners in the marker frame, in OpenCV's order (top-left, clockwise; z toward the viewer)."""
        h = self.side_m / 2
        return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


@dataclass(frozen=True)
class ResidualLimits:
    """Largest residuals (metres) a calibration may have and still be written."""

    rms_m: float = 0.002
    max_m: float = 0.005

    def __post_init__(self):
        if not (self.rms_m > 0 and self.max_m > 0):
            raise ValueError(f"ResidualLimits must be > 0 metres, got rms_m={self.rms_m!r}, max_m={self.max_m!r}")


@dataclass(frozen=True)
class MarkerView:
    """One arm pose and what the camera saw there.

    `image`: greyscale (H, W) uint8/uint16 or BGR (H, W, 3). `tool_pose`: the TCP in the cell frame,
    a `TcpPose` (pointing straight down) or a 4x4 T_cell_tool (any orientation, e.g. tilted).
    `depth_m`: optional depth map of the same view (metres along the view axis, NaN = no data).
    """

    name: str
    image: np.ndarray
    tool_pose: TcpPose | np.ndarray
    depth_m: np.ndarray | None = None


@dataclass(frozen=True)
class PointResidual:
    name: str  # the view, or the file line/pair it came from
    camera_m: np.ndarray  # (3,) camera frame
    cell_m: np.ndarray  # (3,) cell frame
    residual_m: float
    source: str  # "pnp", "depth" or "file"
    pnp_depth_gap_m: float | None = None  # |PnP distance - depth| along the ray, where both were there


@dataclass(frozen=True)
class CalibrationResult:
    calibration: CameraCalibration
    points: tuple[PointResidual, ...]
    limits: ResidualLimits

    @property
    def T_cell_camera(self) -> np.ndarray:
        return self.calibration.T_cell_camera

    @property
    def residuals_m(self) -> list[float]:
        return [p.residual_m for p in self.points]

    def problems(self) -> list[str]:
        c, lim, out = self.calibration, self.limits, []
        if c.rms_residual_m > lim.rms_m:
            out.append(f"RMS residual {c.rms_residual_m * 1e3:.2f} mm is over the limit {lim.rms_m * 1e3:.2f} mm")
        if c.max_residual_m > lim.max_m:
            out.append(f"max residual {c.max_residual_m * 1e3:.2f} mm is over the limit {lim.max_m * 1e3:.2f} mm")
        return out

    @property
    def within_limits(self) -> bool:
        return not self.problems()

    def worst(self, n: int = 3) -> list[PointResidual]:
        return sorted(self.points, key=lambda p: p.residual_m, reverse=True)[:n]

    def report(self) -> str:
        c, lim = self.calibration, self.limits
        verdict = "within limits" if self.within_limits else "OVER LIMITS: " + "; ".join(self.problems())
        lines = [
            f"camera calibration from {c.n_points} points: RMS residual {c.rms_residual_m * 1e3:.2f} mm, "
            f"max {c.max_residual_m * 1e3:.2f} mm (limits {lim.rms_m * 1e3:.2f} / {lim.max_m * 1e3:.2f} mm): {verdict}",
            "T_cell_camera (maps camera-frame points into the cell frame; metres):",
            *("  [" + ", ".join(f"{x: .6f}" for x in row) + "]" for row in c.T_cell_camera),
            "per-point residuals:",
        ]
        width = max(len(p.name) for p in self.points)
        for p in self.points:
            gap = "" if p.pnp_depth_gap_m is None else f"  (PnP vs depth {p.pnp_depth_gap_m * 1e3:.2f} mm)"
            flag = "  <- over max" if p.residual_m > lim.max_m else ""
            lines.append(f"  {p.name:<{width}}  {p.residual_m * 1e3:7.2f} mm  {p.source}{gap}{flag}")
        return "\n".join(lines)


# ---- geometry helpers ----------------------------------------------------------------------------


def as_intrinsics(camera: Intrinsics | CameraModel) -> Intrinsics:
    if isinstance(camera, Intrinsics):
        return camera
    return Intrinsics.of(camera)


def _K(intrinsics: Intrinsics) -> np.ndarray:
    return np.array(
        [[intrinsics.fx_px, 0.0, intrinsics.cx_px], [0.0, intrinsics.fy_px, intrinsics.cy_px], [0.0, 0.0, 1.0]]
    )


def tool_pose_matrix(pose: TcpPose | np.ndarray) -> np.ndarray:
    """4x4 T_cell_tool of a TcpPose (straight down, fingers closing along yaw) or a checked 4x4 matrix."""
    if isinstance(pose, TcpPose):
        c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        T = np.eye(4)
        T[:3, :3] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ _R_DOWN
        T[:3, 3] = pose.position
        return T
    T = np.asarray(pose, dtype=float)
    R = T[:3, :3] if T.shape == (4, 4) else None
    if (
        R is None
        or not np.isfinite(T).all()
        or not np.allclose(T[3], [0, 0, 0, 1])
        or not np.allclose(R @ R.T, np.eye(3), atol=1e-6)
        or np.linalg.det(R) < 0
    ):
        raise ValueError("a tool pose must be a TcpPose or a 4x4 rigid transform T_cell_tool (metres)")
    return T


def marker_centre_cell(tool_pose: TcpPose | np.ndarray, marker: MarkerSpec) -> np.ndarray:
    """(3,) the marker centre in the cell frame: the TCP pose composed with the marker's offset."""
    T = tool_pose_matrix(tool_pose)
    return T[:3, :3] @ np.asarray(marker.offset_tool_m, dtype=float) + T[:3, 3]


# ---- detection -----------------------------------------------------------------------------------


def _detector(marker: MarkerSpec):
    parameters = cv2.aruco.DetectorParameters()
    # sub-pixel corners: the PnP ray, hence the calibration, is only as good as the corners
    parameters.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    parameters.cornerRefinementWinSize = 5
    parameters.cornerRefinementMaxIterations = 50
    parameters.cornerRefinementMinAccuracy = 0.01
    return cv2.aruco.ArucoDetector(marker.aruco_dictionary(), parameters)


def _grey_u8(view: MarkerView) -> np.ndarray:
    image = np.asarray(view.image)
    if image.ndim == 3 and image.shape[2] in (3, 4):
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY if image.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    if image.ndim != 2 or image.size == 0:
        raise MarkerViewError(view.name, f"image must be greyscale (H, W) or BGR (H, W, 3), got {image.shape}")
    if image.dtype != np.uint8:
        # intensity images (e.g. a scanner's texture) come in other ranges: stretch to 8 bits for the detector
        finite = np.nan_to_num(image.astype(np.float64), nan=0.0)
        low, high = np.percentile(finite, [0.5, 99.5])
        image = np.clip((finite - low) / max(high - low, 1e-12) * 255.0, 0, 255).astype(np.uint8)
    return image


def detect_marker_corners_px(view: MarkerView, marker: MarkerSpec, detector=None) -> np.ndarray:
    """(4, 2) the marker's corners (pixels, OpenCV order) in a view; `MarkerNotFound` naming the view."""
    detector = detector or _detector(marker)
    corners, ids, _ = detector.detectMarkers(_grey_u8(view))
    seen = [] if ids is None else [int(i) for i in ids.ravel()]
    matches = [c for c, i in zip(corners, seen) if i == marker.marker_id]
    if not matches:
        others = f" (saw id(s) {', '.join(map(str, sorted(set(seen))))})" if seen else ""
        raise MarkerNotFound(
            view.name,
            f"no {marker.dictionary} marker id {marker.marker_id} found in the image{others}: re-take the view with "
            "the whole marker visible, lit and in focus, or drop the view",
        )
    if len(matches) > 1:
        raise MarkerViewError(
            view.name, f"marker id {marker.marker_id} seen {len(matches)} times: only one may be in view"
        )
    return matches[0].reshape(4, 2).astype(np.float64)


def _depth_over_marker_m(view: MarkerView, corners_px: np.ndarray, intrinsics: Intrinsics) -> float:
    depth = np.asarray(view.depth_m, dtype=np.float64)
    if depth.shape != (intrinsics.height_px, intrinsics.width_px):
        raise MarkerViewError(
            view.name,
            f"depth map is {depth.shape[1]}x{depth.shape[0]} px, the intrinsics "
            f"{intrinsics.width_px}x{intrinsics.height_px}: use the depth of the same camera",
        )
    # the inner half of the marker (shrunk about its centre): no edge pixels that may see the background;
    # the median over a region symmetric about the centre is the centre's depth on a tilted plane too
    centre = corners_px.mean(axis=0)
    inner = centre + 0.5 * (corners_px - centre)
    mask = np.zeros(depth.shape, dtype=np.uint8)
    cv2.fillConvexPoly(mask, np.round(inner * 16).astype(np.int32), 1, lineType=cv2.LINE_8, shift=4)
    values = depth[(mask > 0) & np.isfinite(depth) & (depth > 0)]
    if values.size < max(5, 0.3 * mask.sum()):
        raise MarkerViewError(
            view.name,
            f"depth map has valid data on only {values.size} of the marker's {int(mask.sum())} inner pixels: "
            "re-take the view (exposure, marker facing the scanner) or calibrate without depth",
        )
    return float(np.median(values))


def marker_centre_camera(
    view: MarkerView,
    intrinsics: Intrinsics | CameraModel,
    marker: MarkerSpec,
    dist_coeffs=None,
    centre_from: Literal["auto", "pnp", "depth"] = "auto",
    detector=None,
) -> tuple[np.ndarray, str, float | None]:
    """The marker centre (3,) in the camera frame of one view, how it was measured, and the PnP-vs-depth gap."""
    intrinsics = as_intrinsics(intrinsics)
    corners_px = detect_marker_corners_px(view, marker, detector)
    dist = np.zeros(5) if dist_coeffs is None else np.asarray(dist_coeffs, dtype=float)
    ok, _, tvec = cv2.solvePnP(
        marker.corners_marker_m(), corners_px, _K(intrinsics), dist, flags=cv2.SOLVEPNP_IPPE_SQUARE
    )
    centre_pnp = np.asarray(tvec, dtype=float).ravel()
    if not ok or not np.isfinite(centre_pnp).all() or centre_pnp[2] <= 0:
        raise MarkerViewError(view.name, "solvePnP found no pose for the marker's corners: re-take the view")
    use_depth = centre_from == "depth" or (centre_from == "auto" and view.depth_m is not None)
    if not use_depth:
        return centre_pnp, "pnp", None
    if view.depth_m is None:
        raise MarkerViewError(view.name, "centre_from='depth' but the view has no depth map")
    depth = _depth_over_marker_m(view, corners_px, intrinsics)
    centre = centre_pnp * (depth / centre_pnp[2])  # the PnP ray, at the measured depth
    return centre, "depth", float(np.linalg.norm(centre - centre_pnp))


# ---- the fits ------------------------------------------------------------------------------------


def _checked_fit(
    names: Sequence[str],
    p_camera: np.ndarray,
    p_cell: np.ndarray,
    sources: Sequence[str],
    gaps: Sequence[float | None],
    limits: ResidualLimits,
    intrinsics: Intrinsics | None,
) -> CalibrationResult:
    calibration = fit_rigid_transform(p_camera, p_cell, intrinsics=intrinsics)
    residuals = calibration.residuals_m(p_camera, p_cell)
    points = tuple(
        PointResidual(n, np.asarray(a, float), np.asarray(b, float), float(r), s, g)
        for n, a, b, r, s, g in zip(names, p_camera, p_cell, residuals, sources, gaps)
    )
    return CalibrationResult(calibration, points, limits)


def calibrate_from_views(
    views: Sequence[MarkerView],
    intrinsics: Intrinsics | CameraModel,
    marker: MarkerSpec,
    limits: ResidualLimits = ResidualLimits(),
    dist_coeffs=None,
    centre_from: Literal["auto", "pnp", "depth"] = "auto",
) -> CalibrationResult:
    """Fit T_cell_camera to the marker centres of `views`; the result holds every point's residual.

    Raises `MarkerNotFound` / `MarkerViewError` naming the first view that gives no centre, and
    `DegenerateCalibration` for fewer than 3 views or collinear marker positions. A fit over its
    limits is returned (see `within_limits`, `report()`); `write_checked` refuses to write it.
    `centre_from`: "auto" uses a view's depth map where it has one, else PnP.
    """
    if centre_from not in ("auto", "pnp", "depth"):
        raise ValueError(f"centre_from must be 'auto', 'pnp' or 'depth', got {centre_from!r}")
    intrinsics = as_intrinsics(intrinsics)
    names = [v.name for v in views]
    if len(set(names)) != len(names):
        raise ValueError("every view needs its own name: the report and errors refer to views by name")
    detector = _detector(marker)
    p_camera, p_cell, sources, gaps = [], [], [], []
    for view in views:
        centre, source, gap = marker_centre_camera(view, intrinsics, marker, dist_coeffs, centre_from, detector)
        try:
            cell = marker_centre_cell(view.tool_pose, marker)
        except ValueError as error:
            raise MarkerViewError(view.name, str(error)) from None
        p_camera.append(centre)
        p_cell.append(cell)
        sources.append(source)
        gaps.append(gap)
    return _checked_fit(
        names,
        np.reshape(p_camera, (-1, 3)),
        np.reshape(p_cell, (-1, 3)),
        sources,
        gaps,
        limits,
        intrinsics,
    )


def read_point_pairs(path: str | Path) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Names, (N, 3) camera and (N, 3) cell points (metres) from a CSV or TOML point-pairs file.

    CSV (any suffix but .toml): one pair a line, `camera_x, camera_y, camera_z, cell_x, cell_y, cell_z`
    (commas or whitespace); `#` comments, blank lines and one header line of names are skipped.
    TOML: `[[pair]]` tables with `camera_m = [x, y, z]`, `cell_m = [x, y, z]` and an optional `name`.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise PointPairsFileError(path, "point-pairs file does not exist") from None
    except (OSError, UnicodeDecodeError) as error:
        raise PointPairsFileError(path, f"cannot read the point-pairs file ({error})") from None
    if path.suffix.lower() == ".toml":
        return _read_toml_pairs(path, text)
    return _read_csv_pairs(path, text)


def _finite_floats(fields: Sequence[str]) -> list[float] | None:
    try:
        values = [float(f) for f in fields]
    except ValueError:
        return None
    return values if all(math.isfinite(v) for v in values) else None


def _read_csv_pairs(path: Path, text: str) -> tuple[list[str], np.ndarray, np.ndarray]:
    names, rows, header_allowed = [], [], True
    for number, line in enumerate(text.splitlines(), start=1):
        content = line.split("#", 1)[0].strip()
        if not content:
            continue
        fields = next(csv.reader([content])) if "," in content else content.split()
        fields = [f.strip() for f in fields]
        values = _finite_floats(fields)
        # a header (names, no number at all) may open the file; a half-numeric row is a bad row, not a header
        is_header = header_allowed and not any(_finite_floats([f]) is not None for f in fields)
        header_allowed = False
        if is_header:
            continue
        if values is None or len(values) != 6:
            raise PointPairsFileError(
                path,
                f"expected 6 finite numbers (camera x y z, cell x y z; metres), got {content!r}: fix or drop the line",
                number,
            )
        names.append(f"line {number}")
        rows.append(values)
    if not rows:
        raise PointPairsFileError(path, "no point pairs in the file")
    data = np.array(rows, dtype=float)
    return names, data[:, :3], data[:, 3:]


def _read_toml_pairs(path: Path, text: str) -> tuple[list[str], np.ndarray, np.ndarray]:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise PointPairsFileError(path, f"not valid TOML ({error})") from None
    pairs = data.get("pair")
    if not isinstance(pairs, list) or not pairs:
        raise PointPairsFileError(path, "needs [[pair]] tables with camera_m = [x, y, z] and cell_m = [x, y, z]")
    names, cam, cell = [], [], []
    for index, pair in enumerate(pairs, start=1):
        name = str(pair.get("name", f"pair {index}")) if isinstance(pair, dict) else f"pair {index}"
        unknown = sorted(set(pair) - {"name", "camera_m", "cell_m"}) if isinstance(pair, dict) else []
        if unknown:
            raise PointPairsFileError(path, f"[[pair]] {index} ({name}): unknown key(s) {', '.join(unknown)}")
        for key, out in (("camera_m", cam), ("cell_m", cell)):
            value = pair.get(key) if isinstance(pair, dict) else None
            values = _finite_floats([str(v) for v in value]) if isinstance(value, list) else None
            if values is None or len(value) != 3 or any(isinstance(v, (bool, str)) for v in value):
                raise PointPairsFileError(path, f"[[pair]] {index} ({name}): {key} must be 3 finite numbers (metres)")
            out.append(values)
        names.append(name)
    return names, np.array(cam, dtype=float), np.array(cell, dtype=float)


def calibrate_from_point_pairs(
    path: str | Path, limits: ResidualLimits = ResidualLimits(), intrinsics: Intrinsics | CameraModel | None = None
) -> CalibrationResult:
    """Fit T_cell_camera to the point pairs of a file (see `read_point_pairs`); residual per file line/pair."""
    names, p_camera, p_cell = read_point_pairs(path)
    n = len(names)
    return _checked_fit(
        names,
        p_camera,
        p_cell,
        ["file"] * n,
        [None] * n,
        limits,
        None if intrinsics is None else as_intrinsics(intrinsics),
    )


def write_checked(result: CalibrationResult, path: str | Path) -> Path:
    """Write the calibration file (hal.calibration's format) if the fit is within its limits.

    Raises `ResidualOverLimit` (nothing written, an existing file left as it was) otherwise. The file
    is written whole or not at all, with the per-point residuals appended as comments.
    """
    if not result.within_limits:
        raise ResidualOverLimit(result)
    path = Path(path)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(handle)
    try:
        save_calibration(result.calibration, temporary)
        with open(temporary, "a") as file:
            file.write("\n# per-point residuals (mm) of the fit:\n")
            for p in result.points:
                file.write(f"#   {p.name}: {p.residual_m * 1e3:.3f} ({p.source})\n")
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return path


# ---- views on disk -------------------------------------------------------------------------------

VIEWS_FILE = "views.toml"


def write_views(
    folder: str | Path, views: Sequence[MarkerView], intrinsics: Intrinsics | CameraModel, marker: MarkerSpec
) -> Path:
    """Save `views` as a views folder: one PNG per view (and a .npy depth map where it has one) and `views.toml`
    with the intrinsics, the marker and each view's tool pose; `read_views` reads it back."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    k = as_intrinsics(intrinsics)
    lines = [
        f"marker_side_m = {marker.side_m!r}",
        f"marker_offset_tool_m = {list(map(float, marker.offset_tool_m))!r}",
        f'marker_dictionary = "{marker.dictionary}"',
        f"marker_id = {marker.marker_id}",
        "",
        "[intrinsics]",
        *(f"{name} = {getattr(k, name)!r}" for name in ("width_px", "height_px", "fx_px", "fy_px", "cx_px", "cy_px")),
    ]
    for i, view in enumerate(views):
        stem = f"view_{i + 1:02d}"
        cv2.imwrite(str(folder / f"{stem}.png"), _grey_u8(view))
        lines += ["", "[[view]]", f'name = "{view.name}"', f'image = "{stem}.png"']
        if view.depth_m is not None:
            np.save(folder / f"{stem}.npy", np.asarray(view.depth_m, dtype=np.float32))
            lines.append(f'depth = "{stem}.npy"')
        rows = ", ".join("[" + ", ".join(f"{x:.9f}" for x in row) + "]" for row in tool_pose_matrix(view.tool_pose))
        lines.append(f"T_cell_tool = [{rows}]")
    path = folder / VIEWS_FILE
    path.write_text("\n".join(lines) + "\n")
    return path


def read_views(path: str | Path) -> tuple[list[MarkerView], Intrinsics, MarkerSpec]:
    """The views, intrinsics and marker of a views file (`write_views`; a cell records one per arm pose).

    Raises `MarkerViewError` naming the view whose image, depth map or pose cannot be used."""
    path = Path(path)
    try:
        table = tomllib.loads(path.read_text())
        k = table["intrinsics"]
        intrinsics = Intrinsics(
            int(k["width_px"]), int(k["height_px"]), *(float(k[n]) for n in ("fx_px", "fy_px", "cx_px", "cy_px"))
        )
        marker = MarkerSpec(
            side_m=float(table["marker_side_m"]),
            offset_tool_m=tuple(float(x) for x in table["marker_offset_tool_m"]),
            dictionary=table.get("marker_dictionary", "DICT_4X4_50"),
            marker_id=int(table.get("marker_id", 0)),
        )
        entries = table["view"]
    except (OSError, tomllib.TOMLDecodeError, KeyError, TypeError, ValueError) as bad:
        raise MarkerViewError(str(path), f"not a usable views file ({type(bad).__name__}: {bad})") from None
    views = []
    for i, entry in enumerate(entries):
        name = str(entry.get("name", f"view {i + 1}"))
        image = cv2.imread(str(path.parent / str(entry.get("image", ""))), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise MarkerViewError(name, f"image {entry.get('image')!r} is missing or not an image")
        depth = np.load(path.parent / entry["depth"]) if "depth" in entry else None
        try:
            pose = tool_pose_matrix(np.array(entry["T_cell_tool"], dtype=float))
        except (KeyError, ValueError) as bad:
            raise MarkerViewError(name, f"T_cell_tool: {bad}") from None
        views.append(MarkerView(name, image, pose, depth))
    return views, intrinsics, marker
