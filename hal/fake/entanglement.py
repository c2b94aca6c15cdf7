"""Entanglement features of a grasped harness, measured on the bin's geometry.

Most are what a top-down depth image shows (cables crossing over the target near the grasp, connectors
lying on cables, how close the grasp is to an end, how full the bin is); `threaded` is hidden state (a
loop passed through another loop looks like an ordinary crossing from above).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from hal.fake.config import FakeConfig
from hal.fake.harness import Harness


@dataclass(frozen=True)
class EntanglementFeatures:
    over_near: int  # crossings where another harness lies over the target, near the grasp
    over_far: int
    under_near: int  # crossings where the target lies over another harness
    under_far: int
    hooks_in: int  # other harnesses' connectors lying on the target's cable
    hooks_out: int  # the target's connectors with another cable running over them
    end_distance_m: float  # along the cable from the grasp to the nearest end of the harness
    n_objects: int
    threaded: int  # hidden: partners whose loop is threaded through the target's
    partners: tuple[int, ...]  # harnesses entangled with the target, most entangled first

    @property
    def hooks(self) -> int:
        return self.hooks_in + self.hooks_out

    def as_dict(self) -> dict:
        d = asdict(self)
        d["partners"] = list(self.partners)
        d["end_distance_m"] = round(self.end_distance_m, 4)
        return d


def crossings(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray):
    """Crossings in x, y of segments a (Na) with segments b (Nb).

    Returns the crossing points (K, 2), the index of the a and b segment of each, and the heights of
    a and b there. Parameters are half-open so that a crossing at a shared vertex counts once.
    """
    p, r = a0[:, None, :2], (a1 - a0)[:, None, :2]
    q, s = b0[None, :, :2], (b1 - b0)[None, :, :2]
    denom = r[..., 0] * s[..., 1] - r[..., 1] * s[..., 0]
    qp = q - p
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (qp[..., 0] * s[..., 1] - qp[..., 1] * s[..., 0]) / denom
        u = (qp[..., 0] * r[..., 1] - qp[..., 1] * r[..., 0]) / denom
    hit = (np.abs(denom) > 1e-12) & (t >= 0) & (t < 1) & (u >= 0) & (u < 1)
    ia, ib = np.nonzero(hit)
    t, u = t[ia, ib], u[ia, ib]
    points = a0[ia, :2] + t[:, None] * (a1[ia, :2] - a0[ia, :2])
    za = a0[ia, 2] + t * (a1[ia, 2] - a0[ia, 2])
    zb = b0[ib, 2] + u * (b1[ib, 2] - b0[ib, 2])
    return points, ia, ib, za, zb


def distance_to_segments(points_xy: np.ndarray, s0: np.ndarray, s1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each point, the x-y distance to the nearest segment and that segment's index."""
    a, ab = s0[None, :, :2], (s1 - s0)[None, :, :2]
    pa = points_xy[:, None, :] - a
    t = np.clip((pa * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0, 1)
    d = np.linalg.norm(pa - t[..., None] * ab, axis=-1)
    nearest = d.argmin(axis=1)
    return d[np.arange(len(points_xy)), nearest], nearest


def _boxes_overlap(a: Harness, b: Harness, margin: float) -> bool:
    pa, pb = a.points(), b.points()
    return bool(
        np.all(pa[:, :2].min(0) - margin <= pb[:, :2].max(0)) and np.all(pb[:, :2].min(0) - margin <= pa[:, :2].max(0))
    )


def grasp_segment(target: Harness, grasp_xy: np.ndarray) -> int:
    s0, s1 = target.segments()
    _, index = distance_to_segments(np.asarray(grasp_xy, float)[None, :2], s0, s1)
    return int(index[0])


def measure(
    target: Harness,
    grasp_xy: np.ndarray,
    others: list[Harness],
    threaded_with: set[int],
    config: FakeConfig,
    n_objects: int,
) -> EntanglementFeatures:
    """Features of grasping `target` at `grasp_xy`; `threaded_with` is the hidden set of threaded partners."""
    grasp_xy = np.asarray(grasp_xy, float)[:2]
    t0, t1 = target.segments()
    k = grasp_segment(target, grasp_xy)
    end_distance = float(target.segment_end_distance()[k])
    counts = dict(over_near=0, over_far=0, under_near=0, under_far=0, hooks_in=0, hooks_out=0)
    score: dict[int, float] = {}
    margin = config.hook_radius_m + 0.02
    threaded = 0
    for other in others:
        if not _boxes_overlap(target, other, margin):
            continue
        o0, o1 = other.segments()
        points, _, _, za, zb = crossings(t0, t1, o0, o1)
        near = np.linalg.norm(points - grasp_xy, axis=1) <= config.near_radius_m
        over = zb > za
        counts["over_near"] += int(np.sum(over & near))
        counts["over_far"] += int(np.sum(over & ~near))
        counts["under_near"] += int(np.sum(~over & near))
        counts["under_far"] += int(np.sum(~over & ~near))
        hooks_in = _connectors_on_cable(other, t0, t1, target.radius_m, config)
        hooks_out = _cable_over_connectors(target, o0, o1, other.radius_m, config)
        counts["hooks_in"] += hooks_in
        counts["hooks_out"] += hooks_out
        entangled = 2.0 * np.sum(over) + np.sum(~over) + 2.0 * (hooks_in + hooks_out)
        # a loop can only be threaded through the target's where the two cross twice or more
        is_threaded = other.harness_id in threaded_with and len(points) >= 2
        if entangled > 0:
            score[other.harness_id] = float(entangled) + (5.0 if is_threaded else 0.0)
        threaded += int(is_threaded)
    partners = tuple(sorted(score, key=lambda i: (-score[i], i)))
    return EntanglementFeatures(
        end_distance_m=end_distance, n_objects=n_objects, threaded=threaded, partners=partners, **counts
    )


def crossing_partners(target: Harness, others: list[Harness]) -> list[int]:
    """Harnesses whose cables cross the target's anywhere (candidates for hidden threading)."""
    t0, t1 = target.segments()
    found = []
    for other in others:
        if _boxes_overlap(target, other, 0.0):
            o0, o1 = other.segments()
            if len(crossings(t0, t1, o0, o1)[0]):
                found.append(other.harness_id)
    return found


def _connectors_on_cable(
    owner: Harness, s0: np.ndarray, s1: np.ndarray, cable_radius: float, config: FakeConfig
) -> int:
    """How many of `owner`'s connectors lie on (or tight against, and not below) the cable s0-s1."""
    return _count_connectors_by_cable(
        owner, s0, s1, cable_radius, config, lambda connector, cable_z: connector.z_bottom_m >= cable_z - cable_radius
    )


def _cable_over_connectors(
    owner: Harness, s0: np.ndarray, s1: np.ndarray, cable_radius: float, config: FakeConfig
) -> int:
    """How many of `owner`'s connectors have the cable s0-s1 running over them."""
    return _count_connectors_by_cable(
        owner,
        s0,
        s1,
        cable_radius,
        config,
        lambda connector, cable_z: cable_z >= (connector.z_bottom_m + connector.z_top_m) / 2,
    )


def _count_connectors_by_cable(
    owner: Harness, s0: np.ndarray, s1: np.ndarray, cable_radius: float, config: FakeConfig, counts
) -> int:
    """Connectors of `owner` within hook reach of the cable s0-s1 for which `counts(connector, cable_z)`."""
    if not owner.connectors:
        return 0
    centres = np.array([c.center_xy for c in owner.connectors])
    distance, index = distance_to_segments(centres, s0, s1)
    count = 0
    for connector, d, i in zip(owner.connectors, distance, index):
        cable_z = (s0[i, 2] + s1[i, 2]) / 2
        count += int(d <= cable_radius + connector.size_m[1] / 2 + config.hook_radius_m and counts(connector, cable_z))
    return count
