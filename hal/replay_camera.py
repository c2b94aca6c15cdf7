"""A depth camera that replays recorded frames from a folder, in name order.

Frames are 8- or 16-bit PNGs (one channel, or three identical ones) or .npy arrays. Names sort
naturally (`depth2` before `depth10`). How values become metres, and the camera that saw them,
come from a sidecar `camera.toml` in the folder:

    loop = true                 # after the last frame start over; false: ReplayExhausted instead
    pattern = "*.png"           # optional glob; default: every .png and .npy in the folder
    capture_time_s = 0.0        # time one capture takes on the backend's clock

    [depth]                     # required
    kind = "height"             # required. "height": value = height above the bin floor (brighter = higher)
                                # "depth": value = distance along the view axis
    scale_m = 0.0002            # metres per value (grey level); default 1.0 (.npy in metres)
    floor_level = 2             # height: values at or below this are the floor, height 0
    no_data_level = 0           # this value is no data (NaN); leave out when every value counts
    offset_m = 0.0              # depth: depth_m = value * scale_m + offset_m

    [camera]                    # one of three ways:
    mm_per_px = 0.6             # (a) a top-down view with this scale on the floor, seen from
    height_m = 1.0              #     height_m above it (the paper's cropped 8-bit scans)
    xy_m = [0.0, 0.0]
    # focal_px = 1666.7         # (b) a pinhole camera looking straight down (or fx_px, fy_px,
    # position_m = [0, 0, 1.0]  #     cx_px, cy_px; the centre by default), turned by yaw_rad
    # yaw_rad = 0.0
    # calibration = "calibration.toml"  # (c) a hal.calibration file, relative to this folder, with
                                        #     its [intrinsics] or all of width_px, height_px, fx_px,
                                        #     fy_px, cx_px, cy_px given here

For kind "height" the depth of each pixel is where its ray meets that height, so (b) and (c)
need not look straight down. 8-bit height PNGs under (a) go through `core.depth_images`,
the same conversion the policy's own tests use on those images.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from core.depth_images import height_image_to_frame
from core.observation import BadObservation, CameraModel, DepthFrame
from hal.calibration import CalibrationFileError, Intrinsics, camera_model, load_calibration
from hal.errors import DeviceFault, DeviceTimeout
from hal.interfaces import Clock, DepthCamera, WallClock

SIDECAR = "camera.toml"
_TOP_KEYS = {"loop", "pattern", "capture_time_s", "depth", "camera"}
_DEPTH_KEYS = {"kind", "scale_m", "floor_level", "no_data_level", "offset_m"}
_INTRINSIC_KEYS = ("width_px", "height_px", "fx_px", "fy_px", "cx_px", "cy_px")
_CAMERA_WAYS = {
    "mm_per_px": {"mm_per_px", "height_m", "xy_m", "width_px", "height_px"},
    "pinhole": {"focal_px", "position_m", "yaw_rad", *_INTRINSIC_KEYS},
    "calibration": {"calibration", *_INTRINSIC_KEYS},
}
_CAMERA_KEYS = set().union(*_CAMERA_WAYS.values())


class ReplayExhausted(DeviceFault):
    """Every recorded frame was replayed and the sidecar says not to loop."""


@dataclass(frozen=True)
class ReplaySettings:
    loop: bool = True
    pattern: str | None = None
    capture_time_s: float = 0.0
    kind: str | None = None
    scale_m: float = 1.0
    floor_level: float = 0.0
    no_data_level: float | None = None
    offset_m: float = 0.0
    camera: dict = dataclasses.field(default_factory=dict)


def natural_key(path: Path) -> list:
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", path.name)]


def _number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def read_settings(path: Path) -> ReplaySettings:
    """Parse and check a sidecar; a `DeviceFault` naming the file and the key when it is wrong."""

    def bad(problem: str) -> DeviceFault:
        return DeviceFault("camera", f"{path}: {problem}")

    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise bad(
            f"no {path.name} beside the recorded frames: it gives their scale and camera (format: hal/replay_camera.py)"
        ) from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise bad(f"cannot read the sidecar ({error})") from None
    depth, camera = data.get("depth", {}), data.get("camera", {})
    for table, allowed, where in (
        (data, _TOP_KEYS, ""),
        (depth, _DEPTH_KEYS, "[depth] "),
        (camera, _CAMERA_KEYS, "[camera] "),
    ):
        if not isinstance(table, dict):
            raise bad(f"{where or 'top level'} must be a table")
        unknown = sorted(set(table) - allowed)
        if unknown:
            raise bad(f"unknown key(s) {where}{', '.join(unknown)}")
    settings = ReplaySettings(
        loop=data.get("loop", True),
        pattern=data.get("pattern"),
        capture_time_s=data.get("capture_time_s", 0.0),
        kind=depth.get("kind"),
        scale_m=depth.get("scale_m", 1.0),
        floor_level=depth.get("floor_level", 0),
        no_data_level=depth.get("no_data_level"),
        offset_m=depth.get("offset_m", 0.0),
        camera=dict(camera),
    )
    if not isinstance(settings.loop, bool):
        raise bad("loop must be true or false")
    if settings.pattern is not None and not isinstance(settings.pattern, str):
        raise bad("pattern must be a glob string")
    if "kind" not in depth:
        raise bad('[depth] kind is required: "height" or "depth"')
    if settings.kind not in ("height", "depth"):
        raise bad(f'[depth] kind must be "height" or "depth", got {settings.kind!r}')
    if not _number(settings.scale_m) or settings.scale_m <= 0:
        raise bad(f"[depth] scale_m must be a number > 0, got {settings.scale_m!r}")
    if not _number(settings.capture_time_s) or settings.capture_time_s < 0:
        raise bad("capture_time_s must be a number >= 0")
    for key in ("floor_level", "offset_m"):
        if not _number(getattr(settings, key)):
            raise bad(f"[depth] {key} must be a number")
    if settings.no_data_level is not None and not _number(settings.no_data_level):
        raise bad("[depth] no_data_level must be a number")
    ways = {
        "mm_per_px": "mm_per_px" in camera,
        "calibration": "calibration" in camera,
        "pinhole": ("focal_px" in camera or "fx_px" in camera) and "calibration" not in camera,
    }
    way = [name for name, given in ways.items() if given]
    if len(way) != 1:
        raise bad(
            "[camera] needs exactly one of mm_per_px (+ height_m), focal_px / fx_px (+ position_m), or calibration"
        )
    unused = sorted(set(camera) - _CAMERA_WAYS[way[0]])
    if unused:
        raise bad(f"[camera] {', '.join(unused)} not used with {way[0]}")
    for key, value in camera.items():
        if key == "calibration":
            if not isinstance(value, str):
                raise bad("[camera] calibration must be a file name")
        elif key in ("xy_m", "position_m"):
            size = 2 if key == "xy_m" else 3
            if not (isinstance(value, list) and len(value) == size and all(_number(v) for v in value)):
                raise bad(f"[camera] {key} must be a list of {size} numbers")
        elif not _number(value):
            raise bad(f"[camera] {key} must be a number")
    if "mm_per_px" in camera and not (camera["mm_per_px"] > 0 and camera.get("height_m", 0) > 0):
        raise bad("[camera] mm_per_px and height_m must both be given and > 0")
    if way == ["pinhole"] and "position_m" not in camera:
        raise bad("[camera] a pinhole camera needs position_m")
    overrides = set(camera) & set(_INTRINSIC_KEYS)
    if way == ["calibration"] and overrides and overrides != set(_INTRINSIC_KEYS):
        raise bad(f"[camera] intrinsics beside a calibration need all of {', '.join(_INTRINSIC_KEYS)}")
    return settings


class ReplayCamera(DepthCamera):
    """Replays `folder` (see the module docstring); frames are stamped by `clock`."""

    def __init__(self, folder: str | Path, clock: Clock | None = None, sidecar: str = SIDECAR):
        self.folder = Path(folder)
        self.clock = clock or WallClock()
        self.sidecar = sidecar
        self.settings: ReplaySettings | None = None
        self.files: list[Path] = []
        self._next = 0
        self._sequence = 0
        self._calibrated: CameraModel | None = None

    def connect(self) -> None:
        if not self.folder.is_dir():
            raise DeviceFault(self.name, f"replay folder {self.folder} does not exist")
        self.settings = read_settings(self.folder / self.sidecar)
        if self.settings.pattern:
            files = [p for p in self.folder.glob(self.settings.pattern) if p.is_file() and p.name != self.sidecar]
        else:
            files = [p for p in self.folder.iterdir() if p.suffix.lower() in (".png", ".npy") and p.is_file()]
        self.files = sorted(files, key=natural_key)
        if not self.files:
            raise DeviceFault(
                self.name, f"replay folder {self.folder} holds no frames ({self.settings.pattern or '*.png, *.npy'})"
            )
        self._calibrated = None
        if "calibration" in self.settings.camera:
            self._calibrated = self._calibrated_model()
        self._next, self._sequence = 0, 0

    def disconnect(self) -> None:
        self.settings = None

    def capture(self, timeout_s: float) -> DepthFrame:
        if self.settings is None:
            raise DeviceFault(self.name, "replay camera is not connected: call connect() first")
        if self.settings.capture_time_s > timeout_s:
            self.clock.sleep(timeout_s)
            raise DeviceTimeout(
                self.name,
                f"a replayed capture takes {self.settings.capture_time_s:g} s, more than the {timeout_s:g} s timeout",
            )
        self.clock.sleep(self.settings.capture_time_s)
        if self._next >= len(self.files):
            if not self.settings.loop:
                raise ReplayExhausted(
                    self.name,
                    f"replay of {self.folder} ended after {len(self.files)} frames (loop = false in the sidecar)",
                )
            self._next = 0
        path = self.files[self._next]
        self._next += 1
        self._sequence += 1
        return self.load_frame(path, self.clock.now(), self._sequence)

    # ---- one file -------------------------------------------------------------------------

    def load_frame(self, path: Path, stamp_s: float, sequence: int) -> DepthFrame:
        values = self._read_values(path)
        s, cam = self.settings, self.settings.camera
        if s.kind == "height" and "mm_per_px" in cam and values.dtype == np.uint8 and s.no_data_level in (None, 0):
            try:  # the paper's 8-bit scans: the policy's own conversion
                return height_image_to_frame(
                    values,
                    mm_per_px=cam["mm_per_px"],
                    mm_per_level=s.scale_m * 1e3,
                    camera_height_m=cam["height_m"],
                    floor_level=s.floor_level,
                    zero_is_no_data=s.no_data_level == 0,
                    camera_xy_m=tuple(cam.get("xy_m", (0.0, 0.0))),
                    stamp_s=stamp_s,
                    sequence=sequence,
                )
            except (ValueError, BadObservation) as error:
                raise DeviceFault(self.name, f"{path}: {error}") from None
        camera = self._camera_for(values.shape, path)
        valid = np.isfinite(values)
        if s.no_data_level is not None:
            valid &= values != s.no_data_level
        scaled = values.astype(np.float64) * s.scale_m
        if s.kind == "depth":
            depth_m = scaled + s.offset_m
        else:
            height_m = np.maximum(values.astype(np.float64) - s.floor_level, 0.0) * s.scale_m
            rays_cell = camera.pixel_rays_camera() @ camera.T_cell_camera[:3, :3].T
            down = rays_cell[..., 2]
            if (down >= 0).any():
                raise DeviceFault(self.name, f'{path}: kind "height" needs a camera whose every ray points down')
            depth_m = (height_m - camera.T_cell_camera[2, 3]) / down  # where each ray meets that height
        depth_m = np.where(valid & (depth_m > 0), depth_m, np.nan).astype(np.float32)
        return DepthFrame(depth_m=depth_m, camera=camera, stamp_s=stamp_s, sequence=sequence)

    def _read_values(self, path: Path) -> np.ndarray:
        def corrupt(why: str) -> DeviceFault:
            return DeviceFault(self.name, f"recorded frame {path} {why}")

        if path.suffix.lower() == ".npy":
            try:
                values = np.load(path, allow_pickle=False)
            except (OSError, ValueError, EOFError) as error:
                raise corrupt(f"cannot be read: corrupt or not a .npy file ({error})") from None
            if values.ndim != 2 or values.size == 0 or values.dtype.kind not in "fiu":
                raise corrupt(f"must be a non-empty 2-D numeric array, got {values.dtype} {values.shape}")
            return values
        values = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if values is None:
            raise corrupt("cannot be decoded: corrupt or not an image file")
        if values.dtype not in (np.uint8, np.uint16):
            raise corrupt(f"is {values.dtype}, expected 8- or 16-bit grey levels")
        if values.ndim == 3:
            if values.shape[2] not in (3, 4) or not all(np.array_equal(values[..., 0], values[..., c]) for c in (1, 2)):
                raise corrupt("has differing colour channels: a picture, not a depth or height map")
            values = values[..., 0]
        return values

    def _calibrated_model(self) -> CameraModel:
        cam = self.settings.camera
        path = self.folder / cam["calibration"]
        calibration = load_calibration(path)
        intrinsics = calibration.intrinsics
        if "fx_px" in cam:  # the sidecar's intrinsics win over the file's
            try:
                intrinsics = Intrinsics(**{key: cam[key] for key in _INTRINSIC_KEYS})
            except ValueError as error:
                raise DeviceFault(self.name, f"{self.folder / self.sidecar}: [camera] {error}") from None
        if intrinsics is None:
            raise CalibrationFileError(path, "has no [intrinsics] and the sidecar gives none (fx_px, ...)")
        return camera_model(calibration, intrinsics)

    def _camera_for(self, shape: tuple[int, int], path: Path) -> CameraModel:
        cam = self.settings.camera
        h, w = shape
        if self._calibrated is not None:
            camera = self._calibrated
        elif "mm_per_px" in cam:
            x, y = cam.get("xy_m", (0.0, 0.0))
            camera = CameraModel.looking_down(
                w, h, cam["height_m"] / (cam["mm_per_px"] * 1e-3), (x, y, cam["height_m"])
            )
        else:
            fx = cam.get("fx_px", cam.get("focal_px"))
            camera = dataclasses.replace(
                CameraModel.looking_down(w, h, fx, tuple(cam["position_m"]), cam.get("yaw_rad", 0.0)),
                fx_px=float(fx),
                fy_px=float(cam.get("fy_px", fx)),
                cx_px=float(cam.get("cx_px", (w - 1) / 2.0)),
                cy_px=float(cam.get("cy_px", (h - 1) / 2.0)),
            )
        expected = (int(cam.get("height_px", camera.height_px)), int(cam.get("width_px", camera.width_px)))
        if (camera.height_px, camera.width_px) != (h, w) or expected != (h, w):
            raise DeviceFault(
                self.name,
                f"recorded frame {path} is {w}x{h} px but the camera is "
                f"{camera.width_px}x{camera.height_px}: check {self.sidecar}",
            )
        return camera
