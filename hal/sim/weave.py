"""A woven fresh bin: rings laid flat, each crossing of two cables over or under by the harnesses' layers.

`hal.sim.drop.pack` lowers each rigid, tilted ring into the pile as a whole. The paper's bins (the real depth
images in shared/data/real-depth) are mats of flat, nested rings, each passing over some and under others,
which a vertical pull drags along and a pull from the side slides out from under. Here every harness keeps
its plan shape (yawed, turned over half the time); every pair of its cables or blocks that overlaps another
harness's in plan belongs to a crossing (the pairs that neighbour along both cables); the cable with the
higher layer value there goes over (a level per harness plus a wave along its cable, `weave_layer_wave`);
and each harness's height along its cable is the lowest that keeps every ordered pair apart, rises no
steeper than `_SLOPE_MAX` and stays above the floor: a system of difference constraints, solved as longest
paths (Bellman-Ford, vectorised). Orders that cannot all be met (three cables at one spot, each over the
next) flip the newest harness's least clear crossing until they can.

The harness's rest shape is the woven shape (its joints rest as laid), as the dropped rings rest tilted
and waved; each harness's plan is scaled so that its cable keeps its length (on average; each within a few per cent:
the scaled plan crosses a little differently).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from hal.geometry import BinGeometry
from hal.sim.config import SimConfig
from hal.sim.drop import plan_offset_range
from hal.sim.harness import HarnessLayout
from hal.sim.scene import Placement

_SLOPE_MAX = 0.5  # rise over run a cable may take to pass over another
_NEAR_HOPS = 1  # crossings of the same pair this close along both cables (in vertices) are one crossing
_SELF_HOPS = 2  # parts of one harness this close along it never cross (they are joined)
_MAX_HEIGHT_M = 1.0  # heights that climb above this have met a cycle of orders
_LAYER_WAVELENGTH_M = (0.3, 0.6)


@dataclasses.dataclass
class _Parts:
    """A harness's collision parts in plan: cable segments and blocks, each riding on two vertices."""

    xy0: np.ndarray  # (P, 2) plan segment start (a block: its centre)
    xy1: np.ndarray  # (P, 2) plan segment end (a block: its centre)
    plan_radius: np.ndarray  # (P,)
    half_height: np.ndarray  # (P,)
    vertices: np.ndarray  # (P, 2) the two vertices (harness-local indices) each part rides on


def weave(
    rng: np.random.Generator, layouts: list[HarnessLayout], config: SimConfig, bin_geometry: BinGeometry
) -> list[Placement]:
    """Placements of `layouts` as one woven mat on the bin floor (see the module doc)."""
    plans = [_plan(rng, layout, config, bin_geometry) for layout in layouts]
    layers = [_layer_values(rng, xy, edges, config.weave_layer_wave) for xy, edges in plans]
    for _ in range(2):  # solve, then scale each plan for the length its rises added, and solve again
        heights = _solve(plans, layouts, config, bin_geometry, layers)
        for k, (layout, (xy, edges)) in enumerate(zip(layouts, plans)):
            points = np.column_stack([xy, heights[k]])
            length = np.linalg.norm(points[edges[:, 1]] - points[edges[:, 0]], axis=1).sum()
            centre = xy.mean(axis=0)
            scaled = centre + (xy - centre) * (layout.cable_length_m / length)
            plans[k] = (_inside(scaled, _reach(layout, config), bin_geometry), edges)
    heights = _solve(plans, layouts, config, bin_geometry, layers)
    return [_placement(layout, xy, z) for layout, (xy, _), z in zip(layouts, plans, heights)]


def _layer_values(rng: np.random.Generator, xy: np.ndarray, edges: np.ndarray, wave: float) -> np.ndarray:
    """A layer value per vertex: at a crossing the cable with the higher value goes over. A level per harness
    plus a wave along its cable, so that a harness goes over some cables and under others, and the same two
    cross both ways; one value field orders every crossing consistently, three cables at one spot too."""
    arc = np.zeros(len(xy))
    for u, v in edges:  # edges run away from vertex 0 (main line, then branches from their junctions)
        arc[v] = arc[u] + np.linalg.norm(xy[v] - xy[u])
    wavelength = rng.uniform(*_LAYER_WAVELENGTH_M)
    return rng.uniform(0.0, 1.0) + wave * np.sin(2 * math.pi * arc / wavelength + rng.uniform(0, 2 * math.pi))


def _vertex_graph(layout: HarnessLayout) -> tuple[np.ndarray, np.ndarray]:
    """The layout's vertices (main line, then each branch but its junction point) and its edges."""
    main = layout.lines[0]
    vertices, edges = list(main), [(i, i + 1) for i in range(len(main) - 1)]
    for branch, start in zip(layout.lines[1:], layout.branch_starts):
        previous = start
        for p in branch[1:]:
            vertices.append(p)
            edges.append((previous, len(vertices) - 1))
            previous = len(vertices) - 1
    return np.array(vertices), np.array(edges, int)


def _reach(layout: HarnessLayout, config: SimConfig) -> float:
    """How far past its vertices a harness reaches in plan, with the margin the walls keep."""
    sizes = [c.size_m for c in layout.connectors] + ([layout.clip_size_m] if layout.clips else [])
    blocks = max((math.hypot(s[0], s[1]) / 2 + 0.2 * s[0] for s in sizes), default=0.0)
    return max(blocks, layout.radius_m) + config.wall_margin_m


def _inside(xy: np.ndarray, reach: float, b: BinGeometry, rng: np.random.Generator | None = None) -> np.ndarray:
    """`xy` moved to a random place (or the nearest, without `rng`) that keeps it `reach` inside the walls
    (centred on an axis where it does not fit)."""
    lo, hi = plan_offset_range(xy, reach, b)
    return xy + (rng.uniform(lo, hi) if rng is not None else np.clip(0.0, lo, hi))


def _plan(rng: np.random.Generator, layout: HarnessLayout, config: SimConfig, b: BinGeometry):
    """Plan vertices of a harness laid flat in the bin (yawed, turned over half the time) and its edges; the
    flat plan is stretched to the cable's length (its rest shape's rises are dropped)."""
    vertices, edges = _vertex_graph(layout)
    yaw = rng.uniform(-math.pi, math.pi)
    flip = -1.0 if rng.random() < 0.5 else 1.0
    c, s = math.cos(yaw), math.sin(yaw)
    xy = (vertices[:, :2] * np.array([1.0, flip])) @ np.array([[c, s], [-s, c]])
    length = np.linalg.norm(xy[edges[:, 1]] - xy[edges[:, 0]], axis=1).sum()
    return _inside(xy * (layout.cable_length_m / length), _reach(layout, config), b, rng), edges


def _parts(layout: HarnessLayout, xy: np.ndarray, edges: np.ndarray) -> _Parts:
    """Cable segments, connector blocks (at the line ends) and clip tabs of one harness in plan."""
    r = layout.radius_m
    xy0, xy1, radius, height, riders = (
        [xy[edges[:, 0]]],
        [xy[edges[:, 1]]],
        [np.full(len(edges), r)],
        [np.full(len(edges), r)],
        [edges],
    )

    def block(centre, size, rider):
        xy0.append(centre[None])
        xy1.append(centre[None])
        radius.append([math.hypot(size[0], size[1]) / 2])
        height.append([size[2] / 2])
        riders.append(np.asarray(rider)[None])

    ends = _line_end_edges(layout)
    for spec in layout.connectors:
        u, v = edges[ends[(spec.line_index, spec.at_start)]]
        if spec.at_start:
            u, v = v, u  # v: the vertex the connector sits at
        along = (xy[v] - xy[u]) / max(np.linalg.norm(xy[v] - xy[u]), 1e-9)
        block(xy[v] + along * 0.2 * spec.size_m[0], spec.size_m, (u, v))
    for i, side in layout.clips:
        along = (xy[i + 1] - xy[i]) / max(np.linalg.norm(xy[i + 1] - xy[i]), 1e-9)
        normal = np.array([-along[1], along[0]])
        size = layout.clip_size_m
        block((xy[i] + xy[i + 1]) / 2 + normal * side * (r + 0.3 * size[1]), size, (i, i + 1))
    return _Parts(
        np.concatenate(xy0),
        np.concatenate(xy1),
        np.concatenate(radius).astype(float),
        np.concatenate(height).astype(float),
        np.concatenate(riders).astype(int),
    )


def _line_end_edges(layout: HarnessLayout) -> dict[tuple[int, bool], int]:
    """(line index, at its start) -> the edge that ends the line there (edges in `_vertex_graph`'s order)."""
    out, first = {}, 0
    for k, line in enumerate(layout.lines):
        n = len(line) - 1
        out[(k, True)], out[(k, False)] = first, first + n - 1
        first += n
    return out


def _hops(n_vertices: int, edges: np.ndarray) -> np.ndarray:
    """Hop distances between the vertices of one harness's tree."""
    hops = np.full((n_vertices, n_vertices), n_vertices, int)
    np.fill_diagonal(hops, 0)
    for _ in range(n_vertices):
        before = hops.copy()
        for u, v in edges:
            np.minimum(hops[u], hops[v] + 1, out=hops[u])
            np.minimum(hops[v], hops[u] + 1, out=hops[v])
        if np.array_equal(before, hops):
            break
    return hops


def _segment_distance(a0, a1, b0, b1) -> np.ndarray:
    """Plan distance between segments a0-a1 and b0-b1 (arrays of (N, 2)); a point is a segment of length 0."""

    def point_to_segment(p, s0, s1):
        d = s1 - s0
        t = np.clip(((p - s0) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-18), 0.0, 1.0)
        return np.linalg.norm(p - (s0 + t[:, None] * d), axis=-1)

    def turn(o, p, q):
        return (p[:, 0] - o[:, 0]) * (q[:, 1] - o[:, 1]) - (p[:, 1] - o[:, 1]) * (q[:, 0] - o[:, 0])

    crossing = (turn(a0, a1, b0) * turn(a0, a1, b1) < 0) & (turn(b0, b1, a0) * turn(b0, b1, a1) < 0)
    d = np.minimum.reduce(
        [
            point_to_segment(a0, b0, b1),
            point_to_segment(a1, b0, b1),
            point_to_segment(b0, a0, a1),
            point_to_segment(b1, a0, a1),
        ]
    )
    return np.where(crossing, 0.0, d)


@dataclasses.dataclass
class _Crossing:
    """Neighbouring pairs of overlapping parts of harnesses k and j (k >= j), ordered as one."""

    harnesses: tuple[int, int]  # (k, j)
    over: np.ndarray  # (M, 2) global vertex ids of the parts on top
    under: np.ndarray  # (M, 2) ... and of the parts below them
    gaps: np.ndarray  # (M,) vertical gap each pair needs
    margin: float  # how clearly the layer values chose this order: the least clear is flipped first
    k_over: bool  # harness k's parts on top (of a crossing of k with itself: the ones nearer its first vertex)
    flipped: bool = False

    def __post_init__(self):
        self._constraints = None

    def flip(self) -> None:
        self.over, self.under, self.k_over, self.flipped = self.under, self.over, not self.k_over, True
        self._constraints = None

    def constraints(self):
        """z[over] >= z[under] + gap for both vertices of either part (src, dst, w)."""
        if self._constraints is None:
            self._constraints = (
                np.repeat(self.under, 2, axis=1).ravel(),
                np.tile(self.over, 2).ravel(),
                np.repeat(self.gaps, 4),
            )
        return self._constraints


def _solve(plans, layouts, config: SimConfig, b: BinGeometry, layers) -> list[np.ndarray]:
    """The heights of every harness's vertices (see the module doc), adding one harness's crossings at a time;
    while its orders hold a cycle (three cables at one spot, say), its least clear crossing on the cycle flips."""
    clearance = config.drop_clearance_m
    parts = [_parts(layout, xy, edges) for layout, (xy, edges) in zip(layouts, plans)]
    hops = [_hops(len(xy), edges) for xy, edges in plans]
    first = np.cumsum([0] + [len(xy) for xy, _ in plans])
    lower = np.full(first[-1], b.floor_z_m)
    slopes = []
    for k, (xy, edges) in enumerate(plans):
        riders = parts[k].vertices + first[k]
        np.maximum.at(lower, riders.ravel(), np.repeat(b.floor_z_m + clearance + parts[k].half_height, 2))
        run = np.linalg.norm(xy[edges[:, 1]] - xy[edges[:, 0]], axis=1) * _SLOPE_MAX
        u, v = edges[:, 0] + first[k], edges[:, 1] + first[k]
        slopes += [(u, v, -run), (v, u, -run)]  # |z_u - z_v| <= slope * run
    slopes = tuple(np.concatenate(x) for x in zip(*slopes))
    z, crossings = lower.copy(), []
    for k in range(len(plans)):
        for j in range(k + 1):
            pairs = _overlaps(parts[k], parts[j], hops[k], same=j == k, clearance=clearance)
            crossings += _clusters(
                parts[k], parts[j], pairs, hops[k], hops[j], (layers[k], layers[j]), (first[k], first[j]), (k, j)
            )
        while True:
            solved, cycle = _longest_paths(z, slopes, crossings, b.floor_z_m + _MAX_HEIGHT_M)
            if solved is not None:
                z = solved
                break
            # only harness k's own crossings change: k over a cable it was to pass under (k on top of the
            # consistent mat before it always solves), else a crossing of k with itself
            under = [c for c in cycle if c.harnesses[0] == k != c.harnesses[1] and not c.k_over]
            own = [c for c in cycle if c.harnesses == (k, k) and not c.flipped]
            if not under + own:
                raise RuntimeError(
                    f"the woven bin's crossing orders hold a cycle at harness {k} that flipping "
                    "its crossings cannot break"
                )
            min(under or own, key=lambda c: c.margin).flip()
    return [z[first[k] : first[k + 1]] for k in range(len(plans))]


def _overlaps(a: _Parts, b: _Parts, hops_a: np.ndarray, same: bool, clearance: float):
    """Pairs (part of a, part of b) that overlap in plan, and the vertical gap each pair needs."""
    i, j = (x.ravel() for x in np.meshgrid(np.arange(len(a.xy0)), np.arange(len(b.xy0)), indexing="ij"))
    if same:
        apart = hops_a[a.vertices[i][:, :, None], b.vertices[j][:, None, :]].min(axis=(1, 2)) > _SELF_HOPS
        # each pair once, the part nearer the harness's first vertex first, so that a cluster's order is one
        first_a, first_b = a.vertices[i].min(axis=1), b.vertices[j].min(axis=1)
        keep = apart & ((first_a < first_b) | ((first_a == first_b) & (i < j)))
        i, j = i[keep], j[keep]
    reach = a.plan_radius[i] + b.plan_radius[j] + clearance
    d = _segment_distance(a.xy0[i], a.xy1[i], b.xy0[j], b.xy1[j])
    near = d < reach
    i, j, d, reach = i[near], j[near], d[near], reach[near]
    return i, j, (a.half_height[i] + b.half_height[j] + clearance) * np.sqrt(1.0 - (d / reach) ** 2)


def _clusters(a: _Parts, b: _Parts, pairs, hops_a, hops_b, layers, offsets, harnesses) -> list[_Crossing]:
    """The overlapping pairs grouped into crossings (pairs that are neighbours along both cables), each
    ordered by the layer values: the cable whose value is higher there on top."""
    i, j, gaps = pairs
    n = len(gaps)
    if not n:
        return []
    va, vb = a.vertices[i], b.vertices[j]
    near_a = hops_a[va[:, None, :, None], va[None, :, None, :]].min(axis=(2, 3)) <= _NEAR_HOPS
    near_b = hops_b[vb[:, None, :, None], vb[None, :, None, :]].min(axis=(2, 3)) <= _NEAR_HOPS
    label, linked = np.arange(n), near_a & near_b
    for _ in range(n):  # label propagation: every pair takes the smallest label among its neighbours
        merged = np.minimum(np.where(linked, label[None, :], n).min(axis=1), label)
        if np.array_equal(merged, label):
            break
        label = merged
    out = []
    for value in np.unique(label):
        m = np.nonzero(label == value)[0]
        margin = float(layers[0][va[m]].mean() - layers[1][vb[m]].mean())
        over, under = va[m] + offsets[0], vb[m] + offsets[1]
        out.append(
            _Crossing(harnesses, over, under, gaps[m], abs(margin), True)
            if margin > 0
            else _Crossing(harnesses, under, over, gaps[m], abs(margin), False)
        )
    return out


def _longest_paths(
    start: np.ndarray, slopes, crossings: list[_Crossing], ceiling: float, max_passes: int = 5000, look_every: int = 8
):
    """The least z >= start meeting every z[dst] >= z[src] + w (Bellman-Ford, one vectorised pass at a time)
    and no crossings; or None and the crossings on a positive cycle: a loop in the chain of the constraints that
    last raised each vertex (looked for every `look_every` passes), or z past `ceiling`, or no end."""
    parts = [slopes] + [c.constraints() for c in crossings]
    owner = np.repeat(np.arange(-1, len(crossings)), [len(p[0]) for p in parts])  # -1: a slope
    src, dst, w = (np.concatenate(x) for x in zip(*parts))
    order = np.argsort(dst, kind="stable")
    src, dst, w, owner = src[order], dst[order], w[order], owner[order]
    targets, starts = np.unique(dst, return_index=True)
    group = np.repeat(np.arange(len(targets)), np.diff(np.append(starts, len(dst))))
    z, last_raise = start.copy(), np.full(len(start), -1)
    for n in range(1, max_passes + 1):
        candidate = z[src] + w
        best = np.maximum.reduceat(candidate, starts)
        raised = best > z[targets] + 1e-9
        if not raised.any():
            return z, []
        # the constraint that raised each target this pass (the first that gives its best)
        winners = np.nonzero(raised[group] & (candidate >= best[group]))[0]
        _, first_win = np.unique(dst[winners], return_index=True)
        last_raise[dst[winners[first_win]]] = winners[first_win]
        z[targets] = np.maximum(z[targets], best)
        if n % look_every == 0 or z.max() > ceiling:
            loop = _loop(int(targets[np.argmax(np.where(raised, best, -np.inf))]), last_raise, src)
            if loop and w[loop].sum() > 1e-9:
                return None, [crossings[k] for k in dict.fromkeys(int(owner[e]) for e in loop if owner[e] >= 0)]
            if z.max() > ceiling:
                break
    raise RuntimeError("the woven bin's heights found no end and no cycle: check the crossings")


def _loop(vertex: int, last_raise, src) -> list[int]:
    """The constraints of the loop that the chain of last raises from `vertex` runs into (empty: none)."""
    seen: dict[int, int] = {}
    path = []
    while vertex not in seen and last_raise[vertex] >= 0:
        seen[vertex] = len(path)
        path.append(int(last_raise[vertex]))
        vertex = int(src[last_raise[vertex]])
    return path[seen[vertex] :] if vertex in seen else []


def _placement(layout: HarnessLayout, xy: np.ndarray, z: np.ndarray) -> Placement:
    """The layout re-shaped to its woven pose (its rest shape), placed without a further rotation."""
    points = np.column_stack([xy, z])
    lines, first = [points[: len(layout.lines[0])]], len(layout.lines[0])
    for branch, start in zip(layout.lines[1:], layout.branch_starts):
        n = len(branch) - 1
        lines.append(np.vstack([points[start], points[first : first + n]]))
        first += n
    centre = points.mean(axis=0)
    return Placement(dataclasses.replace(layout, lines=tuple(line - centre for line in lines)), np.eye(3), centre)
