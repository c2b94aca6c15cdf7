"""A stand-in for `harvesters` with a simulated Photoneo scanner behind it: tests and rehearsals of `PhoxiCamera`.

It copies the part of the harvesters API that `hal.phoxi_camera` uses, with the behaviour that matters:

- `Harvester()`: `add_file(path)`, `update()`, `device_info_list` (`DeviceInfo` with `id_`, `serial_number`,
  `model`, `vendor` as attributes and in `property_dict`; empty until `update()`), `create(search_key)` with
  an int index, a dict of DeviceInfo properties or a DeviceInfo (`ValueError` when none or several match),
  `reset()`.
- the image acquirer: `remote_device.node_map`, `start()`, `stop()` (drops filled buffers), `destroy()`,
  `is_acquiring()`, `fetch(timeout=s)` (raises this module's `TimeoutException`; `timeout=0` would wait for
  ever on harvesters, so here it raises `RuntimeError` if nothing is coming), `try_fetch(timeout=s)` (None
  instead), and `num_buffers` = 3: filled buffers wait in a queue until fetched, and a buffer is free again
  only once `queue()`d (the `with` block does it). A scan finished while no buffer is free is lost.
- buffers: `payload.components[i]` with `.data` (1-D numpy), `.width`, `.height`, `.data_format`.
- the node map: unknown feature -> AttributeError (as genicam's); enumerations check their `symbolics`,
  read-only features and commands refuse writes with `AccessException`.

The scanner speaks one of the two routes (`route`):

- "gentl", Photoneo's GenTL producer: `PhotoneoTriggerMode` ("Freerun", "Software", "Hardware"),
  `TriggerFrame`, `Send*` booleans, `CoordinateSpace`; eight components at fixed positions (0 Texture,
  1 TextureRGB, 2 PointCloud, 3 NormalMap, 4 DepthMap, 5 ConfidenceMap, 6 EventMap, 7 ColorCameraImage),
  empty (0 x 0) when not sent. `has_depth_map=False`: a device without `SendDepthMap`.
- "gigev", GigE Vision firmware: `TriggerSelector`/`TriggerMode`/`TriggerSource`/`TriggerSoftware`,
  `ComponentSelector` + `ComponentEnable` (+ `ComponentIDValue`), `Scan3dOutputMode` ("CalibratedABC_Grid",
  the default, or "ProjectedC"; `projected_c=False`: firmware that refuses ProjectedC), `CoordinateSpace`,
  `Width`, `Height`, `Scan3dFocalLength`, ...; enabled components in ComponentIDValue order.

Units as the device's: depth and XYZ in millimetres (float32), 0 where there is no data; the intensity is
Mono16 (gigev) or float32 (gentl texture).

Time: a trigger takes the scene at once (`frame_source()`) and the scan arrives `scan_time_s` later (one
scan after the other, as on the device), on `clock` (a `hal.interfaces.Clock`; use the cell's SimClock in a
rehearsal: fetch then advances simulated time). Knobs on `SimulatedScanner`: `delay_next_scan(extra_s)`
(a late frame), `drop_next_scan()` (no frame), `present` (False: not in the device list),
`abc_transform` (4x4 applied to XYZ: a coordinate space the driver did not set back to the camera's).

A rehearsal plugs the fake bin in through `frame_source`, a callable returning the scene's depth (H, W),
NaN where there is no data, in `depth_unit` ("m" or "mm"), or a `Scan(depth, intensity)`:

    scanner = SimulatedScanner(route="gigev", serial_number="PHX-1", intrinsics=fake_camera.model,
                               frame_source=lambda: fake_camera.render_clean()[0], clock=backend.clock)
    camera = PhoxiCamera("photoneo.cti", calibration_file, route="gigev", serial_number="PHX-1",
                         clock=backend.clock, harvester_factory=harvester_factory(scanner))
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from hal.interfaces import Clock, WallClock


class TimeoutException(Exception):
    """Stands in for genicam.gentl.TimeoutException: `fetch` found no buffer within its timeout."""


class AccessException(Exception):
    """Stands in for genicam's AccessException: a read-only feature, a command, a trigger while not armed."""


class InvalidArgumentException(Exception):
    """Stands in for genicam's InvalidArgumentException: an enumeration value the feature does not offer."""


@dataclass
class Scan:
    """What `frame_source` may return: depth (H, W) in the scanner's `depth_unit`, and an optional intensity."""

    depth: np.ndarray
    intensity: np.ndarray | None = None


# ---- the node map -----------------------------------------------------------------------------------


class Node:
    """A feature: `.value` (read, and write unless read-only)."""

    def __init__(self, value, read_only: bool = False, on_set: Callable | None = None):
        self._value, self.read_only, self._on_set = value, read_only, on_set

    @property
    def value(self):
        return self._value() if callable(self._value) else self._value

    @value.setter
    def value(self, new):
        if self.read_only:
            raise AccessException("node is not writable")
        if self._on_set is not None:
            self._on_set(new)
        else:
            self._value = new


class EnumNode(Node):
    def __init__(self, symbolics: Sequence[str], value: str, on_set: Callable | None = None):
        super().__init__(value, on_set=on_set)
        self.symbolics = tuple(symbolics)

    @Node.value.setter
    def value(self, new):
        if new not in self.symbolics:
            raise InvalidArgumentException(f"{new!r} is not one of {', '.join(self.symbolics)}")
        if self._on_set is not None:
            self._on_set(new)
        else:
            self._value = new


class CommandNode:
    def __init__(self, action: Callable[[], None]):
        self._action = action

    def execute(self) -> None:
        self._action()

    @property
    def value(self):
        raise AccessException("a command has no value: call execute()")


class NodeMap:
    def __init__(self, nodes: dict):
        object.__setattr__(self, "_nodes", nodes)

    def __getattr__(self, name):
        try:
            return self._nodes[name]
        except KeyError:
            raise AttributeError(f"'NodeMap' object has no attribute '{name}'") from None

    def get_node(self, name):
        return getattr(self, name)

    def __dir__(self):
        return sorted(self._nodes)


# ---- the device -------------------------------------------------------------------------------------


@dataclass
class DeviceInfo:
    id_: str
    serial_number: str
    model: str
    vendor: str = "Photoneo"
    tl_type: str = "GEV"
    user_defined_name: str = ""

    @property
    def property_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("id_", "serial_number", "model", "vendor", "tl_type")}


_GENTL_OUTPUTS = (
    "Texture",
    "TextureRGB",
    "PointCloud",
    "NormalMap",
    "DepthMap",
    "ConfidenceMap",
    "EventMap",
    "ColorCameraImage",
)
_GIGEV_COMPONENTS = {"Intensity": 1, "Range": 2, "Normal": 3, "Confidence": 4}  # name -> ComponentIDValue


@dataclass
class _InFlight:
    arrival_s: float
    scan: Scan


class SimulatedScanner:
    """One scanner: its identity, route, intrinsics, scene and timing (see the module docstring).

    `intrinsics`: anything with width_px, height_px, fx_px, fy_px, cx_px, cy_px (a CameraModel or a
    hal.calibration.Intrinsics): the size it sends and the pinhole its XYZ output follows.
    """

    def __init__(
        self,
        route: str,
        intrinsics,
        frame_source: Callable[[], np.ndarray | Scan],
        *,
        device_id: str = "InstalledExamples-basic-example",
        serial_number: str = "PHX-0001",
        model: str = "PhoXi3DScanner-M",
        depth_unit: str = "m",
        scan_time_s: float = 0.5,
        clock: Clock | None = None,
        projected_c: bool = True,
        has_depth_map: bool = True,
        abc_transform: np.ndarray | None = None,
    ):
        if route not in ("gentl", "gigev"):
            raise ValueError(f"route must be 'gentl' or 'gigev', got {route!r}")
        if depth_unit not in ("m", "mm"):
            raise ValueError(f"depth_unit must be 'm' or 'mm', got {depth_unit!r}")
        self.route = route
        self.width, self.height = int(intrinsics.width_px), int(intrinsics.height_px)
        self.fx, self.fy = float(intrinsics.fx_px), float(intrinsics.fy_px)
        self.cx, self.cy = float(intrinsics.cx_px), float(intrinsics.cy_px)
        self.frame_source, self.depth_unit, self.scan_time_s = frame_source, depth_unit, scan_time_s
        self.clock = clock or WallClock()
        self.abc_transform = abc_transform
        self.present = True
        self.triggers = 0  # scans triggered, for tests
        gentl_id = f"PhotoneoTL_DEV_{device_id}"
        self.info = DeviceInfo(
            id_=gentl_id if route == "gentl" else f"{serial_number}_GEV", serial_number=serial_number, model=model
        )
        self._extra_s = 0.0
        self._drop_next = False
        self._busy_until_s = -math.inf
        self._in_flight: list[_InFlight] = []
        self._acquiring = False
        self.node_map = NodeMap(
            self._gentl_nodes(has_depth_map) if route == "gentl" else self._gigev_nodes(projected_c)
        )

    # knobs
    def delay_next_scan(self, extra_s: float) -> None:
        """The next scan arrives `extra_s` later than `scan_time_s` (past a capture's timeout: a late frame)."""
        self._extra_s = float(extra_s)

    def drop_next_scan(self) -> None:
        """The next trigger gives no frame at all."""
        self._drop_next = True

    # ---- nodes
    def _gentl_nodes(self, has_depth_map: bool) -> dict:
        nodes = {
            "PhotoneoTriggerMode": EnumNode(("Freerun", "Software", "Hardware"), "Freerun"),
            "TriggerFrame": CommandNode(self._trigger_gentl),
            "CoordinateSpace": EnumNode(("CameraSpace", "MarkerSpace", "RobotSpace", "CustomSpace"), "CameraSpace"),
            "IsConnected": Node(True, read_only=True),
        }
        for output in _GENTL_OUTPUTS[:6]:  # EventMap and ColorCameraImage: MotionCam-3D only
            nodes[f"Send{output}"] = Node(output in ("Texture", "PointCloud", "DepthMap"))
        if not has_depth_map:
            del nodes["SendDepthMap"]
        return nodes

    def _gigev_nodes(self, projected_c: bool) -> dict:
        enabled = {name: name != "Normal" for name in _GIGEV_COMPONENTS}
        selector = EnumNode(tuple(_GIGEV_COMPONENTS), "Range")

        def set_enable(value):
            enabled[selector.value] = bool(value)

        modes = ("CalibratedABC_Grid", "ProjectedC") if projected_c else ("CalibratedABC_Grid",)
        self._enabled = enabled
        return {
            "DeviceFirmwareVersion": Node("1.13.0", read_only=True),
            "TriggerSelector": EnumNode(("FrameStart",), "FrameStart"),
            "TriggerMode": EnumNode(("Off", "On"), "Off"),
            "TriggerSource": EnumNode(("Software", "Line1"), "Software"),
            "TriggerSoftware": CommandNode(self._trigger_gigev),
            "ComponentSelector": selector,
            "ComponentEnable": Node(lambda: enabled[selector.value], on_set=set_enable),
            "ComponentIDValue": Node(lambda: _GIGEV_COMPONENTS[selector.value], read_only=True),
            "Scan3dOutputMode": EnumNode(modes, "CalibratedABC_Grid"),
            "CoordinateSpace": EnumNode(("CameraSpace", "MarkerSpace", "RobotSpace", "CustomSpace"), "CameraSpace"),
            "Width": Node(self.width, read_only=True),
            "Height": Node(self.height, read_only=True),
            "Scan3dFocalLength": Node(self.fx, read_only=True),
            "Scan3dAspectRatio": Node(self.fy / self.fx, read_only=True),
            "Scan3dPrincipalPointU": Node(self.cx, read_only=True),
            "Scan3dPrincipalPointV": Node(self.cy, read_only=True),
        }

    # ---- triggering and arrival
    def _trigger_gentl(self) -> None:
        if self.node_map.PhotoneoTriggerMode.value != "Software":
            raise AccessException("TriggerFrame needs PhotoneoTriggerMode = Software")
        self._trigger()

    def _trigger_gigev(self) -> None:
        n = self.node_map
        if not (n.TriggerMode.value == "On" and n.TriggerSource.value == "Software"):
            raise AccessException("TriggerSoftware needs TriggerMode = On and TriggerSource = Software")
        self._trigger()

    def _trigger(self) -> None:
        self.triggers += 1
        if not self._acquiring:
            return  # a trigger before AcquisitionStart starts nothing
        scan = self._take_scene()
        if self._drop_next:
            self._drop_next = False
            return
        start = max(self.clock.now(), self._busy_until_s)  # one scan after the other
        arrival = start + self.scan_time_s + self._extra_s
        self._extra_s = 0.0
        self._busy_until_s = arrival
        self._in_flight.append(_InFlight(arrival, scan))

    def _take_scene(self) -> Scan:
        scan = self.frame_source()
        if not isinstance(scan, Scan):
            scan = Scan(np.asarray(scan))
        depth = np.asarray(scan.depth, dtype=np.float64)
        if depth.shape != (self.height, self.width):
            raise ValueError(f"frame_source gave {depth.shape}, the scanner is {self.width}x{self.height}")
        depth_mm = depth * (1e3 if self.depth_unit == "m" else 1.0)
        depth_mm = np.where(np.isfinite(depth_mm) & (depth_mm > 0), depth_mm, 0.0)  # the device: 0 = no data
        intensity = scan.intensity
        if intensity is None:  # a plausible grey image: nearer is brighter, black where there is no data
            far = depth_mm.max() if depth_mm.any() else 1.0
            intensity = np.where(depth_mm > 0, 65535.0 * (1.2 - depth_mm / far) / 1.2, 0.0)
        return Scan(depth_mm.astype(np.float32), np.asarray(intensity))

    def arrivals_until(self, t_s: float) -> list[Scan]:
        """Scans that have arrived by `t_s`, oldest first (taken off the device)."""
        arrived = sorted((f for f in self._in_flight if f.arrival_s <= t_s), key=lambda f: f.arrival_s)
        self._in_flight = [f for f in self._in_flight if f.arrival_s > t_s]
        return [f.scan for f in arrived]

    def next_arrival_s(self) -> float | None:
        return min((f.arrival_s for f in self._in_flight), default=None)

    # ---- what a scan looks like on the wire
    def components(self, scan: Scan) -> list[Component]:
        if self.route == "gentl":
            send = {o: getattr(self.node_map._nodes.get(f"Send{o}"), "value", False) for o in _GENTL_OUTPUTS}
            parts = []
            for output in _GENTL_OUTPUTS:
                if not send[output]:
                    parts.append(Component.empty())
                elif output == "Texture":
                    parts.append(self._image(scan.intensity.astype(np.float32), "Mono32f"))
                elif output == "DepthMap":
                    parts.append(self._image(scan.depth, "Coord3D_C32f"))
                elif output == "PointCloud":
                    parts.append(self._image(self._xyz(scan.depth), "Coord3D_ABC32f"))
                else:
                    parts.append(self._image(np.zeros((self.height, self.width), np.float32), "Mono32f"))
            return parts
        parts = []
        for name in sorted(_GIGEV_COMPONENTS, key=_GIGEV_COMPONENTS.get):
            if not self._enabled[name]:
                continue
            if name == "Intensity":
                parts.append(self._image(np.clip(scan.intensity, 0, 65535).astype(np.uint16), "Mono16"))
            elif name == "Range":
                if self.node_map.Scan3dOutputMode.value == "ProjectedC":
                    parts.append(self._image(scan.depth, "Coord3D_C32f"))
                else:
                    parts.append(self._image(self._xyz(scan.depth), "Coord3D_ABC32f"))
            elif name == "Normal":
                normals = np.zeros((self.height, self.width, 3), np.float32)
                normals[..., 2] = -1.0
                parts.append(self._image(normals, "Coord3D_ABC32f"))
            else:
                parts.append(self._image(np.full((self.height, self.width), 255, np.uint8), "Confidence8"))
        return parts

    def _xyz(self, depth_mm: np.ndarray) -> np.ndarray:
        u = (np.arange(self.width) - self.cx) / self.fx
        v = (np.arange(self.height) - self.cy) / self.fy
        uu, vv = np.meshgrid(u, v)
        xyz = np.stack([uu * depth_mm, vv * depth_mm, depth_mm], axis=-1)  # camera frame, (0, 0, 0): no data
        if self.abc_transform is not None:
            T = np.asarray(self.abc_transform, float)
            xyz = np.where(depth_mm[..., None] > 0, xyz @ T[:3, :3].T + T[:3, 3], 0.0)
        return xyz.astype(np.float32)

    def _image(self, pixels: np.ndarray, data_format: str) -> Component:
        return Component(np.ascontiguousarray(pixels).reshape(-1).copy(), self.width, self.height, data_format)


# ---- harvesters -------------------------------------------------------------------------------------


@dataclass
class Component:
    data: np.ndarray
    width: int
    height: int
    data_format: str

    @staticmethod
    def empty() -> Component:
        return Component(np.empty(0, np.float32), 0, 0, "Mono8")


@dataclass
class Payload:
    components: list[Component] = field(default_factory=list)


class Buffer:
    def __init__(self, acquirer: ImageAcquirer, payload: Payload):
        self._acquirer, self.payload = acquirer, payload
        self._queued = False

    def queue(self) -> None:
        """Hand the buffer back for the next scan; this object is obsolete after it."""
        if not self._queued:
            self._queued = True
            self._acquirer._held -= 1

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc_val, exc_tb):
        self.queue()


class _RemoteDevice:
    def __init__(self, node_map: NodeMap):
        self.node_map = node_map


class ImageAcquirer:
    num_buffers = 3

    def __init__(self, scanner: SimulatedScanner):
        self.scanner = scanner
        self.remote_device = _RemoteDevice(scanner.node_map)
        self._filled: list[Scan] = []
        self._held = 0  # buffers fetched and not yet queued back
        self.lost_scans = 0  # scans that found no free buffer
        self.destroyed = False

    def is_acquiring(self) -> bool:
        return self.scanner._acquiring

    def start(self) -> None:
        self._check()
        self.scanner._acquiring = True

    def stop(self) -> None:
        self.scanner._acquiring = False
        self._filled.clear()  # GenTL flushes the queue on stop

    def destroy(self) -> None:
        self.stop()
        self.destroyed = True

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc_val, exc_tb):
        self.destroy()

    def fetch(self, *, timeout: float = 0, is_raw: bool = False) -> Buffer:
        buffer = self._wait(timeout, what="fetch")
        if buffer is None:
            raise TimeoutException(f"no buffer within {timeout} s")
        return buffer

    def try_fetch(self, *, timeout: float, is_raw: bool = False) -> Buffer | None:
        return self._wait(timeout, what="try_fetch")

    def _check(self) -> None:
        if self.destroyed:
            raise RuntimeError("the image acquirer was destroyed")

    def _deliver(self) -> None:
        for scan in self.scanner.arrivals_until(self.scanner.clock.now()):
            if len(self._filled) + self._held >= self.num_buffers:
                self.lost_scans += 1  # no free buffer: the frame is dropped
            else:
                self._filled.append(scan)

    def _wait(self, timeout: float, what: str) -> Buffer | None:
        self._check()
        clock = self.scanner.clock
        self._deliver()
        if not self._filled:
            arrival = self.scanner.next_arrival_s()
            if timeout <= 0:
                if arrival is None:
                    raise RuntimeError(f"{what}(timeout=0) waits for ever on harvesters and no scan is coming")
                clock.sleep(arrival - clock.now())
            elif arrival is not None and arrival <= clock.now() + timeout:
                clock.sleep(arrival - clock.now())
            else:
                clock.sleep(timeout)
                self._deliver()
                if not self._filled:
                    return None
            self._deliver()
            if not self._filled:
                return None  # arrived with no free buffer
        scan = self._filled.pop(0)
        self._held += 1
        return Buffer(self, Payload(self.scanner.components(scan)))


class Harvester:
    """`Harvester()` over the given scanners (those with `present` True are listed after `update()`)."""

    def __init__(self, scanners: Sequence[SimulatedScanner] = ()):
        self.scanners = list(scanners)
        self.files: list[str] = []
        self.device_info_list: list[DeviceInfo] = []
        self.acquirers: list[ImageAcquirer] = []

    def add_file(self, file_path: str, check_existence: bool = False, check_validity: bool = False) -> None:
        self.files.append(str(file_path))

    def update(self) -> None:
        self.device_info_list = [s.info for s in self.scanners if s.present] if self.files else []

    def create(self, search_key=None, *, config=None) -> ImageAcquirer:
        infos = self.device_info_list
        if isinstance(search_key, int):
            info = infos[search_key]
        elif isinstance(search_key, DeviceInfo):
            if search_key not in infos:
                raise ValueError("no device found: provide valid device information")
            info = search_key
        elif isinstance(search_key, dict):
            found = [i for i in infos if all(not v or getattr(i, k, None) == v for k, v in search_key.items())]
            if len(found) != 1:
                raise ValueError(
                    "multiple devices found: provide sufficient search key"
                    if found
                    else "no device found: provide sufficient search key"
                )
            info = found[0]
        elif search_key is None:
            if not infos:
                raise ValueError("no device available: check the system setup")
            info = infos[0]
        else:
            raise ValueError("undefined search key given: provide valid search key")
        scanner = next(s for s in self.scanners if s.info is info)
        acquirer = ImageAcquirer(scanner)
        self.acquirers.append(acquirer)
        return acquirer

    def reset(self) -> None:
        for acquirer in self.acquirers:
            acquirer.destroy()
        self.acquirers.clear()
        self.files.clear()
        self.device_info_list = []

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc_val, exc_tb):
        self.reset()


def harvester_factory(*scanners: SimulatedScanner) -> Callable[[], Harvester]:
    """What `PhoxiCamera(harvester_factory=...)` takes: a fresh `Harvester` over these scanners per connect."""
    return lambda: Harvester(scanners)


def from_depth_camera(camera, timeout_s: float = 10.0) -> Callable[[], np.ndarray]:
    """A `frame_source` (metres) serving another DepthCamera's frames, e.g. the fake cell's camera."""
    return lambda: camera.capture(timeout_s).depth_m
