"""What the closing fingers catch: the segments (and connectors) lying between them, as the fake decides it.

Caught: a point of the segment's axis (or a connector block) lies in the closing region between the
fingers, the cable's top is above the fingertips, and the tips are at or below its centre line (plus a
tolerance) so the fingers close under it, and its bottom is within the fingers' reach.
"""

from __future__ import annotations

import math

import numpy as np

from hal.geometry import GripperGeometry
from hal.sim.world import SimWorld
from hal.types import TcpPose

_SAMPLE_M = 0.002  # spacing of the points tested along each segment


def caught_segments(world: SimWorld, pose: TcpPose, gripper: GripperGeometry,
                    tolerance_m: float) -> list[tuple[int, int, float]]:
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
            between = ((np.abs(rel @ closing) <= gripper.opening_m / 2)
                       & (np.abs(rel @ across) <= gripper.finger_width_m / 2))
            held = between & (p[:, 2] + r > tip_z) & (tip_z <= p[:, 2] + tolerance_m) & (p[:, 2] - r < reach_z)
            if held.any():
                caught.append((index, k, 2 * r))
        for geom in np.concatenate([h.connector_geoms, h.clip_geoms]):
            width = _connector_width(world, int(geom), centre, closing, across, tip_z, reach_z, gripper, tolerance_m)
            if width > 0:
                body = world.model.geom_bodyid[geom]
                k = int(np.nonzero(h.bodies == body)[0][0])
                if not any(c[0] == index and c[1] == k for c in caught):
                    caught.append((index, k, width))
    return caught


def _connector_width(world: SimWorld, geom: int, centre, closing, across, tip_z, reach_z, gripper,
                     tolerance_m) -> float:
    """How far a block (connector or clip) holds the fingers apart, 0 where they do not close on it."""
    d = world.data
    R = d.geom_xmat[geom].reshape(3, 3)
    half = world.model.geom_size[geom]
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    corners = d.geom_xpos[geom] + (signs * half) @ R.T
    points = np.vstack([corners, d.geom_xpos[geom][None]])
    rel = points[:, :2] - centre
    inside = (np.abs(rel @ closing) <= gripper.opening_m / 2) & (np.abs(rel @ across) <= gripper.finger_width_m / 2)
    z_top, z_bottom, z_mid = corners[:, 2].max(), corners[:, 2].min(), d.geom_xpos[geom][2]
    if inside.any() and z_top > tip_z and tip_z <= z_mid + tolerance_m and z_bottom < reach_z:
        return float(np.ptp(corners[:, :2] @ closing))
    return 0.0
