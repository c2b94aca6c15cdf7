"""Hand-built harness layouts, placed as given (no packing): scenes for tests and demonstrations.

Points are in the cell frame already; place them with `Placement(layout, np.eye(3), np.zeros(3))`.
"""

from __future__ import annotations

import math

import numpy as np

from hal.fake.harness import ConnectorSpec
from hal.sim.harness import HarnessLayout
from hal.sim.scene import Placement

CONNECTOR_M = (0.020, 0.015, 0.012)


def polyline_layout(
    points: np.ndarray, radius_m: float = 0.0045, step_m: float = 0.04, connectors: bool = True
) -> HarnessLayout:
    """A harness without branches along `points` (resampled to `step_m`), connectors at both ends."""
    points = np.asarray(points, float)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    n = max(3, int(round(s[-1] / step_m)) + 1)
    t = np.linspace(0.0, s[-1], n)
    line = np.column_stack([np.interp(t, s, points[:, k]) for k in range(3)])
    specs = (ConnectorSpec(0, True, CONNECTOR_M), ConnectorSpec(0, False, CONNECTOR_M)) if connectors else ()
    return HarnessLayout((line,), (), specs, radius_m)


def straight(start_m, end_m, radius_m: float = 0.0045, **kw) -> HarnessLayout:
    return polyline_layout(np.array([start_m, end_m], float), radius_m, **kw)


def ring(
    centre_m,
    radius_ring_m: float,
    turns: float = 0.9,
    start_rad: float = 0.0,
    plane: str = "xy",
    radius_m: float = 0.0045,
    arch_m: float = 0.0,
    arch_at_rad: float = 0.0,
    arch_width_rad: float = 0.7,
    **kw,
) -> HarnessLayout:
    """A ring of `turns` full turns from angle `start_rad` around `centre_m` (x, y, z), lying in the xy plane
    (optionally rising by `arch_m` around angle `arch_at_rad`, to pass over something) or standing in the xz
    plane. Over a full turn the ends overlap (the harness's self-contacts are off)."""
    phi = start_rad + np.linspace(0.0, 2 * math.pi * turns, 200)
    c, s = radius_ring_m * np.cos(phi), radius_ring_m * np.sin(phi)
    off = (phi - arch_at_rad + math.pi) % (2 * math.pi) - math.pi
    lift = arch_m * np.exp(-((off / arch_width_rad) ** 2))
    offsets = np.column_stack([c, s, lift]) if plane == "xy" else np.column_stack([c, np.zeros_like(phi), s])
    return polyline_layout(np.asarray(centre_m, float) + offsets, radius_m, **kw)


def as_placements(*layouts: HarnessLayout) -> list[Placement]:
    return [Placement(layout, np.eye(3), np.zeros(3)) for layout in layouts]
