"""The bin's state: the harnesses in it, what the gripper holds, and the course of each pick attempt.

Devices call in here: the gripper when it closes or opens, the arm as its motions start, progress and
end (through the simulated clock, so effects happen at the right simulated time whoever polls).
"""

from __future__ import annotations

import math

import numpy as np

from core.poses import TcpPose
from hal.fake.attempt import AttemptRecord, effort_at, first_fraction
from hal.fake.config import FakeConfig
from hal.fake.entanglement import measure
from hal.fake.harness import Harness, make_shape, random_pose_in_bin, resample
from hal.fake.motion_path import MotionPath
from hal.fake.outcome import FULL_EFFORT, Effort, OutcomeModel
from hal.fake.stacking import SupportMap, settle
from hal.geometry import BinGeometry, GripperGeometry

GRAVITY_M_S2 = 9.81
_GRASP_SAMPLE_M = 0.002  # cable sampling for deciding what lies between the fingers


class BinWorld:
    def __init__(
        self,
        config: FakeConfig,
        bin_geometry: BinGeometry,
        gripper: GripperGeometry,
        n_objects: int,
        seed: int,
        now=lambda: 0.0,
    ):
        self.config = config
        self.bin_geometry = bin_geometry
        self.gripper = gripper
        self.model = OutcomeModel(config)
        self._now = now
        self._rng = np.random.default_rng([seed, 1])
        self.harnesses: dict[int, Harness] = {}
        self.support: SupportMap | None = None
        self.version = 0  # changes whenever what the camera would see changes
        self.held_ids: tuple[int, ...] = ()
        self.airborne: set[int] = set()  # held and lifted out of the pile (not rendered)
        self.attempt: AttemptRecord | None = None
        self.attempts: list[AttemptRecord] = []
        self.delivered_ids: list[int] = []
        self.last_placed_count = 0
        self.last_id_map: np.ndarray | None = None  # harness id per pixel of the last capture
        self._next_id = 0
        self._next_rank = 0
        self._keys: dict[int, int] = {}  # per harness layout key: seeds its hidden pair relations
        self._dense: dict[int, np.ndarray] = {}
        self._motion_base: tuple[Effort, float] = (Effort(), 0.0)
        self.reload(n_objects)

    # ------------------------------------------------------------------ layout

    def reload(self, n_objects: int) -> None:
        """A fresh bin of `n_objects` harnesses, dropped one after another; empties the gripper."""
        self.harnesses.clear()
        self._keys.clear()
        self.held_ids, self.airborne = (), set()
        for _ in range(int(n_objects)):
            shape = make_shape(self._rng, self.config)
            harness_id = self._next_id
            self._next_id += 1
            pose = random_pose_in_bin(self._rng, shape, self.bin_geometry)
            proneness = float(self._rng.normal(0.0, self.config.proneness_std))
            self.harnesses[harness_id] = Harness(
                harness_id, shape, pose, proneness=proneness, drop_rank=self._take_rank()
            )
            self._keys[harness_id] = int(self._rng.integers(2**62))
        self.resettle()

    def resettle(self) -> None:
        """Let everything in the bin settle again (after a harness left or was dropped back)."""
        resting = [h for h in self.harnesses.values() if h.harness_id not in self.airborne]
        self.support = settle(resting, self.bin_geometry, self.config)
        self._dense.clear()
        self.version += 1

    def redrop(self, harness_id: int, near_xy: tuple[float, float] | None = None) -> None:
        """Drop a harness back onto the pile at a new pose near where it was (or near `near_xy`)."""
        harness = self.harnesses[harness_id]
        x, y, yaw = harness.pose_xy_yaw
        if near_xy is not None:
            centroid = harness.points()[:, :2].mean(axis=0)
            x, y = x + near_xy[0] - centroid[0], y + near_xy[1] - centroid[1]
        x, y = x + self._rng.normal(0, 0.03), y + self._rng.normal(0, 0.03)
        b = self.bin_geometry
        x = float(np.clip(x, b.center_x_m - b.size_x_m / 2, b.center_x_m + b.size_x_m / 2))
        y = float(np.clip(y, b.center_y_m - b.size_y_m / 2, b.center_y_m + b.size_y_m / 2))
        harness.pose_xy_yaw = (x, y, float(yaw + self._rng.normal(0, 0.5)))
        harness.drop_rank = self._take_rank()
        self._keys[harness_id] = int(self._rng.integers(2**62))  # a new lay, new hidden relations
        self.airborne.discard(harness_id)

    def _take_rank(self) -> int:
        self._next_rank += 1
        return self._next_rank

    def visible_harnesses(self) -> list[Harness]:
        return [h for h in self.harnesses.values() if h.harness_id not in self.airborne]

    def objects_in_bin(self) -> int:
        return len(self.harnesses)

    def is_threaded(self, a: int, b: int) -> bool:
        """Hidden: whether the loops of a and b are threaded (drawn once per pair and lay)."""
        keys = sorted((self._keys[a], self._keys[b]))
        return bool(np.random.default_rng(keys).random() < self.config.thread_probability)

    def dense_points(self, harness: Harness) -> np.ndarray:
        if harness.harness_id not in self._dense:
            self._dense[harness.harness_id] = np.concatenate(
                [resample(line, _GRASP_SAMPLE_M) for line in harness.lines]
            )
        return self._dense[harness.harness_id]

    # ------------------------------------------------------------------ grasp

    def caught_between_fingers(self, pose: TcpPose) -> list[tuple[int, float]]:
        """(harness id, width it holds the fingers apart) of every harness the closing fingers catch.

        Caught: its cable centre line (or a connector) lies between the fingers, its top is above the
        fingertips, and the fingertips are at or below its centre (+ tolerance), so they close under it.
        """
        g, c = self.gripper, self.config
        closing = np.array([math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)])
        across = np.array([-closing[1], closing[0]])
        centre = np.array([pose.x_m, pose.y_m])
        tip_z = pose.z_m
        caught = []
        for harness in self.visible_harnesses():
            p = self.dense_points(harness)
            rel = p[:, :2] - centre
            between = (np.abs(rel @ closing) <= g.opening_m / 2) & (np.abs(rel @ across) <= g.finger_width_m / 2)
            r = harness.radius_m
            held = (
                between
                & (p[:, 2] + r > tip_z)
                & (tip_z <= p[:, 2] + c.grasp_centre_tolerance_m)
                & (p[:, 2] - r < tip_z + g.finger_length_m)
            )
            width = 2 * r if held.any() else 0.0
            for connector in harness.connectors:
                corners = np.vstack([connector.footprint_xy(), connector.center_xy])
                rel = corners - centre
                inside = (np.abs(rel @ closing) <= g.opening_m / 2) & (np.abs(rel @ across) <= g.finger_width_m / 2)
                middle = (connector.z_bottom_m + connector.z_top_m) / 2
                if (
                    inside.any()
                    and connector.z_top_m > tip_z
                    and tip_z <= middle + c.grasp_centre_tolerance_m
                    and connector.z_bottom_m < tip_z + g.finger_length_m
                ):
                    extent = np.ptp(connector.footprint_xy() @ closing)
                    width = max(width, float(extent))
            if width > 0:
                caught.append((harness.harness_id, min(width, g.opening_m)))
        return caught

    def close_at(self, pose: TcpPose, force_empty: bool = False) -> float:
        """The gripper closes at `pose`: start an attempt. Returns the width the fingers stop at."""
        caught = [] if force_empty else self.caught_between_fingers(pose)
        record = AttemptRecord(index=len(self.attempts), grasp_pose=pose, grasp_s=self._now())
        self.attempts.append(record)
        self.attempt = record
        self.held_ids = tuple(i for i, _ in caught)
        record.held_ids = self.held_ids
        self._motion_base = (Effort(), 0.0)
        if not caught:
            record.outcome = "empty"
            return 0.0
        width = min(sum(w for _, w in caught), self.gripper.opening_m)
        if len(caught) > 1:
            record.outcome = "multiple"
            record.target_id = caught[0][0]
            return width
        target = self.harnesses[caught[0][0]]
        others = [h for h in self.visible_harnesses() if h.harness_id != target.harness_id]
        threaded_with = {h.harness_id for h in others if self.is_threaded(target.harness_id, h.harness_id)}
        features = measure(
            target, np.array([pose.x_m, pose.y_m]), others, threaded_with, self.config, self.objects_in_bin()
        )
        record.target_id = target.harness_id
        record.features = features
        record.difficulty = self.model.difficulty(features, target.proneness)
        record.latent = float(self._rng.random())
        record.p_full_effort = self.model.p_success(features, record.difficulty, FULL_EFFORT)
        hopeless = record.latent >= record.p_full_effort
        record.peak_pull_n = self.model.peak_pull_n(hopeless, float(self._rng.random()))
        return width

    def open_at(self, pose: TcpPose) -> None:
        """The gripper opens: what it held falls back into the bin, or into the output bin outside it."""
        if not self.held_ids:
            return
        record = self.attempt
        if self.bin_geometry.contains_xy(pose.x_m, pose.y_m):
            self._put_back(near_xy=(pose.x_m, pose.y_m))
            if record:
                record.disposition = "released"
        else:
            self._deliver()

    # ------------------------------------------------------------------ motions

    def motion_started(self, path: MotionPath) -> None:
        record = self.attempt
        self._motion_base = (record.effort, record.travel_m) if record else (Effort(), 0.0)
        if path.kind in ("place", "recover") and self.held_ids and record is not None:
            self._end_disentangling(record)

    def motion_progress(self, path: MotionPath, f_prev: float, f_new: float, pose: TcpPose) -> None:
        record = self.attempt
        if not self.held_ids or record is None:
            return
        base_effort, base_travel = self._motion_base
        if pose.z_m > record.grasp_pose.z_m + self.config.airborne_height_m and not self.airborne >= set(self.held_ids):
            self.airborne |= set(self.held_ids)
            self.version += 1

        def effort(f):
            return effort_at(path, f, base_effort, self.config)

        def travel(f):
            return base_travel + path.travel_at(f)

        if record.outcome == "pending" and not record.is_free:
            f_free = None
            if self._p(record, effort(f_new)) > record.latent:
                f_free = first_fraction(lambda f: self._p(record, effort(f)) > record.latent, f_prev, f_new)
            f_slip = None
            slip_travel = self.config.drag_ramp_distance_m * self.config.grip_force_limit_n / record.peak_pull_n
            if record.peak_pull_n > self.config.grip_force_limit_n and travel(f_new) >= slip_travel:
                f_slip = first_fraction(lambda f: travel(f) >= slip_travel, f_prev, f_new)
            if f_free is not None and (f_slip is None or f_free <= f_slip):
                record.freed_at = effort(f_free)
                record.freed_s = self._time_at(path, f_prev, f_new, f_free)
            elif f_slip is not None:
                record.effort, record.travel_m = effort(f_slip), travel(f_slip)
                record.slipped_s = self._time_at(path, f_prev, f_new, f_slip)
                record.outcome = "dropped"
                self._put_back(near_xy=None)
                return
        record.effort, record.travel_m = effort(f_new), travel(f_new)

    def motion_finished(self, path: MotionPath) -> None:
        if path.kind == "place":
            self._deliver()
        elif path.kind == "recover" and self.held_ids:
            self._put_back(near_xy=None)
            if self.attempt:
                self.attempt.disposition = "recovered"

    def _time_at(self, path: MotionPath, f_prev: float, f_new: float, f: float) -> float:
        # the arm advances the world to `now` at f_new; fractions map linearly onto time within a motion
        return self._now() - (f_new - f) * path.duration_s

    def _p(self, record: AttemptRecord, effort: Effort) -> float:
        return self.model.p_success(record.features, record.difficulty, effort)

    def _end_disentangling(self, record: AttemptRecord) -> None:
        """Place or recover starts: a harness still entangled drags one or two others along."""
        if record.outcome != "pending":
            return
        if record.is_free:
            record.outcome = "single"
            return
        record.outcome = "multiple"
        candidates = [i for i in record.features.partners if i in self.harnesses and i not in self.held_ids]
        if not candidates:
            target = self.harnesses[record.target_id].points()[:, :2].mean(axis=0)
            others = [h for h in self.visible_harnesses() if h.harness_id not in self.held_ids]
            candidates = sorted(
                (h.harness_id for h in others),
                key=lambda i: np.linalg.norm(self.harnesses[i].points()[:, :2].mean(0) - target),
            )
        n_dragged = 1 + int(self._rng.random() < 0.4)
        record.dragged_ids = tuple(candidates[:n_dragged])
        self.held_ids = self.held_ids + record.dragged_ids
        self.airborne |= set(self.held_ids)
        self.version += 1

    def _deliver(self) -> None:
        delivered = self.held_ids
        for harness_id in delivered:
            self.harnesses.pop(harness_id, None)
            self.airborne.discard(harness_id)
        self.delivered_ids.extend(delivered)
        self.last_placed_count = len(delivered)
        if self.attempt and delivered:
            self.attempt.disposition = "placed"
            self.attempt.placed_count = len(delivered)
        self.held_ids = ()
        if delivered:
            self.resettle()

    def _put_back(self, near_xy) -> None:
        """The held harness falls back onto the pile near where it was; dragged ones sink back in place."""
        record = self.attempt
        target = record.target_id if record and record.target_id in self.held_ids else None
        lifted = bool(self.airborne & set(self.held_ids))
        for harness_id in self.held_ids:
            self.airborne.discard(harness_id)
        if target is not None and lifted:
            self.redrop(target, near_xy)
        self.held_ids = ()
        self.resettle()

    # ------------------------------------------------------------------ forces

    def hanging_force_n(self, pose: TcpPose) -> np.ndarray:
        """Force the held load exerts on the gripper, cell frame (z up): weights and the pull of a tangle."""
        record = self.attempt
        if not self.held_ids or record is None:
            return np.zeros(3)
        c = self.config
        lifted = min(max((pose.z_m - record.grasp_pose.z_m) / c.weight_lift_height_m, 0.0), 1.0)
        mass = sum(self.harnesses[i].shape.mass_kg(c) for i in self.held_ids if i in self.harnesses)
        force = np.array([0.0, 0.0, -mass * GRAVITY_M_S2 * lifted])
        if record.outcome == "pending" and not record.is_free:
            pull = record.peak_pull_n * min(record.travel_m / c.drag_ramp_distance_m, 1.0)
            anchor = self._anchor(record)
            direction = anchor - pose.position
            norm = np.linalg.norm(direction)
            direction = direction / norm if norm > 1e-6 else np.array([0.0, 0.0, -1.0])
            force += pull * direction
        return force

    def _anchor(self, record: AttemptRecord) -> np.ndarray:
        """Where an entangled target is held back from: its partners' middle, else the grasp point."""
        partners = [
            self.harnesses[i] for i in (record.features.partners if record.features else ()) if i in self.harnesses
        ][:2]
        if partners:
            return np.concatenate([p.points() for p in partners]).mean(axis=0)
        return record.grasp_pose.position

    # ------------------------------------------------------------------ probes for tests and calibration

    def top_grasp_pose(self, rng: np.random.Generator, end_clearance_m: float = 0.05) -> TcpPose | None:
        """A grasp as a collision-aware grasp detector would pick on a top cable: at the highest point of
        a random harness, where nothing covers it and nothing else lies between the fingers, away from
        its ends, fingers closing across the cable at its centre line. None when there is none."""
        candidates = []
        for harness in self.visible_harnesses():
            points, ends = [], []
            for line, end_distance in zip(harness.lines, harness.shape.end_distance_m):
                keep = end_distance >= end_clearance_m
                points.append(line[keep])
                ends.append(end_distance[keep])
            p = np.concatenate(points)
            if not len(p):
                continue
            i = int(np.argmax(p[:, 2]))
            s0, s1 = harness.segments()
            k = int(np.argmin(np.linalg.norm((s0[:, :2] + s1[:, :2]) / 2 - p[i, :2], axis=1)))
            tangent = s1[k, :2] - s0[k, :2]
            yaw = math.atan2(tangent[1], tangent[0]) + math.pi / 2
            pose = TcpPose(float(p[i, 0]), float(p[i, 1]), float(p[i, 2]), math.atan2(math.sin(yaw), math.cos(yaw)))
            caught_ids = [caught_id for caught_id, _ in self.caught_between_fingers(pose)]
            if caught_ids == [harness.harness_id] and not self._covered(harness, p[i]):
                candidates.append(pose)
        if not candidates:
            return None
        return candidates[int(rng.integers(len(candidates)))]

    def _covered(self, harness: Harness, point: np.ndarray) -> bool:
        for other in self.visible_harnesses():
            if other is not harness:
                q = self.dense_points(other)
                close = np.linalg.norm(q[:, :2] - point[:2], axis=1) < harness.radius_m + other.radius_m
                if np.any(close & (q[:, 2] > point[2])):
                    return True
        return False
