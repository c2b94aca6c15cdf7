"""Top-down depth rendering of the bin: floor, walls, rim, table, cables (round) and connectors (boxes).

Harnesses are drawn in drop order, painter's style: stacking guarantees that a harness laid later is
above an earlier one wherever they overlap, so the last one drawn at a pixel is the visible one. Pass 1
draws the index of the visible primitive into an int image with cv2; pass 2 computes the surface
height of every covered pixel at once (round cross-section for cables, flat tops for connectors).
Cable profiles assume an optical axis close to vertical, as for the cell's overhead camera.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np

from core.observation import CameraModel
from hal.fake.harness import Harness
from hal.geometry import BinGeometry

if TYPE_CHECKING:
    from hal.fake.config import FakeConfig
    from hal.sim.config import SimConfig

_SHIFT = 3  # sub-pixel precision of cv2 drawing


class DepthRenderer:
    """Renders the fake bin; its sensor effects serve the sim camera too (both configs hold the same fields)."""

    def __init__(self, camera: CameraModel, bin_geometry: BinGeometry, config: FakeConfig | SimConfig):
        self.camera = camera
        self.config = config
        R = camera.T_cell_camera[:3, :3]
        self._R = R
        self._origin = camera.T_cell_camera[:3, 3].astype(float)
        rays_cell = camera.pixel_rays_camera() @ R.T  # per unit of depth along the optical axis
        self._ray_z = rays_cell[..., 2]
        self.background_m = _background_depth(self._origin, rays_cell, bin_geometry, config).astype(np.float32)
        self._area_by_radius = [
            int(np.count_nonzero(cv2.circle(np.zeros((9, 9), np.uint8), (4, 4), r, 1, -1)))
            for r in range(config.dropout_blob_radius_max_px + 1)
        ]

    def project(self, points_cell: np.ndarray) -> np.ndarray:
        """(N, 3) -> (N, 3) of (u, v, depth)."""
        p = (np.asarray(points_cell, float) - self._origin) @ self._R
        depth = p[:, 2]
        return np.stack(
            [
                self.camera.fx_px * p[:, 0] / depth + self.camera.cx_px,
                self.camera.fy_px * p[:, 1] / depth + self.camera.cy_px,
                depth,
            ],
            axis=1,
        )

    def height_to_depth(self, height_m: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        return (height_m - self._origin[2]) / self._ray_z[rows, cols]

    def render_clean(self, harnesses: list[Harness]) -> tuple[np.ndarray, np.ndarray]:
        """Noise-free depth (float32, metres) and the id of the harness seen at each pixel (-1: none)."""
        cam = self.camera
        shape = (cam.height_px, cam.width_px)
        depth = self.background_m.copy()
        ids = np.full(shape, -1, np.int32)
        ordered = sorted(harnesses, key=lambda h: h.drop_rank)
        if not ordered:
            return depth, ids

        starts, ends, radii, owners, connectors, connector_owners = [], [], [], [], [], []
        for harness in ordered:
            s, e = harness.segments()
            starts.append(s)
            ends.append(e)
            radii.append(np.full(len(s), harness.radius_m))
            owners.append(np.full(len(s), harness.harness_id))
        p0, p1 = np.concatenate(starts), np.concatenate(ends)
        radius, owner = np.concatenate(radii), np.concatenate(owners)
        q0, q1 = self.project(p0), self.project(p1)
        thickness = np.maximum(1, np.round(2 * radius * cam.fx_px / ((q0[:, 2] + q1[:, 2]) / 2))).astype(int)
        f0 = np.round(q0[:, :2] * (1 << _SHIFT)).astype(np.int64)
        f1 = np.round(q1[:, :2] * (1 << _SHIFT)).astype(np.int64)

        index = np.full(shape, -1, np.int32)
        n_segments = len(p0)
        first = 0
        connector_index = n_segments
        for harness in ordered:
            n = sum(len(line) - 1 for line in harness.lines)
            for k in range(first, first + n):
                cv2.line(
                    index,
                    (int(f0[k, 0]), int(f0[k, 1])),
                    (int(f1[k, 0]), int(f1[k, 1])),
                    k,
                    int(thickness[k]),
                    cv2.LINE_8,
                    _SHIFT,
                )
            first += n
            for connector in harness.connectors:
                top = np.column_stack([connector.footprint_xy(), np.full(4, connector.z_top_m)])
                corners = np.round(self.project(top)[:, :2] * (1 << _SHIFT)).astype(np.int32)
                cv2.fillConvexPoly(index, corners, connector_index, cv2.LINE_8, _SHIFT)
                connectors.append(connector)
                connector_owners.append(harness.harness_id)
                connector_index += 1

        rows, cols = np.nonzero(index >= 0)
        k = index[rows, cols]
        height = np.empty(len(k))
        is_cable = k < n_segments
        kc = k[is_cable]
        a, b = q0[kc, :2], q1[kc, :2]
        pixel = np.column_stack([cols[is_cable], rows[is_cable]]).astype(float)
        ab = b - a
        t = np.clip(np.einsum("ij,ij->i", pixel - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0, 1)
        off_px = np.linalg.norm(pixel - (a + t[:, None] * ab), axis=1)
        centre_depth = q0[kc, 2] + t * (q1[kc, 2] - q0[kc, 2])
        off_m = off_px * centre_depth / cam.fx_px
        centre_z = p0[kc, 2] + t * (p1[kc, 2] - p0[kc, 2])
        height[is_cable] = centre_z + np.sqrt(np.maximum(radius[kc] ** 2 - off_m**2, 0.0))
        kb = k[~is_cable] - n_segments
        if len(kb):
            tops = np.array([c.z_top_m for c in connectors])
            height[~is_cable] = tops[kb]
        surface = self.height_to_depth(height, rows, cols)
        nearer = surface < depth[rows, cols]
        depth[rows[nearer], cols[nearer]] = surface[nearer]
        all_owners = np.concatenate([owner, np.asarray(connector_owners, dtype=owner.dtype)])
        ids[rows[nearer], cols[nearer]] = all_owners[k[nearer]]
        return depth, ids

    def add_sensor_effects(self, clean_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Gaussian noise, NaN blobs, and NaN at some steep edges."""
        config = self.config
        depth = clean_m + rng.standard_normal(clean_m.shape, dtype=np.float32) * np.float32(config.depth_noise_std_m)
        if config.edge_dropout and config.edge_dropout_probability > 0:
            jump = np.zeros(clean_m.shape, bool)
            jump[:, :-1] |= np.abs(np.diff(clean_m, axis=1)) > config.edge_jump_m
            jump[:-1, :] |= np.abs(np.diff(clean_m, axis=0)) > config.edge_jump_m
            depth[jump & (rng.random(clean_m.shape, dtype=np.float32) < config.edge_dropout_probability)] = np.nan
        if config.dropout_fraction > 0:
            h, w = clean_m.shape
            mean_area = float(np.mean(self._area_by_radius))
            n_blobs = int(round(config.dropout_fraction * h * w / mean_area))
            mask = np.zeros((h, w), np.uint8)
            us = rng.integers(0, w, n_blobs)
            vs = rng.integers(0, h, n_blobs)
            rs = rng.integers(0, config.dropout_blob_radius_max_px + 1, n_blobs)
            for u, v, r in zip(us, vs, rs):
                cv2.circle(mask, (int(u), int(v)), int(r), 1, -1)
            depth[mask > 0] = np.nan
        return depth.astype(np.float32)


def _background_depth(
    origin: np.ndarray, rays: np.ndarray, bin_geometry: BinGeometry, config: FakeConfig | SimConfig
) -> np.ndarray:
    """Ray-cast the empty bin: floor, inner and outer wall faces, rim, and the table around it."""
    ox, oy, oz = origin
    dx, dy, dz = rays[..., 0], rays[..., 1], rays[..., 2]
    x0 = bin_geometry.center_x_m - bin_geometry.size_x_m / 2
    x1 = bin_geometry.center_x_m + bin_geometry.size_x_m / 2
    y0 = bin_geometry.center_y_m - bin_geometry.size_y_m / 2
    y1 = bin_geometry.center_y_m + bin_geometry.size_y_m / 2
    floor = bin_geometry.floor_z_m
    top = floor + bin_geometry.wall_height_m
    th = config.bin_wall_thickness_m
    best = np.full(dx.shape, np.inf)

    def offer(s, valid):
        valid = valid & (s > 0) & np.isfinite(s)
        np.minimum(best, np.where(valid, s, np.inf), out=best)

    with np.errstate(divide="ignore", invalid="ignore"):

        def at(s):
            return ox + s * dx, oy + s * dy, oz + s * dz

        def inside(x, y, m=0.0):
            return (x >= x0 - m) & (x <= x1 + m) & (y >= y0 - m) & (y <= y1 + m)

        s = (floor - oz) / dz
        x, y, _ = at(s)
        offer(s, inside(x, y))
        s = (top - oz) / dz
        x, y, _ = at(s)
        offer(s, inside(x, y, th) & ~inside(x, y))
        s = (config.table_z_m - oz) / dz
        x, y, _ = at(s)
        offer(s, ~inside(x, y, th))
        # wall faces: inner ones seen from inside the bin, outer ones from outside
        for plane, axis, lo_hi, z_lo in (
            (x0, 0, (y0, y1), floor),
            (x1, 0, (y0, y1), floor),
            (y0, 1, (x0, x1), floor),
            (y1, 1, (x0, x1), floor),
            (x0 - th, 0, (y0 - th, y1 + th), config.table_z_m),
            (x1 + th, 0, (y0 - th, y1 + th), config.table_z_m),
            (y0 - th, 1, (x0 - th, x1 + th), config.table_z_m),
            (y1 + th, 1, (x0 - th, x1 + th), config.table_z_m),
        ):
            d_axis = dx if axis == 0 else dy
            o_axis = ox if axis == 0 else oy
            s = (plane - o_axis) / d_axis
            x, y, z = at(s)
            other = y if axis == 0 else x
            offer(s, (other >= lo_hi[0]) & (other <= lo_hi[1]) & (z >= z_lo) & (z <= top))
    return np.where(np.isfinite(best), best, np.nan)
