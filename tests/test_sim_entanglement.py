"""The Gauss linking integral of segment sets, and its line-wise sum over harness trees."""

from __future__ import annotations

import numpy as np
import pytest

from hal.sim.entanglement import gauss_linking, harness_lines, harness_linking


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
        -gauss_linking(*open_line(under), *open_line(over))
    )


def test_a_tree_is_rebuilt_into_its_main_line_end_to_end_and_its_branch_outward():
    main = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]])
    branch = np.array([[1.0, 0, 0], [1, 1, 0], [1, 2, 0]])
    # rooted at main point 1, as `segment_tree` roots a harness at its junction: 1->2, 2->3, 1->0, then the branch
    segments = [
        (main[1], main[2]),
        (main[2], main[3]),
        (main[1], main[0]),
        (branch[0], branch[1]),
        (branch[1], branch[2]),
    ]
    lines = harness_lines(main, [branch], segments)
    assert [list(indices) for indices, _ in lines] == [[2, 0, 1], [3, 4]]
    assert [list(backwards) for _, backwards in lines] == [[True, False, False], [False, False]]


def test_a_line_crossed_at_a_tree_root_counts_the_crossing_once():
    # a main line rooted at its middle runs as two halves pointing apart; rebuilt end to end it crosses once
    points = np.column_stack([np.zeros(7), np.linspace(-0.125, 0.125, 7), np.full(7, 0.009)])
    segments = [(points[3 + k], points[4 + k]) for k in range(3)] + [(points[3 - k], points[2 - k]) for k in range(3)]
    starts, ends = np.array([s for s, _ in segments]), np.array([e for _, e in segments])
    under = open_line(np.column_stack([np.linspace(-0.125, 0.125, 6), np.zeros(6), np.zeros(6)]))
    assert gauss_linking(*under, starts, ends) == pytest.approx(0.0, abs=1e-9)  # the halves cancel when signed
    line = [(np.arange(5), np.zeros(5, bool))]
    value = harness_linking(under, line, (starts, ends), harness_lines(points, [], segments))
    assert value == pytest.approx(abs(gauss_linking(*under, *open_line(points))))
    assert 0.4 < value < 0.5
