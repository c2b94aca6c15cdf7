"""The simulated depth camera's capture and fault handling, shared by the fake and sim cameras.

A backend says how it sees the bin (`render_clean`); this class spends the capture time on the clock,
injects the timeout and NaN-frame faults, and adds the sensor effects with a per-frame random stream.
"""

from __future__ import annotations

import numpy as np

from core.observation import CameraModel, DepthFrame
from hal.errors import DeviceTimeout
from hal.interfaces import DepthCamera


class SimulatedCamera(DepthCamera):
    """`effects` adds the sensor's noise and dropouts to a clean depth image (`add_sensor_effects`)."""

    name = "camera"
    scans_at_start = False  # True: the bin is seen at the start of the capture time, else at its end

    def __init__(self, clock, camera: CameraModel, faults, config, seed: int, effects):
        self._clock = clock
        self._faults = faults
        self._config = config  # capture_time_s
        self._seed = seed
        self._effects = effects
        self.model = camera
        self._sequence = 0

    def render_clean(self) -> tuple[np.ndarray, np.ndarray]:
        """Noise-free depth (m along the optical axis) and the harness id seen per pixel, as the bin is now."""
        raise NotImplementedError

    def _scan(self) -> np.ndarray:
        """The clean depth image this capture shows."""
        return self.render_clean()[0]

    def capture(self, timeout_s: float) -> DepthFrame:
        capture_s = self._config.capture_time_s
        if self._faults.take("camera_timeout"):
            self._clock.sleep(timeout_s)
            raise DeviceTimeout(self.name, f"no frame within {timeout_s:.3f} s (injected fault camera_timeout)")
        if capture_s > timeout_s:
            self._clock.sleep(timeout_s)
            raise DeviceTimeout(self.name, f"no frame within {timeout_s:.3f} s: a capture takes {capture_s:.3f} s")
        clean = self._scan() if self.scans_at_start else None
        self._clock.sleep(capture_s)
        self._sequence += 1
        if self._faults.take("nan_frame"):
            shape = (self.model.height_px, self.model.width_px)
            return DepthFrame(np.full(shape, np.nan, np.float32), self.model, self._clock.now(), self._sequence)
        if clean is None:
            clean = self._scan()
        rng = np.random.default_rng([self._seed, 2, self._sequence])
        depth = self._effects.add_sensor_effects(clean, rng)
        return DepthFrame(depth, self.model, self._clock.now(), self._sequence)
