"""Lift, helix pull and spin: the disentangling action the plan chose, recording wrist force."""

from __future__ import annotations

from behaviors import blackboard as keys
from behaviors.base import MoveArm
from hal import primitives
from policy.actions import nominal_phase_durations_s


class _ActionPhase(MoveArm):
    READS = (keys.PLAN, keys.GRASP_POSE)

    def __init__(self, name, arm, wrist, helix: primitives.HelixParams, force_timeout_s: float):
        super().__init__(name, arm, wrist, record_force=True, force_timeout_s=force_timeout_s)
        self.helix = helix

    @property
    def action(self):
        return self.bb.get(keys.PLAN).action


class Lift(_ActionPhase):
    """Straight up to h_0: all of `dl`, the first part of every other action."""

    def __init__(self, arm, wrist, helix, force_timeout_s: float, name: str = "lift"):
        super().__init__(name, arm, wrist, helix, force_timeout_s)

    def make_motion(self):
        lift_s, _, _ = nominal_phase_durations_s(self.action)
        return primitives.lift(self.bb.get(keys.GRASP_POSE), self.helix, lift_s)


class Helix(_ActionPhase):
    """The helix pull over theta_H; nothing to do for a direct lift."""

    def __init__(self, arm, wrist, helix, force_timeout_s: float, name: str = "helix"):
        super().__init__(name, arm, wrist, helix, force_timeout_s)

    def make_motion(self):
        action = self.action
        if not action.has_helix:
            self.feedback_message = f"skipped: {action.name} has no helix"
            return None
        _, helix_s, _ = nominal_phase_durations_s(action)
        return primitives.helix_motion(self.arm.tcp_pose(), self.helix, action, helix_s)


class Spin(_ActionPhase):
    """The two-way spin of theta_S, only when the chosen action has one."""

    def __init__(self, arm, wrist, helix, force_timeout_s: float, name: str = "spin"):
        super().__init__(name, arm, wrist, helix, force_timeout_s)

    def make_motion(self):
        action = self.action
        if not action.has_spin:
            self.feedback_message = f"skipped: {action.name} has no spin"
            return None
        _, _, spin_s = nominal_phase_durations_s(action)
        return primitives.spin_motion(self.arm.tcp_pose(), action, spin_s)
