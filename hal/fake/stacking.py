"""Stacking: harnesses dropped one after another each come to rest on what is already in the bin.

A height field of the bin (top surface of everything laid so far) is the support: every cable point rests
on the highest thing under its footprint, then the cable is draped (it bridges over what it crosses
instead of following it point by point) without sinking into anything. Long lines are laid in pieces
so that a ring whose ends overlap lies on itself.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from hal.fake.config import FakeConfig
from hal.fake.harness import Connector, Harness, place
from hal.geometry import BinGeometry

_SHIFT = 3  # sub-cell precision of cv2 drawing (fixed point, 1/8 cell)


class SupportMap:
    """Height of the top surface over the bin floor, on a regular grid (rows along y, columns along x)."""

    def __init__(self, bin_geometry: BinGeometry, resolution_m: float):
        self.resolution_m = resolution_m
        self.origin_xy = np.array(
            [bin_geometry.center_x_m - bin_geometry.size_x_m / 2, bin_geometry.center_y_m - bin_geometry.size_y_m / 2]
        )
        nx = int(math.ceil(bin_geometry.size_x_m / resolution_m))
        ny = int(math.ceil(bin_geometry.size_y_m / resolution_m))
        self.floor_z_m = bin_geometry.floor_z_m
        self.height = np.full((ny, nx), bin_geometry.floor_z_m, np.float32)

    def _cells(self, xy: np.ndarray) -> np.ndarray:
        return (np.asarray(xy) - self.origin_xy) / self.resolution_m

    def _fixed(self, xy: np.ndarray) -> np.ndarray:
        return np.round(self._cells(xy) * (1 << _SHIFT)).astype(np.int32)

    def _radius_cells(self, radius_m: float) -> int:
        return max(1, int(round(radius_m / self.resolution_m)))

    def support_along(self, xy: np.ndarray, radius_m: float, height: np.ndarray | None = None) -> np.ndarray:
        """Highest surface under a disc of `radius_m` around each point (of `height`, default the current one)."""
        r = self._radius_cells(radius_m)
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        top = cv2.dilate(self.height if height is None else height, kernel)
        cells = np.round(self._cells(xy)).astype(int)
        cols = np.clip(cells[:, 0], 0, top.shape[1] - 1)
        rows = np.clip(cells[:, 1], 0, top.shape[0] - 1)
        return top[rows, cols].astype(float)

    def support_under(self, polygon_xy: np.ndarray) -> float:
        """Highest surface under a convex footprint."""
        cells = self._cells(polygon_xy)
        lo = np.clip(np.floor(cells.min(axis=0)).astype(int) - 1, 0, None)
        hi = np.minimum(np.ceil(cells.max(axis=0)).astype(int) + 2, self.height.shape[::-1])
        if np.any(hi <= lo):
            return self.floor_z_m
        mask = np.zeros((hi[1] - lo[1], hi[0] - lo[0]), np.uint8)
        cv2.fillConvexPoly(mask, np.round((cells - lo) * (1 << _SHIFT)).astype(np.int32), 1, cv2.LINE_8, _SHIFT)
        window = self.height[lo[1] : hi[1], lo[0] : hi[0]]
        return float(window[mask > 0].max()) if mask.any() else self.floor_z_m

    def add_cable(self, line: np.ndarray, radius_m: float) -> None:
        # overwriting is right: a cable laid here rests on everything under its footprint, so is higher
        thickness = 2 * self._radius_cells(radius_m) + 1
        fixed = self._fixed(line[:, :2])
        tops = np.maximum(line[:-1, 2], line[1:, 2]) + radius_m
        for a, b, top in zip(fixed[:-1], fixed[1:], tops):
            cv2.line(
                self.height, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])), float(top), thickness, cv2.LINE_8, _SHIFT
            )

    def add_connector(self, connector: Connector) -> None:
        cv2.fillConvexPoly(
            self.height, self._fixed(connector.footprint_xy()), float(connector.z_top_m), cv2.LINE_8, _SHIFT
        )


def settle(harnesses: list[Harness], bin_geometry: BinGeometry, config: FakeConfig) -> SupportMap:
    """Lay every harness, in drop order, onto the empty bin; fills their z. Returns the final height field."""
    support = SupportMap(bin_geometry, config.support_resolution_m)
    for harness in sorted(harnesses, key=lambda h: h.drop_rank):
        lay(harness, support, bin_geometry, config)
    return support


def lay(harness: Harness, support: SupportMap, bin_geometry: BinGeometry, config: FakeConfig) -> None:
    lines_xy, connectors = place(harness.shape, *harness.pose_xy_yaw, bin_geometry, config)
    radius = harness.radius_m
    main = lines_xy[0]
    middle = len(main) // 2
    # pieces in laying order: (line index, first point, last point + 1)
    pieces = [(0, 0, middle + 1), (0, middle, len(main))] + [(i, 0, len(line)) for i, line in enumerate(lines_xy) if i]
    lines_z = [np.zeros(len(line)) for line in lines_xy]
    ends = {(spec.line_index, spec.at_start): (spec, conn) for spec, conn in zip(harness.shape.connectors, connectors)}
    laid_connectors: list[Connector] = []
    before = support.height.copy()
    n_join = max(1, int(round(config.join_length_m / config.segment_length_m)))
    for line_index, start, stop in pieces:
        xy = lines_xy[line_index][start:stop]
        z_raw = support.support_along(xy, radius) + radius
        if start > 0 or line_index > 0:
            # a piece starting where an earlier piece of this harness runs does not lie on that piece
            z_raw[:n_join] = support.support_along(xy[:n_join], radius, before) + radius
        # connectors ending this piece rest on what is below them; the cable end rises into them
        for at_start in (True, False):
            is_line_end = (start == 0) if at_start else (stop == len(lines_xy[line_index]))
            key = (line_index, at_start)
            if not is_line_end or key not in ends:
                continue
            spec, connector = ends.pop(key)
            connector.z_bottom_m = support.support_under(connector.footprint_xy())
            n_in = max(1, int(round(spec.size_m[0] / config.segment_length_m)))
            sl = slice(0, n_in) if at_start else slice(len(xy) - n_in, len(xy))
            z_raw[sl] = np.maximum(z_raw[sl], connector.z_bottom_m + spec.size_m[2] / 2)
            laid_connectors.append(connector)
        z = drape(z_raw, config)
        lines_z[line_index][start:stop] = z
        support.add_cable(np.column_stack([xy, z]), radius)
    for connector in laid_connectors:
        support.add_connector(connector)
    harness.lines = [np.column_stack([xy, z]) for xy, z in zip(lines_xy, lines_z)]
    harness.connectors = connectors


def drape(z_raw: np.ndarray, config: FakeConfig) -> np.ndarray:
    """A stiff cable bridges over bumps: a running max, smoothed, never below the support."""
    half = max(1, int(round(config.drape_smoothing_m / 2 / config.segment_length_m)))
    padded = np.pad(z_raw, half, mode="edge")
    windows = np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1)
    plateau = windows.max(axis=1)
    sigma = max(1.0, half)
    taps = np.arange(-3 * half, 3 * half + 1)
    kernel = np.exp(-0.5 * (taps / sigma) ** 2)
    kernel /= kernel.sum()
    smooth = np.convolve(np.pad(plateau, 3 * half, mode="edge"), kernel, mode="valid")
    return np.maximum(z_raw, smooth)
