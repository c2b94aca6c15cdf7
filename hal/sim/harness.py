"""Harness rest shapes and the tree of capsule segments each becomes.

The plan view of a harness (a loose ring of main line, one or two branches, connector blocks at the ends)
comes from the fake cell's `make_shape`, so both cells lay out the same harnesses; here it gains height
(a coil rises a little per turn) and is cut into segments of about `segment_length_m`, ordered as a tree
rooted at the first junction: the root segment carries the free joint, every other one hangs on a ball
joint at its start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hal.fake.config import FakeConfig
from hal.fake.harness import ConnectorSpec, make_shape
from hal.sim.config import SimConfig


@dataclass(frozen=True)
class HarnessLayout:
    """A harness's rest shape in its own frame (centred, z up): polylines and where the branches start."""

    lines: tuple[np.ndarray, ...]  # (N, 3) each; line 0 is the main line
    branch_starts: tuple[int, ...]  # for lines[1:]: the main-line point each starts from
    connectors: tuple[ConnectorSpec, ...]
    radius_m: float
    clips: tuple[tuple[int, float], ...] = ()  # (main-line point, side +-1): a clip tab on the segment leaving it
    clip_size_m: tuple[float, float, float] = (0.012, 0.012, 0.008)
    clip_head_size_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # zeros: no head
    connector_latch_size_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # zeros: no latch

    @property
    def cable_length_m(self) -> float:
        return float(sum(np.linalg.norm(np.diff(line, axis=0), axis=1).sum() for line in self.lines))

    def points(self) -> np.ndarray:
        return np.concatenate(self.lines)


@dataclass(frozen=True)
class Segment:
    """One capsule of the tree: from `start` to `end` (harness frame), hung on `parent` (-1: the root).

    `at_parent_end` says whether it hangs on the parent's end or, for the root's siblings, its start.
    """

    index: int
    parent: int
    start: np.ndarray
    end: np.ndarray
    at_parent_end: bool
    connector: ConnectorSpec | None  # the connector block at this segment's end, if it ends the harness
    frame: np.ndarray  # (3, 3) rest orientation in the harness frame: x along the segment
    clip_side: float = 0.0  # +-1: a clip tab sticks out to this side (segment y) at its middle; 0: none

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(self.end - self.start))


CONNECTOR_BLOCKS = ("k", "l")  # `Block` names that belong to a connector: the housing and its latch


@dataclass(frozen=True)
class Block:
    """A rigid box on a segment (connector or clip), in the segment's frame."""

    name: str  # "k" connector, "l" its latch, "p" clip tab, "q" the tab's head
    pos: np.ndarray
    half_size: np.ndarray


def blocks(segment: Segment, layout: HarnessLayout) -> list[Block]:
    """The connector at the segment's end (the cable runs a little way into it) and its clip tab (with its
    head, if clips have one), if any."""
    out = []
    if segment.connector is not None:
        size = np.asarray(segment.connector.size_m, float)
        centre = segment.length_m + 0.2 * size[0]
        out.append(Block("k", np.array([centre, 0.0, 0.0]), size / 2))
        latch = np.asarray(layout.connector_latch_size_m, float)
        if latch.all():  # on the top face, flush with the far end
            out.append(
                Block("l", np.array([centre + (size[0] - latch[0]) / 2, 0.0, (size[2] + latch[2]) / 2]), latch / 2)
            )
    if segment.clip_side:
        size = np.asarray(layout.clip_size_m, float)
        offset = layout.radius_m + 0.3 * size[1]  # mostly outside the cable, a tab to one side
        out.append(Block("p", np.array([segment.length_m / 2, segment.clip_side * offset, 0.0]), size / 2))
        head = np.asarray(layout.clip_head_size_m, float)
        if head.all():
            head_offset = offset + size[1] / 2 + head[1] / 2
            out.append(Block("q", np.array([segment.length_m / 2, segment.clip_side * head_offset, 0.0]), head / 2))
    return out


def make_layout(rng: np.random.Generator, config: SimConfig) -> HarnessLayout:
    kind = config.kind
    plan_config = FakeConfig(
        harness_length_m=kind.length_m,
        cable_radius_min_m=config.cable_radius_min_m,
        cable_radius_max_m=config.cable_radius_max_m,
        branches_min=kind.branches_min,
        branches_max=kind.branches_max,
        branch_length_min_m=config.branch_length_min_m,
        branch_length_max_m=config.branch_length_max_m,
        connector_size_m=config.connector_size_m,
        loop_diameter_min_m=kind.loop_diameter_min_m,
        loop_diameter_max_m=kind.loop_diameter_max_m,
        loop_ellipticity_max=config.loop_ellipticity_max,
        loop_spiral_max=config.loop_spiral_max,
        segment_length_m=config.segment_length_m,
    )
    shape = make_shape(rng, plan_config)
    main_xy = shape.lines_xy[0]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(main_xy, axis=0), axis=1))])
    turn_m = math.pi * 2 * float(np.mean(np.linalg.norm(main_xy - main_xy.mean(axis=0), axis=1)))
    pitch = rng.uniform(-config.loop_pitch_max_m, config.loop_pitch_max_m)
    # not flat: the coil rises per turn and waves up and down, arching over whatever lies under it
    waves = rng.uniform(1.5, 3.0) * s[-1] / max(turn_m, 1e-6)
    phase = rng.uniform(0, 2 * math.pi)
    wave = rng.uniform(0.0, config.loop_wave_max_m) * np.sin(2 * math.pi * waves * s / s[-1] + phase)
    z = pitch * s / max(turn_m, 1e-6) + wave
    # the plan shrinks a little so that the main line keeps its length with the rises and waves
    plan_scale = 1.0
    for _ in range(3):
        length = np.linalg.norm(np.diff(np.column_stack([main_xy * plan_scale, z]), axis=0), axis=1).sum()
        plan_scale *= kind.length_m / length
    main = np.column_stack([main_xy * plan_scale, z])
    lines, starts = [main], []
    for branch_xy in shape.lines_xy[1:]:
        i = int(np.argmin(np.linalg.norm(main_xy - branch_xy[0], axis=1)))
        branch = np.column_stack([main[i, :2] + (branch_xy - branch_xy[0]), np.full(len(branch_xy), main[i, 2])])
        branch[0] = main[i]  # the branch starts exactly on its junction point
        lines.append(branch)
        starts.append(i)
    centre = np.concatenate(lines).mean(axis=0)
    # clips on the main line, away from its ends and junctions
    free = [i for i in range(2, len(main) - 3) if all(abs(i - j) > 1 for j in starts)]
    chosen = rng.choice(free, size=min(config.clips_per_harness, len(free)), replace=False) if free else []
    clips = tuple((int(i), float(rng.choice([-1.0, 1.0]))) for i in sorted(chosen))
    return HarnessLayout(
        tuple(line - centre for line in lines),
        tuple(starts),
        shape.connectors,
        shape.radius_m,
        clips,
        config.clip_size_m,
        config.clip_head_size_m,
        config.connector_latch_size_m,
    )


def segment_tree(layout: HarnessLayout) -> list[Segment]:
    """The layout's segments, parents before children, rooted at the first junction (or mid main line)."""
    main = layout.lines[0]
    # graph nodes: main points keep their index; branch points (but their first) are appended
    nodes = [p for p in main]
    adjacency: dict[int, list[int]] = {i: [] for i in range(len(main))}
    leaf_connector: dict[int, ConnectorSpec] = {}

    def link(a, b):
        adjacency[a].append(b)
        adjacency[b].append(a)

    for i in range(len(main) - 1):
        link(i, i + 1)
    line_ends = {0: (0, len(main) - 1)}
    for k, (branch, start) in enumerate(zip(layout.lines[1:], layout.branch_starts), start=1):
        previous = start
        for p in branch[1:]:
            nodes.append(p)
            node = len(nodes) - 1
            adjacency[node] = []
            link(previous, node)
            previous = node
        line_ends[k] = (start, previous)
    for spec in layout.connectors:
        first, last = line_ends[spec.line_index]
        leaf_connector[first if spec.at_start else last] = spec

    root = layout.branch_starts[0] if layout.branch_starts else len(main) // 2
    root = min(max(root, 0), len(main) - 2)
    segments: list[Segment] = []

    clip_at = dict(layout.clips)

    def add(u, v, parent, at_end, parent_frame):
        direction = nodes[v] - nodes[u]
        direction = direction / max(np.linalg.norm(direction), 1e-12)
        frame = _root_frame(direction) if parent_frame is None else _transport(parent_frame, direction)
        side = clip_at.get(u, 0.0) if u < len(main) and v < len(main) else 0.0
        segments.append(Segment(len(segments), parent, nodes[u], nodes[v], at_end, leaf_connector.get(v), frame, side))

    first = root + 1
    add(root, first, -1, False, None)
    visited = {root, first}
    # depth first: the root segment's siblings leave its start node, everything else a segment's end
    stack = [(root, 0, False), (first, 0, True)]
    while stack:
        node, parent, at_end = stack.pop()
        for w in adjacency[node]:
            if w not in visited:
                visited.add(w)
                add(node, w, parent, at_end, segments[parent].frame)
                stack.append((w, len(segments) - 1, True))
    return segments


def _root_frame(x: np.ndarray) -> np.ndarray:
    """An orientation with x along the segment and z as close to up as it can be."""
    up = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    y = np.cross(up, x)
    y /= np.linalg.norm(y)
    return np.column_stack([x, y, np.cross(x, y)])


def _transport(parent: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The parent frame turned by the smallest rotation that takes its x onto `x`: a bend, no twist."""
    a = parent[:, 0]
    axis = np.cross(a, x)
    sin, cos = np.linalg.norm(axis), float(np.dot(a, x))
    if sin < 1e-9:
        if cos > 0:
            return parent.copy()
        axis = parent[:, 2]  # folded straight back: turn about the parent's z
    else:
        axis = axis / sin
    angle = math.atan2(sin, cos)
    return _axis_angle(axis, angle) @ parent


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k
