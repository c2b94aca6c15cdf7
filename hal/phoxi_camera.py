"""Photoneo PhoXi 3D scanner through GenICam (`harvesters`): a thin `DepthCamera`. Untested here.

Needs the optional `harvesters` package and Photoneo's GenTL producer (a .cti file shipped with
PhoXi Control, e.g. `/opt/Photoneo/PhoXiControl-*/API/lib/photoneo.cti`); PhoXi Control must be
running and see the scanner. Each capture fires a software trigger and takes the depth map
(Coord3D_C32f, millimetres along the view axis, 0 where there is no data) from the buffer.
The camera model, i.e. the pixel -> cell mapping, comes from `hal.calibration` (its file carries
the scanner's intrinsics: read them once from PhoXi Control), not from the scanner.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from core.observation import DepthFrame
from hal.calibration import camera_model, load_calibration
from hal.errors import DeviceFault, DeviceTimeout
from hal.interfaces import Clock, DepthCamera, WallClock


class PhoxiCamera(DepthCamera):
    def __init__(
        self,
        cti_file: str | Path,
        calibration_file: str | Path,
        serial_number: str | None = None,
        clock: Clock | None = None,
    ):
        self.cti_file = Path(cti_file)
        self.calibration_file = Path(calibration_file)
        self.serial_number = serial_number
        self.clock = clock or WallClock()
        self._harvester = None
        self._acquirer = None
        self._camera = None
        self._sequence = 0

    def connect(self) -> None:
        if self._acquirer is not None:
            return
        try:
            from harvesters.core import Harvester  # optional: only a cell with a PhoXi needs it
        except ImportError:
            raise DeviceFault(
                self.name,
                "PhoXi camera needs the optional 'harvesters' package "
                "(pip install harvesters) and Photoneo's GenTL producer",
            ) from None
        self._camera = camera_model(load_calibration(self.calibration_file))
        if not self.cti_file.is_file():
            raise DeviceFault(self.name, f"GenTL producer {self.cti_file} does not exist (it comes with PhoXi Control)")
        harvester = Harvester()
        try:
            harvester.add_file(str(self.cti_file))
            harvester.update()
            key = {"serial_number": self.serial_number} if self.serial_number else None
            acquirer = harvester.create(key) if key else harvester.create()
            nodes = acquirer.remote_device.node_map
            nodes.PhotoneoTriggerMode.value = "Software"  # one scan per capture(), not free-running
            nodes.SendDepthMap.value = True
            acquirer.start()
        except Exception as error:
            harvester.reset()
            raise DeviceFault(self.name, f"cannot open the PhoXi ({type(error).__name__}: {error})") from None
        self._harvester, self._acquirer = harvester, acquirer

    def disconnect(self) -> None:
        if self._acquirer is not None:
            try:
                self._acquirer.stop()
                self._acquirer.destroy()
            finally:
                self._harvester.reset()
                self._harvester, self._acquirer = None, None

    def capture(self, timeout_s: float) -> DepthFrame:
        if self._acquirer is None:
            raise DeviceFault(self.name, "PhoXi is not connected: call connect() first")
        self._acquirer.remote_device.node_map.TriggerFrame.execute()
        try:
            with self._acquirer.fetch(timeout=timeout_s) as buffer:
                depth_mm = self._depth_component(buffer)
        except DeviceFault:
            raise
        except Exception as error:
            if "timeout" in type(error).__name__.lower():
                raise DeviceTimeout(self.name, f"no PhoXi scan within {timeout_s:g} s") from None
            raise DeviceFault(self.name, f"PhoXi fetch failed ({type(error).__name__}: {error})") from None
        depth_m = np.where(depth_mm > 0, depth_mm * 1e-3, np.nan).astype(np.float32)
        self._sequence += 1
        return DepthFrame(depth_m=depth_m, camera=self._camera, stamp_s=self.clock.now(), sequence=self._sequence)

    def _depth_component(self, buffer) -> np.ndarray:
        h, w = self._camera.height_px, self._camera.width_px
        for component in buffer.payload.components:
            if component.data_format == "Coord3D_C32f" and component.data.size == h * w:
                return np.array(component.data, dtype=np.float32).reshape(h, w)  # copy: the buffer is reused
        raise DeviceFault(
            self.name,
            f"PhoXi scan holds no {w}x{h} depth map: check the scanner's resolution against {self.calibration_file}",
        )
