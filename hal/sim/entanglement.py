"""How much two cables wind around each other: the Gauss linking integral of their segment axes.

For two closed loops it is their linking number, an integer; for open cables (a harness is a tree of open
segments) it is a real number whose magnitude grows with how far one winds through the other: about 1 for a
ring threaded on a long line, near 0 for cables that only lie across each other. Polymer physics uses it to
measure the entanglement of open chains. Each segment pair's term is exact (the solid angle one segment
subtends as seen along the other; Klenin and Langowski 2000), so no sampling is involved.

The integral is signed by the cables' directions, and a harness tree has no one direction: its segments run
outward from the root, so the main line is two chains pointing apart. `harness_linking` therefore sums the
magnitudes over pairs of chains, each chain consistently directed.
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


def chains(parents: list[int]) -> list[list[int]]:
    """Split a tree of segments (each one's parent index, -1 for the root's) into chains: runs of segments
    each hung on the one before, so each chain points one way. Every segment lies in exactly one chain."""
    children: dict[int, list[int]] = {}
    for index, parent in enumerate(parents):
        children.setdefault(parent, []).append(index)
    result = []
    for start in range(len(parents)):
        parent = parents[start]
        if parent >= 0 and children[parent][0] == start:
            continue  # continues its parent's chain
        chain = [start]
        while chain[-1] in children:
            chain.append(children[chain[-1]][0])
        result.append(chain)
    return result


def harness_linking(ends_a: tuple[np.ndarray, np.ndarray], chains_a: list[list[int]],
                    ends_b: tuple[np.ndarray, np.ndarray], chains_b: list[list[int]]) -> float:
    """Sum over chain pairs of |Gauss linking| between two harness trees, given as (starts, ends) of their
    segments and their chains (`chains`)."""
    (sa, ea), (sb, eb) = ends_a, ends_b
    return sum(abs(gauss_linking(sa[a], ea[a], sb[b], eb[b])) for a in chains_a for b in chains_b)
