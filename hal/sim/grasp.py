"""What the closing fingers catch: the segments (and connectors) lying between them.

Caught: a point of the segment's axis lies in the closing region between the fingers, the cable's top is
above the fingertips, the tips are at or below its centre line (plus a tolerance) so the fingers close
under it, and its bottom is within the fingers' reach. A rigid block (connector, clip tab) is clamped by
its flat sides instead: caught when part of it lies between the fingers, the tips reach at least
`block_grip_depth_m` below its top and its bottom is within reach.
"""

from __future__ import annotations

import math

import numpy as np

from core.poses import TcpPose
from hal.geometry import GripperGeometry
from hal.sim.world import SimWorld

_SAMPLE_M = 0.002  # spacing of the points tested along each segment
_GRID = np.linspace(-1.0, 1.0, 7)
_BLOCK_GRID = np.stack(np.meshgrid(_GRID, _GRID, _GRID, indexing="ij"), -1).reshape(-1, 3)  # box, unit half-sizes


def caught_segments(
    world: SimWorld, pose: TcpPose, gripper: GripperGeometry, tolerance_m: float, block_grip_depth_m: float
) -> list[tuple[int, int, float]]:
    """(harness index, segment, width it holds the fingers apart) of every segment the fingers close on."""
    closing = np.array([math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)])
    across = np.array([-closing[1], closing[0]])
    centre = np.array([pose.x_m, pose.y_m])
    tip_z, reach_z = pose.z_m, pose.z_m + gripper.finger_length_m
    caught = []
    for index in world.in_bin_indices():
        h = world.harness(index)
        starts, ends = world.segment_ends(index)
        r = h.radius_m
        for k, (a, b) in enumerate(zip(starts, ends)):
            n = max(2, int(math.ceil(np.linalg.norm(b - a) / _SAMPLE_M)) + 1)
            p = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
            rel = p[:, :2] - centre
            between = (np.abs(rel @ closing) <= gripper.opening_m / 2) & (
                np.abs(rel @ across) <= gripper.finger_width_m / 2
            )
            held = between & (p[:, 2] + r > tip_z) & (tip_z <= p[:, 2] + tolerance_m) & (p[:, 2] - r < reach_z)
            if held.any():
                caught.append((index, k, 2 * r))
        for geom in np.concatenate([h.connector_geoms, h.clip_geoms]):
            width = _block_width(world, int(geom), centre, closing, across, tip_z, reach_z, gripper, block_grip_depth_m)
            if width > 0:
                body = world.model.geom_bodyid[geom]
                k = int(np.nonzero(h.bodies == body)[0][0])
                if not any(c[0] == index and c[1] == k for c in caught):
                    caught.append((index, k, width))
    return caught


def _block_width(world: SimWorld, geom: int, centre, closing, across, tip_z, reach_z, gripper, grip_depth_m) -> float:
    """How far a block (connector or clip) holds the fingers apart, 0 where they do not close on it.

    The block is sampled on a grid through its volume: an edge crossing the fingers counts as well as a
    corner; the part between the fingers must reach `grip_depth_m` above the tips.
    """
    d = world.data
    R = d.geom_xmat[geom].reshape(3, 3)
    points = d.geom_xpos[geom] + (_BLOCK_GRID * world.model.geom_size[geom]) @ R.T
    rel = points[:, :2] - centre
    along = rel @ closing
    inside = (np.abs(along) <= gripper.opening_m / 2) & (np.abs(rel @ across) <= gripper.finger_width_m / 2)
    if not inside.any():
        return 0.0
    z = points[inside, 2]
    if tip_z <= z.max() - grip_depth_m and z.min() < reach_z:
        return float(np.ptp(along[inside]))
    return 0.0
