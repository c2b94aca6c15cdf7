"""Photoneo PhoXi 3D scanner through GenICam (`harvesters`): a `DepthCamera` with a software trigger per capture.

Needs the optional `harvesters` package (imported only on `connect()`) and a GenTL producer (.cti). Two
routes, chosen by config (`route`):

- "gentl": Photoneo's own GenTL producer, `photoneo.cti` from PhoXi Control (e.g.
  `/opt/Photoneo/PhoXiControl-*/API/lib/photoneo.cti`); PhoXi Control must be running and see the
  scanner. The device is picked by its ID as PhoXi Control shows it (`device_id`, "PhotoneoTL_DEV_<ID>"
  or just "<ID>"), not by serial number. Trigger: `PhotoneoTriggerMode = "Software"`, `TriggerFrame`.
  Outputs: `SendDepthMap` and `SendTexture`; the components come at fixed positions (0 texture, 2 point
  cloud, 4 depth map).
- "gigev": GigE Vision firmware (1.13+) with any GigE Vision producer; the device is picked by serial
  number. Trigger: `TriggerSelector = FrameStart`, `TriggerMode = On`, `TriggerSource = Software`,
  `TriggerSoftware`. Components "Range" and "Intensity" only; `Scan3dOutputMode = "ProjectedC"` (depth
  along the view, Coord3D_C32f) where the firmware takes it, else the XYZ grid (Coord3D_ABC32f) is read.

Depth comes in millimetres along the view axis, 0 where there is no data; frames are metres, NaN there.
From XYZ output the depth is Z, which is the depth along the view only in the camera's own frame: the
driver sets `CoordinateSpace = "CameraSpace"` where the device has it, and checks that the points project
onto their own pixels through the calibration's intrinsics (`xyz_check_px`).

A scan that arrives after its capture timed out must not be taken for the next capture's: before each
trigger the driver waits (within that capture's timeout) for a scan still owed and drops it, then empties
the buffer queue.

The camera model, i.e. the pixel -> cell mapping, comes from `hal.calibration` (its file carries the
scanner's intrinsics: read them once from PhoXi Control, at the resolution the scanner is set to), not
from the scanner. `capture_with_texture()` also returns the grey (texture / intensity) image that the
marker calibration (`hal.marker_calibration`) detects its marker in.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.observation import BadObservation, DepthFrame
from hal.calibration import camera_model, load_calibration
from hal.errors import DeviceFault, DeviceTimeout, HalError
from hal.interfaces import Clock, DepthCamera, WallClock

ROUTES = ("gentl", "gigev")
GENTL_DEVICE_PREFIX = "PhotoneoTL_DEV_"
# the gentl producer's fixed component positions (disabled outputs come as empty components)
_GENTL_TEXTURE, _GENTL_POINT_CLOUD, _GENTL_DEPTH_MAP = 0, 2, 4
_GENTL_UNUSED_OUTPUTS = ("SendNormalMap", "SendConfidenceMap", "SendEventMap", "SendColorCameraImage")


@dataclass(frozen=True)
class TexturedFrame:
    """A depth frame and the grey image of the same scan, pixel for pixel (`DepthFrame` holds depth only).

    `texture`: (H, W) as the scanner sends it (uint16 Mono16 / float32 texture), None when it sends none.
    """

    frame: DepthFrame
    texture: np.ndarray | None


def _harvester_class():
    """harvesters.core.Harvester, imported only when a real PhoXi connects."""
    try:
        from harvesters.core import Harvester  # optional: only a cell with a PhoXi needs it
    except ImportError:
        raise DeviceFault(
            "camera",
            "PhoXi camera needs the optional 'harvesters' package (pip install harvesters) and a GenTL "
            "producer (Photoneo's photoneo.cti, or a GigE Vision one for route 'gigev')",
        ) from None
    return Harvester


def _is_timeout(error: Exception) -> bool:
    try:
        from genicam.gentl import TimeoutException  # what harvesters' fetch raises
    except ImportError:
        TimeoutException = ()  # nothing to match but by name
    # by name as well: a test double defines its own TimeoutException
    return isinstance(error, TimeoutException) or type(error).__name__ == "TimeoutException"


def _info_value(info, key: str):
    properties = getattr(info, "property_dict", None)
    if isinstance(properties, dict) and key in properties:
        return properties[key]
    return getattr(info, key, None)


class PhoxiCamera(DepthCamera):
    """A PhoXi on `route` ("gentl" or "gigev"), picked by `device_id` (gentl) or `serial_number` (gigev).

    `harvester_factory`: a callable returning a `Harvester`-like object; by default
    `harvesters.core.Harvester`, imported lazily on `connect()` (a clear `DeviceFault` if it is not
    installed). Pass `hal.phoxi_double.harvester_factory(scanner)` to run on the simulated scanner; with a
    factory the .cti file need not exist (the factory's harvester decides).
    `texture`: ask for the texture / intensity image too (`capture_with_texture`).
    `xyz_check_px`: how far (median, px) XYZ output may project off its pixels before the driver refuses
    it as not camera-frame; None skips the check.
    `drain_wait_s`: how long each look for a stale buffer waits before a trigger.
    """

    def __init__(
        self,
        cti_file: str | Path,
        calibration_file: str | Path,
        *,
        route: str,
        device_id: str | None = None,
        serial_number: str | None = None,
        clock: Clock | None = None,
        harvester_factory: Callable[[], object] | None = None,
        texture: bool = True,
        xyz_check_px: float | None = 3.0,
        drain_wait_s: float = 0.002,
    ):
        if route not in ROUTES:
            raise DeviceFault(self.name, f"PhoXi route must be one of {', '.join(ROUTES)}, got {route!r}")
        if route == "gentl":
            if not device_id or serial_number:
                raise DeviceFault(
                    self.name,
                    "PhoXi route 'gentl' picks the scanner by device_id (the ID PhoXi Control shows, "
                    "'PhotoneoTL_DEV_<ID>' or '<ID>'), not by serial_number",
                )
            if not device_id.startswith(GENTL_DEVICE_PREFIX):
                device_id = GENTL_DEVICE_PREFIX + device_id
        elif not serial_number or device_id:
            raise DeviceFault(
                self.name, "PhoXi route 'gigev' picks the scanner by serial_number (on its label), not by device_id"
            )
        self.cti_file = Path(cti_file)
        self.calibration_file = Path(calibration_file)
        self.route = route
        self.device_id = device_id
        self.serial_number = serial_number
        self.clock = clock or WallClock()
        self.harvester_factory = harvester_factory
        self.texture = texture
        self.xyz_check_px = xyz_check_px
        self.drain_wait_s = drain_wait_s
        self.stale_scans_dropped = 0  # scans that came after their capture gave up (diagnostics)
        self.output_mode: str | None = None  # gigev: the Scan3dOutputMode the scanner runs in
        self._harvester = None
        self._acquirer = None
        self._camera = None
        self._owed = False  # a triggered scan timed out and may still arrive
        self._sequence = 0

    # ---- connection ---------------------------------------------------------------------------

    def connect(self) -> None:
        if self._acquirer is not None:
            return
        factory = self.harvester_factory or _harvester_class()  # a missing package fails first
        calibration = load_calibration(self.calibration_file)
        if calibration.intrinsics is None:
            raise DeviceFault(
                self.name,
                f"{self.calibration_file} has no [intrinsics]: add the scanner's (PhoXi Control shows them) "
                "for the resolution it is set to",
            )
        self._camera = camera_model(calibration)
        if self.harvester_factory is None and not self.cti_file.is_file():
            raise DeviceFault(self.name, f"GenTL producer {self.cti_file} does not exist (it comes with PhoXi Control)")
        harvester = factory()
        try:
            harvester.add_file(str(self.cti_file))
            harvester.update()
            key = self._search_key(harvester.device_info_list)
            acquirer = harvester.create(key)
            try:
                nodes = acquirer.remote_device.node_map
                if self.route == "gentl":
                    self._configure_gentl(nodes)
                else:
                    self._configure_gigev(nodes)
                acquirer.start()
            except BaseException:
                try:
                    acquirer.destroy()
                except Exception:
                    pass  # the configuration error is the one to report
                raise
        except HalError:
            harvester.reset()
            raise
        except Exception as error:
            harvester.reset()
            raise DeviceFault(
                self.name, f"cannot open the PhoXi {self._wanted()} ({type(error).__name__}: {error})"
            ) from None
        self._harvester, self._acquirer = harvester, acquirer
        self._owed = False

    def disconnect(self) -> None:
        if self._acquirer is None:
            return
        try:
            self._acquirer.stop()
            self._acquirer.destroy()
        except Exception as error:
            raise DeviceFault(self.name, f"PhoXi did not close cleanly ({type(error).__name__}: {error})") from None
        finally:
            self._harvester.reset()
            self._harvester, self._acquirer = None, None

    def _wanted(self) -> str:
        return f"device_id {self.device_id}" if self.route == "gentl" else f"serial_number {self.serial_number}"

    def _search_key(self, device_info_list) -> dict:
        key, value = ("id_", self.device_id) if self.route == "gentl" else ("serial_number", self.serial_number)
        infos = list(device_info_list)
        if any(str(_info_value(info, key)) == value for info in infos):
            return {key: value}
        found = "; ".join(
            f"id_ {_info_value(i, 'id_')!s}, serial_number {_info_value(i, 'serial_number')!s}, "
            f"model {_info_value(i, 'model')!s}"
            for i in infos
        )
        hint = (
            "is PhoXi Control running and does it list the scanner? device_id is the ID it shows"
            if self.route == "gentl"
            else "is the scanner on the network, on GigE Vision firmware (1.13+), and the producer a GigE Vision one?"
        )
        raise DeviceFault(
            self.name,
            f"no PhoXi with {key} {value} among the {len(infos)} device(s) {self.cti_file.name} found"
            f"{': ' + found if found else ''}. Check the configured {self._wanted().split()[0]}; {hint}",
        )

    def _set(self, nodes, feature: str, value, required: bool = True) -> bool:
        """Set a feature; False where the device has no such feature and it is not required."""
        try:
            node = getattr(nodes, feature)
        except AttributeError:
            if required:
                raise DeviceFault(
                    self.name,
                    f"the scanner has no feature {feature}: is route {self.route!r} the right one for its "
                    "firmware (gentl: PhoXi Control's producer; gigev: firmware 1.13+)?",
                ) from None
            return False
        try:
            node.value = value
        except Exception as error:
            if not required:
                return False
            raise DeviceFault(
                self.name, f"the scanner refused {feature} = {value!r} ({type(error).__name__}: {error})"
            ) from None
        return True

    def _configure_gentl(self, nodes) -> None:
        self._set(nodes, "PhotoneoTriggerMode", "Software")  # one scan per trigger, not free-running
        has_depth_map = self._set(nodes, "SendDepthMap", True, required=False)
        # without a depth map the point cloud's Z is the depth (in camera space, set below)
        self._set(nodes, "SendPointCloud", not has_depth_map, required=not has_depth_map)
        self._set(nodes, "SendTexture", self.texture, required=False)
        for feature in _GENTL_UNUSED_OUTPUTS:  # less to send per scan; absent on some models
            self._set(nodes, feature, False, required=False)
        self._set(nodes, "CoordinateSpace", "CameraSpace", required=False)

    def _configure_gigev(self, nodes) -> None:
        self._set(nodes, "TriggerSelector", "FrameStart")
        self._set(nodes, "TriggerMode", "On")
        self._set(nodes, "TriggerSource", "Software")
        try:
            available = tuple(nodes.ComponentSelector.symbolics)
        except AttributeError:
            raise DeviceFault(
                self.name, "the scanner has no ComponentSelector: is it on GigE Vision firmware?"
            ) from None
        if "Range" not in available:
            raise DeviceFault(self.name, f"the scanner offers no Range component (only {', '.join(available)})")
        wanted = {"Range", "Intensity"} if self.texture else {"Range"}
        for component in available:  # only what is read: the rest would cost transfer time per scan
            self._set(nodes, "ComponentSelector", component)
            self._set(nodes, "ComponentEnable", component in wanted)
        self._set(nodes, "ComponentSelector", "Range")
        self._set(nodes, "Scan3dOutputMode", "ProjectedC", required=False)  # else the XYZ grid is read
        self._set(nodes, "CoordinateSpace", "CameraSpace", required=False)
        try:
            self.output_mode = str(nodes.Scan3dOutputMode.value)
        except AttributeError:
            self.output_mode = None

    # ---- capture -------------------------------------------------------------------------------

    def capture(self, timeout_s: float) -> DepthFrame:
        return self._capture(timeout_s, want_texture=False).frame

    def capture_with_texture(self, timeout_s: float) -> TexturedFrame:
        """One scan: its depth frame and its grey image (None if the scanner sends none)."""
        return self._capture(timeout_s, want_texture=True)

    def _capture(self, timeout_s: float, want_texture: bool) -> TexturedFrame:
        if self._acquirer is None:
            raise DeviceFault(self.name, "PhoXi is not connected: call connect() first")
        deadline = self.clock.now() + timeout_s
        if self._owed:
            # the scan that timed out may still come: take it off before triggering, or it would pass
            # for this capture's
            stale = self._try_fetch(max(deadline - self.clock.now(), self.drain_wait_s))
            self._owed = False
            if stale is None:
                raise DeviceTimeout(
                    self.name,
                    f"no PhoXi scan within {timeout_s:g} s: the scan that timed out before has not come either "
                    "(the scanner is busy or lost it); the next capture triggers anew",
                )
            stale.queue()
            self.stale_scans_dropped += 1
        self._drain()
        nodes = self._acquirer.remote_device.node_map
        try:
            (nodes.TriggerFrame if self.route == "gentl" else nodes.TriggerSoftware).execute()
        except Exception as error:
            raise DeviceFault(self.name, f"PhoXi trigger failed ({type(error).__name__}: {error})") from None
        self._owed = True
        remaining = deadline - self.clock.now()
        if remaining <= 0:  # harvesters' fetch(timeout=0) would wait for ever
            raise DeviceTimeout(self.name, f"no PhoXi scan within {timeout_s:g} s (spent waiting for a late scan)")
        try:
            buffer = self._acquirer.fetch(timeout=remaining)
        except Exception as error:
            if _is_timeout(error):
                raise DeviceTimeout(
                    self.name, f"no PhoXi scan within {timeout_s:g} s: raise the capture timeout or check the scanner"
                ) from None
            raise DeviceFault(self.name, f"PhoXi fetch failed ({type(error).__name__}: {error})") from None
        if buffer is None:
            raise DeviceTimeout(self.name, f"no PhoXi scan within {timeout_s:g} s")
        self._owed = False
        with buffer:  # hands the buffer back to the queue, also on an error
            depth_mm, texture = self._read_scan(buffer.payload.components, want_texture)
        valid = np.isfinite(depth_mm) & (depth_mm > 0)
        if not valid.any():
            raise BadObservation(
                "PhoXi scan has no valid pixel (every depth 0 or NaN): check that the bin is within the "
                "scanner's range, the projector and the exposure"
            )
        depth_m = np.where(valid, depth_mm * 1e-3, np.nan).astype(np.float32)
        self._sequence += 1
        frame = DepthFrame(depth_m=depth_m, camera=self._camera, stamp_s=self.clock.now(), sequence=self._sequence)
        return TexturedFrame(frame, texture)

    def _try_fetch(self, timeout_s: float):
        try:
            return self._acquirer.try_fetch(timeout=max(timeout_s, 1e-4))  # 0 would wait for ever
        except Exception as error:
            raise DeviceFault(self.name, f"PhoXi fetch failed ({type(error).__name__}: {error})") from None

    def _drain(self) -> None:
        """Drop filled buffers still queued (scans nobody asked for), at most a queue's worth and a few."""
        for _ in range(int(getattr(self._acquirer, "num_buffers", 3)) + 4):
            buffer = self._try_fetch(self.drain_wait_s)
            if buffer is None:
                return
            buffer.queue()
            self.stale_scans_dropped += 1

    # ---- one scan's components ------------------------------------------------------------------

    def _read_scan(self, components, want_texture: bool) -> tuple[np.ndarray, np.ndarray | None]:
        components = list(components)
        if self.route == "gentl":
            if len(components) <= _GENTL_DEPTH_MAP:
                raise DeviceFault(
                    self.name, f"PhoXi scan has {len(components)} components, the producer sends 8: wrong route?"
                )
            depth_part, cloud_part = components[_GENTL_DEPTH_MAP], components[_GENTL_POINT_CLOUD]
            texture_part = components[_GENTL_TEXTURE]
            if not self._is_empty(depth_part):
                depth = self._plane(depth_part, "depth map")
            elif not self._is_empty(cloud_part):
                depth = self._z_of(cloud_part)
            else:
                raise DeviceFault(self.name, "PhoXi scan holds neither a depth map nor a point cloud")
        else:
            formats = [str(c.data_format) for c in components]
            depth = texture_part = None
            for part, data_format in zip(components, formats):
                if data_format == "Coord3D_C32f" and depth is None:
                    depth = self._plane(part, "range (ProjectedC)")
                elif data_format == "Coord3D_ABC32f" and depth is None:
                    depth = self._z_of(part)
                elif data_format.startswith("Mono") and texture_part is None:
                    texture_part = part
            if depth is None:
                raise DeviceFault(
                    self.name,
                    f"PhoXi scan holds no range component (formats {', '.join(formats) or 'none'}): enable "
                    "ComponentSelector 'Range' with Scan3dOutputMode ProjectedC or CalibratedABC_Grid",
                )
        texture = None
        if want_texture and texture_part is not None and not self._is_empty(texture_part):
            texture = self._plane(texture_part, "texture", dtype=None)
        return depth, texture

    @staticmethod
    def _is_empty(part) -> bool:
        return int(part.width) == 0 or int(part.height) == 0 or np.asarray(part.data).size == 0

    def _check_size(self, part, what: str, channels: int) -> None:
        w, h = int(part.width), int(part.height)
        cam = self._camera
        if (w, h) != (cam.width_px, cam.height_px):
            raise DeviceFault(
                self.name,
                f"PhoXi sends a {w}x{h} px {what} but {self.calibration_file} has intrinsics for "
                f"{cam.width_px}x{cam.height_px}: set the scanner's resolution to match (PhoXi Control), or put "
                "the intrinsics for this resolution in the calibration file's [intrinsics]",
            )
        size = np.asarray(part.data).size
        if size != w * h * channels:
            raise DeviceFault(
                self.name, f"PhoXi {what} holds {size} values, not {w}x{h}x{channels}: a corrupt or partial scan"
            )

    def _plane(self, part, what: str, dtype=np.float32) -> np.ndarray:
        self._check_size(part, what, 1)
        values = np.array(part.data, dtype=dtype)  # a copy: the buffer is reused
        return values.reshape(int(part.height), int(part.width))

    def _z_of(self, part) -> np.ndarray:
        """Depth (mm) from an XYZ grid: its Z, after checking the points are in the camera's frame."""
        self._check_size(part, "point cloud (Coord3D_ABC32f)", 3)
        cam = self._camera
        xyz = np.array(part.data, dtype=np.float32).reshape(cam.height_px, cam.width_px, 3)
        z = xyz[..., 2]
        has_data = np.isfinite(xyz).all(axis=-1) & (xyz != 0).any(axis=-1)
        if has_data.any() and self.xyz_check_px is not None:
            valid = has_data & (z > 0)
            off_px = np.inf
            if valid.sum() >= 0.99 * has_data.sum():  # camera-frame points all lie in front of it
                v, u = np.nonzero(valid)
                pts = xyz[v, u].astype(np.float64)
                du = pts[:, 0] / pts[:, 2] * cam.fx_px + cam.cx_px - u
                dv = pts[:, 1] / pts[:, 2] * cam.fy_px + cam.cy_px - v
                off_px = float(np.median(np.hypot(du, dv)))
            if not off_px <= self.xyz_check_px:
                raise DeviceFault(
                    self.name,
                    "PhoXi XYZ output is not in the camera's frame as the calibration's intrinsics see it "
                    f"(points project {off_px:.1f} px off their pixels, median): set the scanner's "
                    f"CoordinateSpace to CameraSpace (PhoXi Control: coordinates settings), or check "
                    f"[intrinsics] in {self.calibration_file}",
                )
        return np.where(has_data, z, 0.0).astype(np.float32)
