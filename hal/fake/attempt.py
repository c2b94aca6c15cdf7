"""One pick attempt from the gripper closing to the harness leaving the gripper, and the effort it got.

The record is the hidden ground truth of the attempt (features, latent, when it came free, how it
ended), exposed through the referee for tests and logging.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from hal.fake.config import FakeConfig
from hal.fake.entanglement import EntanglementFeatures
from hal.fake.motion_path import MotionPath
from hal.fake.outcome import Effort
from hal.simulated.attempt import GraspRecord

# outcome: "empty" closed on nothing; "pending" still entangled, not yet judged; "single" the target
# alone; "multiple" two or more harnesses; "dropped" slipped out of the fingers
OUTCOMES = ("empty", "pending", "single", "multiple", "dropped")


@dataclass
class AttemptRecord(GraspRecord):
    target_id: int | None = None
    features: EntanglementFeatures | None = None
    difficulty: float = 0.0
    latent: float = 1.0  # u ~ U(0, 1): the target is free once p(effort) > u
    p_full_effort: float = 0.0  # p after the most complex action (tfs)
    peak_pull_n: float = 0.0
    effort: Effort = field(default_factory=Effort)
    travel_m: float = 0.0  # TCP path length since the grasp (the pull builds up over it)
    freed_at: Effort | None = None
    freed_s: float | None = None
    slipped_s: float | None = None
    outcome: str = "pending"
    dragged_ids: tuple[int, ...] = ()
    disposition: str = ""  # "placed", "recovered" or "released" once the gripper let go
    placed_count: int = 0

    @property
    def is_free(self) -> bool:
        return self.freed_at is not None

    def as_dict(self) -> dict:
        return {
            "index": self.index,
            "grasp_pose": self.grasp_pose.as_list(),
            "grasp_s": round(self.grasp_s, 4),
            "held_ids": list(self.held_ids),
            "target_id": self.target_id,
            "features": self.features.as_dict() if self.features else None,
            "difficulty": round(self.difficulty, 4),
            "latent": round(self.latent, 4),
            "p_full_effort": round(self.p_full_effort, 4),
            "peak_pull_n": round(self.peak_pull_n, 3),
            "effort": self.effort.as_dict(),
            "travel_m": round(self.travel_m, 4),
            "freed_at": self.freed_at.as_dict() if self.freed_at else None,
            "freed_s": self.freed_s,
            "slipped_s": self.slipped_s,
            "outcome": self.outcome,
            "dragged_ids": list(self.dragged_ids),
            "disposition": self.disposition,
            "placed_count": self.placed_count,
        }


def effort_at(path: MotionPath, fraction: float, base: Effort, config: FakeConfig) -> Effort:
    """Effort after `fraction` of `path`, starting from `base`. Only lift, helix and spin disentangle.

    A helix begins with a lift to h_0, so a helix run without a separate lift completes the lift in its
    first `lift_done_helix_fraction`. One `spin` motion is one two-way spin.
    """
    if path.kind == "lift":
        return Effort(max(base.lift, fraction), base.helix_rad, base.spin)
    if path.kind == "helix":
        lift = max(base.lift, min(1.0, fraction / max(config.lift_done_helix_fraction, 1e-9)))
        return Effort(lift, base.helix_rad + path.helix_angle_at(fraction), base.spin)
    if path.kind == "spin":
        return Effort(base.lift, base.helix_rad, min(1.0, base.spin + fraction))
    return base


def first_fraction(holds: Callable[[float], bool], lo: float, hi: float, iterations: int = 30) -> float:
    """The smallest fraction in (lo, hi] where a monotone condition holds (it holds at hi)."""
    for _ in range(iterations):
        mid = (lo + hi) / 2
        if holds(mid):
            hi = mid
        else:
            lo = mid
    return hi
