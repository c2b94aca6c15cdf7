"""The shuffle of a reloaded bin: a rod's path that stirs the settled pile near the floor.

The paper's operators reload the bin and shuffle the harnesses by hand before each randomized pick; rings
that only fell onto each other lie looser than a shuffled heap. The rod enters over one side of a circle
about the bin centre, goes down to near the floor, circles `shuffle_turns` times and leaves straight up.
"""

from __future__ import annotations

import math

import numpy as np

from hal.geometry import BinGeometry
from hal.sim.config import SimConfig


def stir_path(config: SimConfig, b: BinGeometry) -> np.ndarray:
    """(K, 3) rod-tip positions, one per physics step, at `shuffle_speed_m_s` along the path."""
    radius = config.shuffle_circle_share * min(b.size_x_m, b.size_y_m)
    cx, cy = b.center_x_m, b.center_y_m
    above = b.floor_z_m + b.wall_height_m + 0.05
    low = b.floor_z_m + config.shuffle_tip_height_m
    angles = np.linspace(0.0, 2 * math.pi * config.shuffle_turns, max(2, int(64 * config.shuffle_turns)))
    circle = np.column_stack([cx + radius * np.cos(angles), cy + radius * np.sin(angles), np.full(len(angles), low)])
    corners = np.vstack([[cx + radius, cy, above], circle, [circle[-1, 0], circle[-1, 1], above]])
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(corners, axis=0), axis=1))])
    step_m = config.shuffle_speed_m_s * config.timestep_s
    s = np.arange(0.0, arc[-1] + step_m, step_m).clip(max=arc[-1])
    return np.column_stack([np.interp(s, arc, corners[:, k]) for k in range(3)])
