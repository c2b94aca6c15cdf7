"""The depth camera by ray casting (`mj_multiRay`, no GL): one ray per pixel of the pinhole model.

Rays are scaled so that their component along the optical axis is 1, so the hit distance MuJoCo returns
is the depth along the axis, as depth cameras report it. The gripper (geom group 3) is left out. The
sensor effects (noise, NaN blobs, NaN at steep edges) are the fake camera's, read from this config.
"""

from __future__ import annotations

import mujoco
import numpy as np

from core.observation import CameraModel
from hal.fake.render import DepthRenderer
from hal.geometry import BinGeometry
from hal.sim.config import SimConfig
from hal.sim.scene import GRIPPER_GROUP
from hal.sim.world import SimWorld
from hal.simulated.camera import SimulatedCamera
from hal.simulated.faults import FaultInjector

_CUTOFF_M = 10.0


class SimCamera(SimulatedCamera):
    scans_at_start = True  # the scan is taken at the start of the capture time, the frame arrives at its end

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
        super().__init__(clock, camera, faults, config, seed, effects=DepthRenderer(camera, bin_geometry, config))
        self._world = world
        R = camera.T_cell_camera[:3, :3]
        self._origin = np.ascontiguousarray(camera.T_cell_camera[:3, 3], dtype=float)
        self._rays = np.ascontiguousarray((camera.pixel_rays_camera() @ R.T).reshape(-1), dtype=float)
        self._groups = np.ones(6, np.uint8)
        self._groups[GRIPPER_GROUP] = 0

    def _scan(self) -> np.ndarray:
        if self._config.rest_before_capture:
            self._world.come_to_rest()  # outside the cell's clock: see SimConfig.rest_before_capture
        return self.render_clean()[0]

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
