"""The depth camera by ray casting (`mj_multiRay`, no GL): one ray per pixel of the pinhole model.

Rays are scaled so that their component along the optical axis is 1, so the hit distance MuJoCo returns
is the depth along the axis, as depth cameras report it. The gripper (geom group 3) is left out. The
sensor effects (noise, NaN blobs, NaN at steep edges) are the fake camera's, with this config's values.
"""

from __future__ import annotations

import mujoco
import numpy as np

from core.observation import CameraModel, DepthFrame
from hal.errors import DeviceTimeout
from hal.fake.config import FakeConfig
from hal.fake.faults import FaultInjector
from hal.fake.render import DepthRenderer
from hal.geometry import BinGeometry
from hal.interfaces import DepthCamera
from hal.sim.config import SimConfig
from hal.sim.scene import GRIPPER_GROUP
from hal.sim.world import SimWorld

_CUTOFF_M = 10.0


class SimCamera(DepthCamera):
    name = "camera"

    def __init__(
        self,
        world: SimWorld,
        clock,
        camera: CameraModel,
        faults: FaultInjector,
        config: SimConfig,
        seed: int,
        bin_geometry: BinGeometry,
    ):
        self._world = world
        self._clock = clock
        self._faults = faults
        self._config = config
        self._seed = seed
        self.model = camera
        R = camera.T_cell_camera[:3, :3]
        self._origin = np.ascontiguousarray(camera.T_cell_camera[:3, 3], dtype=float)
        self._rays = np.ascontiguousarray((camera.pixel_rays_camera() @ R.T).reshape(-1), dtype=float)
        self._groups = np.ones(6, np.uint8)
        self._groups[GRIPPER_GROUP] = 0
        sensor = FakeConfig(
            depth_noise_std_m=config.depth_noise_std_m,
            dropout_fraction=config.dropout_fraction,
            dropout_blob_radius_max_px=config.dropout_blob_radius_max_px,
            edge_dropout=config.edge_dropout,
            edge_dropout_probability=config.edge_dropout_probability,
            edge_jump_m=config.edge_jump_m,
            bin_wall_thickness_m=config.bin_wall_thickness_m,
            table_z_m=config.table_z_m,
        )
        self._effects = DepthRenderer(camera, bin_geometry, sensor)
        self._sequence = 0

    def capture(self, timeout_s: float) -> DepthFrame:
        if self._faults.take("camera_timeout"):
            self._clock.sleep(timeout_s)
            raise DeviceTimeout(self.name, f"no frame within {timeout_s:.3f} s (injected fault camera_timeout)")
        if self._config.capture_time_s > timeout_s:
            self._clock.sleep(timeout_s)
            raise DeviceTimeout(
                self.name, f"no frame within {timeout_s:.3f} s: a capture takes {self._config.capture_time_s:.3f} s"
            )
        if self._config.rest_before_capture:
            self._world.come_to_rest()  # outside the cell's clock: see SimConfig.rest_before_capture
        # the scan is taken at the start of the capture time, the frame arrives at its end
        clean, _ = self.render_clean()
        self._clock.sleep(self._config.capture_time_s)
        self._sequence += 1
        shape = (self.model.height_px, self.model.width_px)
        if self._faults.take("nan_frame"):
            return DepthFrame(np.full(shape, np.nan, np.float32), self.model, self._clock.now(), self._sequence)
        rng = np.random.default_rng([self._seed, 2, self._sequence])
        depth = self._effects.add_sensor_effects(clean, rng)
        return DepthFrame(depth, self.model, self._clock.now(), self._sequence)

    def render_clean(self) -> tuple[np.ndarray, np.ndarray]:
        """Noise-free depth (float32 m along the optical axis, NaN: no hit) and the harness id seen per pixel
        (-1: the bin, the table)."""
        world = self._world
        n = self.model.width_px * self.model.height_px
        geom = np.empty(n, np.int32)
        dist = np.empty(n, float)
        mujoco.mj_multiRay(
            world.model, world.data, self._origin, self._rays, self._groups, 1, -1, geom, dist, None, n, _CUTOFF_M
        )
        shape = (self.model.height_px, self.model.width_px)
        depth = np.where(geom >= 0, dist, np.nan).astype(np.float32).reshape(shape)
        index = np.where(geom >= 0, world.scene.geom_harness[np.maximum(geom, 0)], -1)
        first_id = world.harnesses[0].harness_id if world.harnesses else 0
        ids = np.where(index >= 0, index + first_id, -1).astype(np.int32).reshape(shape)
        return depth, ids
