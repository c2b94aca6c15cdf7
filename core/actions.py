"""The seven disentangling actions of the paper's Table I: the one place they are defined.

An action is a helix pull over theta_H (0 = direct lift), optionally followed by a
two-way spin of theta_S about the vertical axis. Complexity A orders them by cost;
the paper assumes (and measured) that success grows with A.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Action:
    name: str
    complexity: int
    helix_angle_rad: float  # theta_H; 0 means a direct lift
    spin_angle_rad: float  # theta_S, one-way; 0 means no spin
    paper_duration_s: float  # execution time of the action trajectory, Table I
    paper_successes_of_80: int  # Table I, real robot

    @property
    def has_spin(self) -> bool:
        return self.spin_angle_rad > 0.0

    @property
    def has_helix(self) -> bool:
        return self.helix_angle_rad > 0.0


ACTIONS: tuple[Action, ...] = (
    Action("dl", 0, 0.0, 0.0, 1.2, 31),
    Action("h", 1, math.pi, 0.0, 2.3, 47),
    Action("hs", 2, math.pi, math.pi / 2, 2.8, 60),
    Action("f", 3, 2 * math.pi, 0.0, 5.0, 65),
    Action("fs", 4, 2 * math.pi, math.pi / 2, 5.5, 66),
    Action("tf", 5, 4 * math.pi, 0.0, 8.2, 70),
    Action("tfs", 6, 4 * math.pi, math.pi / 2, 8.7, 72),
)

ACTION_NAMES: tuple[str, ...] = tuple(a.name for a in ACTIONS)
_BY_NAME = {a.name: a for a in ACTIONS}

DIRECT_LIFT = _BY_NAME["dl"]
MOST_COMPLEX = max(ACTIONS, key=lambda a: a.complexity)  # `tfs`, the paper's fallback


def action_by_name(name: str) -> Action:
    try:
        return _BY_NAME[name]
    except KeyError:
        raise KeyError(f"unknown action {name!r}; the actions are {', '.join(ACTION_NAMES)}") from None


def nominal_phase_durations_s(action: Action) -> tuple[float, float, float]:
    """(lift, helix, spin) durations that add up to the action's Table I time.

    The lift to h_0 is all of `dl`; a spin costs the difference between an action and
    its spin-less twin (0.5 s throughout Table I); the helix takes the rest. Backends
    without their own timing (the fake one) use these.
    """
    lift_s = DIRECT_LIFT.paper_duration_s
    spin_s = 0.0
    if action.has_spin:
        twin = next(a for a in ACTIONS if a.helix_angle_rad == action.helix_angle_rad and not a.has_spin)
        spin_s = action.paper_duration_s - twin.paper_duration_s
    helix_s = action.paper_duration_s - lift_s - spin_s
    return lift_s, helix_s, spin_s
