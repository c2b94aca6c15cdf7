"""Lift, helix pull and spin: the disentangling action the plan chose, recording wrist force."""

from __future__ import annotations

from behaviors import blackboard as keys
from behaviors.base import MoveArm
from hal import primitives


class _ActionPhase(MoveArm):
    """One phase of the chosen action (`PHASE` of `primitives.ACTION_PHASES`); skipped when it has none."""

    READS = (keys.PLAN, keys.GRASP_POSE)
    PHASE = ""

    def __init__(self, arm, wrist, helix: primitives.HelixParams, force_timeout_s: float, name: str = ""):
        super().__init__(name or self.PHASE, arm, wrist, record_force=True, force_timeout_s=force_timeout_s)
        self.helix = helix

    def make_motion(self):
        action = self.bb.get(keys.PLAN).action
        phases = dict(primitives.action_phases(self.bb.get(keys.GRASP_POSE), action, self.helix))
        if self.PHASE not in phases:
            self.feedback_message = f"skipped: {action.name} has no {self.PHASE}"
            return None
        return phases[self.PHASE](self.arm.tcp_pose())


class Lift(_ActionPhase):
    """Straight up to h_0: all of `dl`, the first part of every other action."""

    PHASE = "lift"


class Helix(_ActionPhase):
    """The helix pull over theta_H; nothing to do for a direct lift."""

    PHASE = "helix"


class Spin(_ActionPhase):
    """The two-way spin of theta_S, only when the chosen action has one."""

    PHASE = "spin"
