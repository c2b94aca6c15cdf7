"""The woven fresh bin (`backend.sim.drop_packing = "weave"`): a flat mat whose crossings go over and under."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from core.observation import CameraModel
from hal.geometry import BinGeometry, GripperGeometry
from hal.sim import SimConfig, build_sim_backend
from hal.sim.delivery import share_outside_bin
from hal.sim.harness import make_layout
from hal.sim.weave import weave

BIN = BinGeometry(center_x_m=0.525, center_y_m=0.065)
CONFIG = SimConfig(drop_packing="weave")


def woven(n: int, seed: int):
    rng = np.random.default_rng(seed)
    layouts = [make_layout(rng, CONFIG) for _ in range(n)]
    return layouts, weave(rng, layouts, CONFIG, BIN)


def cable_points(placement, step_m=0.005) -> np.ndarray:
    """Points every few mm along every cable of a placed harness, cell frame."""
    out = []
    for line in placement.layout.lines:
        world = line @ placement.rotation.T + placement.offset_m
        for a, b in zip(world[:-1], world[1:]):
            n = max(2, int(np.ceil(np.linalg.norm(b - a) / step_m)) + 1)
            out.append(a + np.linspace(0.0, 1.0, n)[:, None] * (b - a))
    return np.concatenate(out)


@pytest.fixture(scope="module")
def mat():
    return woven(12, seed=3)


def test_a_woven_bin_is_deterministic_for_a_seed():
    _, a = woven(6, seed=1)
    _, b = woven(6, seed=1)
    _, c = woven(6, seed=2)
    for p, q in zip(a, b):
        np.testing.assert_array_equal(p.offset_m, q.offset_m)
        for line_p, line_q in zip(p.layout.lines, q.layout.lines):
            np.testing.assert_array_equal(line_p, line_q)
    assert not np.allclose(a[0].offset_m, c[0].offset_m)


def test_woven_cables_keep_their_length_and_lie_inside_the_walls_above_the_floor(mat):
    layouts, placements = mat
    x0, x1, y0, y1 = BIN.interior_xy(0.0)
    ratios = [p.layout.cable_length_m / layout.cable_length_m for layout, p in zip(layouts, placements)]
    assert np.mean(ratios) == pytest.approx(1.0, abs=0.01)  # the rises over crossings are paid for in plan
    assert max(abs(r - 1.0) for r in ratios) < 0.05
    for layout, placement in zip(layouts, placements):
        points = cable_points(placement)
        assert points[:, 0].min() > x0 and points[:, 0].max() < x1
        assert points[:, 1].min() > y0 and points[:, 1].max() < y1
        assert points[:, 2].min() >= BIN.floor_z_m + layout.radius_m + CONFIG.drop_clearance_m - 1e-9


def test_no_two_harnesses_start_inside_each_other_and_crossings_go_both_ways(mat):
    layouts, placements = mat
    points = [cable_points(p) for p in placements]
    both_ways = 0
    for a, b in itertools.combinations(range(len(placements)), 2):
        gap = layouts[a].radius_m + layouts[b].radius_m + CONFIG.drop_clearance_m
        d = np.linalg.norm(points[a][:, None, :] - points[b][None, :, :], axis=-1)
        assert d.min() >= gap - 1e-4, f"harnesses {a} and {b} overlap at the start"
        plan = np.linalg.norm(points[a][:, None, :2] - points[b][None, :, :2], axis=-1)
        i, j = np.nonzero(plan < 0.5 * gap)  # one right above the other
        above = points[a][i, 2] > points[b][j, 2]
        both_ways += bool(above.any() and (~above).any())
    # woven: some pair lies over and under each other at different crossings (a stack never does)
    assert both_ways >= 3


def test_a_woven_bin_settles_inside_the_walls_at_rest():
    backend = build_sim_backend(
        CONFIG, CameraModel.looking_down(400, 440, 909.0, (0.525, 0.065, 1.0)), BIN, GripperGeometry(), 6, 0
    )
    world = backend.world
    assert world.max_speed_m_s() < CONFIG.settle_speed_m_s
    for i in range(len(world.harnesses)):
        starts, ends = world.segment_ends(i)
        assert share_outside_bin(world, i) == 0.0
        assert np.vstack([starts, ends])[:, 2].min() > -0.002


def test_a_bad_packing_is_refused_with_the_choices():
    with pytest.raises(ValueError, match="drop_packing.*interleave, weave"):
        SimConfig(drop_packing="stack")
