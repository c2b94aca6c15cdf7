"""Wire harness shapes: a main line lying as a loose ring, one or two branches, connector blocks at the ends.

A shape lives in its own frame (x, y only); `Harness` is one placed in the bin, with heights filled in by
`hal.fake.stacking`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hal.fake.config import FakeConfig
from hal.geometry import BinGeometry


@dataclass(frozen=True)
class ConnectorSpec:
    line_index: int  # which cable it terminates
    at_start: bool  # at the first point of that line (else the last)
    size_m: tuple[float, float, float]  # along the cable, across, height


@dataclass(frozen=True)
class HarnessShape:
    """A harness in its own frame; line 0 is the main line, the others branch off it."""

    lines_xy: tuple[np.ndarray, ...]  # (N, 2) each, points spaced one segment length apart
    end_distance_m: tuple[np.ndarray, ...]  # per point: distance along the cables to the nearest harness end
    connectors: tuple[ConnectorSpec, ...]
    radius_m: float
    cable_length_m: float

    def mass_kg(self, config: FakeConfig) -> float:
        return self.cable_length_m * config.cable_mass_per_m_kg + len(self.connectors) * config.connector_mass_kg


@dataclass
class Connector:
    """A rigid block in the cell frame: centre of its footprint at `center_xy`, resting from z_bottom up."""

    center_xy: np.ndarray
    yaw_rad: float  # direction of its long side (along the cable)
    size_m: tuple[float, float, float]
    z_bottom_m: float = 0.0

    @property
    def z_top_m(self) -> float:
        return self.z_bottom_m + self.size_m[2]

    def footprint_xy(self) -> np.ndarray:
        """(4, 2) corners, counter-clockwise."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        along, across = np.array([c, s]) * self.size_m[0] / 2, np.array([-s, c]) * self.size_m[1] / 2
        return np.array(
            [
                self.center_xy - along - across,
                self.center_xy + along - across,
                self.center_xy + along + across,
                self.center_xy - along + across,
            ]
        )


@dataclass
class Harness:
    """One harness in the bin. `lines` carry z once stacked; `drop_rank` orders the stacking."""

    harness_id: int
    shape: HarnessShape
    pose_xy_yaw: tuple[float, float, float]
    lines: list[np.ndarray] = field(default_factory=list)  # (N, 3) cell frame
    connectors: list[Connector] = field(default_factory=list)
    proneness: float = 0.0  # hidden difficulty of this particular harness
    drop_rank: int = 0

    @property
    def radius_m(self) -> float:
        return self.shape.radius_m

    def segments(self) -> tuple[np.ndarray, np.ndarray]:
        """(M, 3) start and end points of every cable segment."""
        starts = np.concatenate([line[:-1] for line in self.lines])
        ends = np.concatenate([line[1:] for line in self.lines])
        return starts, ends

    def segment_end_distance(self) -> np.ndarray:
        """(M,) distance to the nearest harness end at each segment's midpoint."""
        return np.concatenate([(d[:-1] + d[1:]) / 2 for d in self.shape.end_distance_m])

    def points(self) -> np.ndarray:
        return np.concatenate(self.lines)

    def highest_z_m(self) -> float:
        cable = max(float(line[:, 2].max()) for line in self.lines) + self.radius_m
        return max([cable] + [c.z_top_m for c in self.connectors])


def make_shape(rng: np.random.Generator, config: FakeConfig) -> HarnessShape:
    radius = rng.uniform(config.cable_radius_min_m, config.cable_radius_max_m)
    step = config.segment_length_m
    main = _ring(rng, config, step)
    lines = [main]
    main_s = np.arange(len(main)) * step
    length = main_s[-1]
    n_branches = int(rng.integers(config.branches_min, config.branches_max + 1))
    junctions: list[float] = []
    for _ in range(n_branches):
        for _try in range(20):  # keep branches apart along the main line
            s_b = rng.uniform(0.25, 0.75) * length
            if all(abs(s_b - other) > 0.1 for other in junctions):
                break
        junctions.append(s_b)
        lines.append(_branch(rng, config, main, s_b, step))

    # distance along the cables to the nearest end: through the main line or out along a branch
    branch_lengths = [(len(b) - 1) * step for b in lines[1:]]

    def main_to_end(s):
        via_branches = [abs(s - s_b) + l_b for s_b, l_b in zip(junctions, branch_lengths)]
        return np.minimum.reduce([s, length - s, *via_branches])

    end_distance = [main_to_end(main_s)]
    for i, (s_b, l_b) in enumerate(zip(junctions, branch_lengths)):
        sigma = np.arange(len(lines[i + 1])) * step
        others = [abs(s_b - s_o) + l_o for j, (s_o, l_o) in enumerate(zip(junctions, branch_lengths)) if j != i]
        to_main_end = min([s_b, length - s_b, *others])
        end_distance.append(np.minimum(l_b - sigma, sigma + to_main_end))

    base = np.asarray(config.connector_size_m)
    connectors = [
        ConnectorSpec(0, True, tuple(base * rng.uniform(0.9, 1.15, 3))),
        ConnectorSpec(0, False, tuple(base * rng.uniform(0.9, 1.15, 3))),
    ]
    connectors += [ConnectorSpec(i, False, tuple(base * rng.uniform(0.9, 1.15, 3))) for i in range(1, len(lines))]

    centre = main.mean(axis=0)
    lines = [line - centre for line in lines]
    total = sum((len(line) - 1) * step for line in lines)
    return HarnessShape(tuple(lines), tuple(end_distance), tuple(connectors), float(radius), float(total))


def _ring(rng, config: FakeConfig, step: float) -> np.ndarray:
    """The main line as a loose, slightly elliptic and spiralling ring of the configured length."""
    r0 = rng.uniform(config.loop_diameter_min_m, config.loop_diameter_max_m) / 2
    ellipticity = rng.uniform(0, config.loop_ellipticity_max)
    spiral = rng.uniform(-config.loop_spiral_max, config.loop_spiral_max)
    phases = rng.uniform(0, 2 * np.pi, 3)
    wobble = rng.uniform(0, 0.04, 2)
    direction = rng.choice([-1.0, 1.0])

    def curve(total_angle, n=2000):
        phi = np.linspace(0, total_angle, n)
        r = r0 * (1 + ellipticity * np.cos(2 * (phi - phases[0]))) * (1 + spiral * phi / (2 * np.pi))
        r = r * (1 + wobble[0] * np.sin(3 * phi + phases[1]) + wobble[1] * np.sin(5 * phi + phases[2]))
        return np.stack([r * np.cos(phi), direction * r * np.sin(phi)], axis=1)

    total_angle = config.harness_length_m / r0
    for _ in range(4):  # scale the swept angle until the curve has the harness length
        dense = curve(total_angle)
        length = np.linalg.norm(np.diff(dense, axis=0), axis=1).sum()
        total_angle *= config.harness_length_m / length
    return resample(curve(total_angle), step)


def _branch(rng, config: FakeConfig, main: np.ndarray, s_b: float, step: float) -> np.ndarray:
    """A branch leaving the main line at arc length s_b at an angle, curving gently."""
    i = min(int(round(s_b / step)), len(main) - 2)
    tangent = main[i + 1] - main[i]
    heading = math.atan2(tangent[1], tangent[0]) + rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 0.9)
    curvature = rng.uniform(-6.0, 6.0)  # 1/m
    length = rng.uniform(config.branch_length_min_m, config.branch_length_max_m)
    n = max(2, int(round(length / step)) + 1)
    headings = heading + curvature * step * np.arange(n - 1)
    steps = np.stack([np.cos(headings), np.sin(headings)], axis=1) * step
    return main[i] + np.concatenate([np.zeros((1, 2)), np.cumsum(steps, axis=0)])


def resample(points: np.ndarray, step: float) -> np.ndarray:
    """Points along a polyline spaced `step` apart by arc length (the last one at its end)."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    n = max(2, int(round(s[-1] / step)) + 1)
    s_new = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(s_new, s, points[:, k]) for k in range(points.shape[1])], axis=1)


def place(
    shape: HarnessShape, x_m: float, y_m: float, yaw_rad: float, bin_geometry: BinGeometry, config: FakeConfig
) -> tuple[list[np.ndarray], list[Connector]]:
    """The shape's cables (x, y) and connectors in the cell frame, pushed inside the bin walls."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    rotation = np.array([[c, -s], [s, c]])
    offset = np.array([x_m, y_m])
    margin = shape.radius_m + config.wall_margin_m
    lo = np.array(
        [bin_geometry.center_x_m - bin_geometry.size_x_m / 2, bin_geometry.center_y_m - bin_geometry.size_y_m / 2]
    )
    hi = lo + np.array([bin_geometry.size_x_m, bin_geometry.size_y_m])
    lines = [np.clip(line @ rotation.T + offset, lo + margin, hi - margin) for line in shape.lines_xy]

    connectors = []
    for spec in shape.connectors:
        line = lines[spec.line_index]
        end, inner = (line[0], line[1]) if spec.at_start else (line[-1], line[-2])
        out = end - inner
        out = out / max(np.linalg.norm(out), 1e-9)
        # the cable runs a little way into its connector
        centre = end + out * spec.size_m[0] * 0.3
        half_diagonal = math.hypot(spec.size_m[0], spec.size_m[1]) / 2 + config.wall_margin_m
        centre = np.clip(centre, lo + half_diagonal, hi - half_diagonal)
        connectors.append(Connector(centre, math.atan2(out[1], out[0]), spec.size_m))
    return lines, connectors


def random_pose_in_bin(
    rng: np.random.Generator, shape: HarnessShape, bin_geometry: BinGeometry
) -> tuple[float, float, float]:
    """A pose (x, y, yaw) that keeps as much of the shape inside the bin as its size allows."""
    yaw = rng.uniform(-np.pi, np.pi)
    c, s = math.cos(yaw), math.sin(yaw)
    points = np.concatenate(shape.lines_xy) @ np.array([[c, -s], [s, c]]).T
    half = np.array([bin_geometry.size_x_m, bin_geometry.size_y_m]) / 2
    low, high = points.min(axis=0), points.max(axis=0)
    centre = np.array([bin_geometry.center_x_m, bin_geometry.center_y_m])
    # the range of offsets for which the shape's box stays inside; where it cannot, centre it
    lo = centre - half - low
    hi = centre + half - high
    mid = (lo + hi) / 2
    lo, hi = np.minimum(lo, mid), np.maximum(hi, mid)
    offset = rng.uniform(lo, hi)
    return float(offset[0]), float(offset[1]), float(yaw)
