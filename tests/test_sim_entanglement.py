"""The Gauss linking integral of segment sets, and its chain-wise sum over harness trees."""

from __future__ import annotations

import numpy as np
import pytest

from hal.sim.entanglement import chains, gauss_linking, harness_linking


def closed(points):
    points = np.asarray(points, float)
    return points, np.roll(points, -1, axis=0)


def open_line(points):
    points = np.asarray(points, float)
    return points[:-1], points[1:]


ANGLES = np.linspace(0.0, 2 * np.pi, 41)[:-1]
RING = np.column_stack([np.cos(ANGLES), np.sin(ANGLES), 0 * ANGLES])


def test_two_linked_rings_link_once_and_two_rings_apart_not_at_all():
    linked = RING[:, [0, 2, 1]] + (1.0, 0.0, 0.0)  # in the xz plane, through the first ring
    assert abs(gauss_linking(*closed(RING), *closed(linked))) == pytest.approx(1.0, abs=1e-6)
    assert gauss_linking(*closed(RING), *closed(RING + (3.0, 0.0, 0.0))) == pytest.approx(0.0, abs=1e-9)


def test_a_ring_threaded_on_a_long_line_winds_about_once():
    line = np.column_stack([np.zeros(401), np.zeros(401), np.linspace(-20.0, 20.0, 401)])
    assert abs(gauss_linking(*closed(RING), *open_line(line))) == pytest.approx(1.0, abs=0.01)


def test_two_cables_lying_across_each_other_wind_under_half_a_turn():
    steps = np.linspace(-0.125, 0.125, 6)
    under = np.column_stack([steps, 0 * steps, 0 * steps])
    over = np.column_stack([0 * steps, steps, 0 * steps + 0.009])
    value = abs(gauss_linking(*open_line(under), *open_line(over)))
    assert 0.4 < value < 0.5  # two infinite skew lines give exactly one half
    # and reversing one cable flips the sign only
    assert gauss_linking(*open_line(under[::-1]), *open_line(over)) == pytest.approx(
        -gauss_linking(*open_line(under), *open_line(over)))


def test_a_tree_splits_into_chains_that_each_run_one_way():
    # root siblings 0 and 3 run apart; 6 branches off segment 1, whose chain goes on to 2
    assert chains([-1, 0, 1, -1, 3, 4, 1, 6]) == [[0, 1, 2], [3, 4, 5], [6, 7]]


def test_a_line_crossed_at_a_tree_root_still_counts_the_crossing():
    # a main line built as two chains running apart from its middle, as a harness tree is: their signed
    # terms cancel, the chain-wise magnitudes do not
    steps = np.linspace(0.0, 0.125, 4)
    halves = [np.column_stack([0 * steps, s * steps, 0 * steps + 0.009]) for s in (1.0, -1.0)]
    starts = np.concatenate([h[:-1] for h in halves])
    ends = np.concatenate([h[1:] for h in halves])
    under = open_line(np.column_stack([np.linspace(-0.125, 0.125, 6), np.zeros(6), np.zeros(6)]))
    assert gauss_linking(*under, starts, ends) == pytest.approx(0.0, abs=1e-9)
    tree = chains([-1, 0, 1, -1, 3, 4])
    assert 0.4 < harness_linking(under, [[0, 1, 2, 3, 4]], (starts, ends), tree) < 0.5
