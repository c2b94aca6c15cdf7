"""Initial poses of the harnesses in a fresh bin: tilted rings packed into the bin, then let fall.

Each harness gets a random yaw and tilt and a plan position that keeps it inside the walls, then the
lowest height at which it overlaps nothing already placed. "Lowest free" rather than "first contact
from above" lets a tilted ring slip through the gaps of the ones below, so the pile starts threaded and
hooked the way a dumped bin is, not as a neat stack (`interleave_probability` sets the mix).
"""

from __future__ import annotations

import math

import numpy as np

from hal.geometry import BinGeometry
from hal.sim.config import SimConfig
from hal.sim.harness import HarnessLayout, blocks, segment_tree
from hal.sim.scene import Placement

_SAMPLE_M = 0.01  # packing resolution along the cables


def pack(
    rng: np.random.Generator,
    layouts: list[HarnessLayout],
    config: SimConfig,
    bin_geometry: BinGeometry,
    interleave_probability: float = 1.0,
) -> list[Placement]:
    placed_points = np.zeros((0, 3))
    placed_radii = np.zeros(0)
    placements = []
    for layout in layouts:
        points, radii = _samples(layout)
        rotation, p = _fitting_rotation(
            rng, points, radii + config.wall_margin_m, config.drop_tilt_max_rad, bin_geometry
        )
        xy = _plan_offset(rng, p, radii + config.wall_margin_m, bin_geometry)
        p[:, :2] += xy
        floor_z = bin_geometry.floor_z_m + config.drop_clearance_m - (p[:, 2] - radii).min()
        interleave = rng.random() < interleave_probability
        z = _free_height(p, radii, placed_points, placed_radii, floor_z, config.drop_clearance_m, interleave)
        z += rng.uniform(0.0, config.drop_gap_m)
        p[:, 2] += z
        placed_points = np.vstack([placed_points, p])
        placed_radii = np.concatenate([placed_radii, radii])
        placements.append(Placement(layout, rotation, np.array([xy[0], xy[1], z])))
    return placements


def _samples(layout: HarnessLayout) -> tuple[np.ndarray, np.ndarray]:
    """Points along the cables every centimetre; connectors and clips count as balls around their boxes."""
    points, radii = [], []
    for line in layout.lines:
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))])
        t = np.linspace(0.0, s[-1], max(2, int(math.ceil(s[-1] / _SAMPLE_M)) + 1))
        points.append(np.column_stack([np.interp(t, s, line[:, k]) for k in range(3)]))
        radii.append(np.full(len(t), layout.radius_m))
    for segment in segment_tree(layout):
        for block in blocks(segment, layout):
            points.append((segment.start + segment.frame @ block.pos)[None])
            radii.append(np.array([float(np.linalg.norm(block.half_size))]))
    return np.concatenate(points), np.concatenate(radii)


def _fitting_rotation(
    rng: np.random.Generator,
    points: np.ndarray,
    margin_m: np.ndarray,
    tilt_max_rad: float,
    b: BinGeometry,
    tries: int = 30,
) -> tuple[np.ndarray, np.ndarray]:
    """A random rotation under which the harness fits between the walls (the tightest of `tries` if none does)."""
    best = None
    room = np.array([b.size_x_m, b.size_y_m])
    for _ in range(tries):
        rotation = _random_rotation(rng, tilt_max_rad)
        p = points @ rotation.T
        extent = (p[:, :2] + margin_m[:, None]).max(axis=0) - (p[:, :2] - margin_m[:, None]).min(axis=0)
        overflow = float(np.maximum(extent - room, 0.0).sum())
        if best is None or overflow < best[0]:
            best = (overflow, rotation, p)
        if overflow == 0.0:
            break
    return best[1], best[2]


def _random_rotation(rng: np.random.Generator, tilt_max_rad: float) -> np.ndarray:
    yaw = rng.uniform(-math.pi, math.pi)
    tilt = rng.uniform(0.0, tilt_max_rad)
    axis_angle = rng.uniform(-math.pi, math.pi)
    axis = np.array([math.cos(axis_angle), math.sin(axis_angle), 0.0])
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    tilt_r = np.eye(3) + math.sin(tilt) * k + (1 - math.cos(tilt)) * k @ k
    c, s = math.cos(yaw), math.sin(yaw)
    return tilt_r @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _plan_offset(rng: np.random.Generator, p: np.ndarray, margin_m: np.ndarray, b: BinGeometry) -> np.ndarray:
    """A plan offset keeping the points (each with its margin) inside the walls where they fit (else centred)."""
    return rng.uniform(*plan_offset_range(p, margin_m, b))


def plan_offset_range(p: np.ndarray, margin_m, b: BinGeometry) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of the plan offsets that keep the points (with a margin each, or one for all) inside the walls;
    on an axis where they do not fit, both are the offset that centres them."""
    margin = np.broadcast_to(np.asarray(margin_m, float), (len(p),))[:, None]
    centre = np.array([b.center_x_m, b.center_y_m])
    half = np.array([b.size_x_m, b.size_y_m]) / 2
    low = (p[:, :2] - margin).min(axis=0)
    high = (p[:, :2] + margin).max(axis=0)
    lo, hi = centre - half - low, centre + half - high
    mid = (lo + hi) / 2
    return np.minimum(lo, mid), np.maximum(hi, mid)


def _free_height(
    p: np.ndarray, r: np.ndarray, q: np.ndarray, rq: np.ndarray, floor_z: float, clearance_m: float, interleave: bool
) -> float:
    """Height to add to `p` so that it keeps `clearance_m` from every point of `q` and stays above the floor.

    Each pair of points closer in plan than their radii plus clearance forbids an open interval of
    heights; the answer is the lowest allowed height (interleave) or the top of the highest interval.
    """
    if not len(q):
        return floor_z
    reach = r[:, None] + rq[None, :] + clearance_m
    d2 = ((p[:, None, :2] - q[None, :, :2]) ** 2).sum(axis=-1)
    i, j = np.nonzero(d2 < reach**2)
    if not len(i):
        return floor_z
    half = np.sqrt(reach[i, j] ** 2 - d2[i, j])
    centre = q[j, 2] - p[i, 2]
    lo, hi = centre - half, centre + half
    if not interleave:
        return max(floor_z, float(hi.max()))
    order = np.argsort(lo)
    z = floor_z
    for a, b in zip(lo[order], hi[order]):
        if a >= z:
            break  # every later interval starts above z too: z is free
        z = max(z, b)
    return float(z)
