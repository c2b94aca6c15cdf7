"""How much two cables wind around each other: the Gauss linking integral of their segment axes.

For two closed loops it is their linking number, an integer; for open cables (a harness is a tree of open
segments) it is a real number whose magnitude grows with how far one winds about the other: near 0 for
cables apart, about one half for two that lie across each other, about 1 for a ring threaded on a long line.
Polymer physics uses it to measure the entanglement of open chains. Each segment pair's term is exact (the
solid angle one segment subtends as seen along the other; Klenin and Langowski 2000), so no sampling is
involved.

The integral is signed by the cables' directions, and a harness tree's segments run outward from its root, so
its main line is two halves pointing apart. `harness_lines` therefore rebuilds the harness's lines (the main
line end to end, each branch from its junction out), and `harness_linking` sums the magnitudes over pairs of
lines: a line direction does not change a magnitude.
"""

from __future__ import annotations

import numpy as np


def gauss_linking(starts_a: np.ndarray, ends_a: np.ndarray, starts_b: np.ndarray, ends_b: np.ndarray) -> float:
    """Gauss linking integral between segment sets A and B, each given as (N, 3) starts and ends in metres."""
    p1, p2 = np.asarray(starts_a, float)[:, None], np.asarray(ends_a, float)[:, None]
    p3, p4 = np.asarray(starts_b, float)[None], np.asarray(ends_b, float)[None]
    r13, r14, r23, r24 = p3 - p1, p4 - p1, p3 - p2, p4 - p2
    normals = [np.cross(r13, r14), np.cross(r14, r24), np.cross(r24, r23), np.cross(r23, r13)]
    lengths = [np.linalg.norm(n, axis=-1, keepdims=True) for n in normals]
    # a zero normal: the two segments are coplanar there, and that pair adds nothing
    degenerate = np.any(np.concatenate(lengths, axis=-1) < 1e-15, axis=-1)
    units = [n / np.where(length < 1e-15, 1.0, length) for n, length in zip(normals, lengths)]
    angle = sum(np.arcsin(np.clip(np.sum(units[k] * units[(k + 1) % 4], axis=-1), -1.0, 1.0)) for k in range(4))
    sign = np.sign(np.sum(np.cross(p4 - p3, p2 - p1) * r13, axis=-1))
    return float(np.sum(np.where(degenerate, 0.0, angle * sign)) / (4 * np.pi))


Line = tuple[np.ndarray, np.ndarray]  # segment indices in order along the line, and whether each runs backwards


def harness_lines(main_points: np.ndarray, branches: list[np.ndarray], segment_ends: list[tuple]) -> list[Line]:
    """The lines of a harness tree from its layout (the main line's points, each branch's points from its junction)
    and its segments' rest (start, end): the main line end to end, then each branch outward."""

    def point_index(points, p):
        hits = np.flatnonzero(np.linalg.norm(points - p, axis=1) < 1e-9)
        return int(hits[0]) if len(hits) else None

    main_steps, branch_segments = {}, [[] for _ in branches]
    for k, (start, end) in enumerate(segment_ends):
        i, j = point_index(main_points, start), point_index(main_points, end)
        if i is not None and j is not None and abs(i - j) == 1:
            main_steps[min(i, j)] = (k, j < i)
            continue
        for b, points in enumerate(branches):
            position = point_index(points[1:], end)
            if position is not None:
                branch_segments[b].append((position, k))
                break
    lines = [
        (
            np.array([main_steps[i][0] for i in sorted(main_steps)], int),
            np.array([main_steps[i][1] for i in sorted(main_steps)], bool),
        )
    ]
    for found in branch_segments:
        if found:
            order = [k for _, k in sorted(found)]
            lines.append((np.array(order, int), np.zeros(len(order), bool)))
    return lines


def _directed(ends: tuple[np.ndarray, np.ndarray], line: Line) -> tuple[np.ndarray, np.ndarray]:
    (starts, stops), (indices, backwards) = ends, line
    s, e = starts[indices], stops[indices]
    return np.where(backwards[:, None], e, s), np.where(backwards[:, None], s, e)


def harness_linking(
    ends_a: tuple[np.ndarray, np.ndarray],
    lines_a: list[Line],
    ends_b: tuple[np.ndarray, np.ndarray],
    lines_b: list[Line],
) -> float:
    """Sum over line pairs of |Gauss linking| between two harness trees, given as (starts, ends) of their
    segments now and their lines (`harness_lines`)."""
    return sum(abs(gauss_linking(*_directed(ends_a, a), *_directed(ends_b, b))) for a in lines_a for b in lines_b)
