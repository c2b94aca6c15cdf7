"""What a policy returns: ranked grasp candidates and the chosen action-grasp pair."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from core.actions import Action


@dataclass(frozen=True)
class GraspCandidate:
    """A top-down two-finger grasp.

    (u, v) is the pixel of the grasp centre; `angle_image_rad` the direction in which
    the fingers close, in the image (u right, v down). (x, y, z) is the grasp centre in
    the cell frame at the height the finger tips reach; `yaw_rad` is the closing
    direction in the cell frame.
    """

    u_px: int
    v_px: int
    angle_image_rad: float
    score: float  # FGE graspability, higher is better
    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float

    def as_dict(self) -> dict:
        return {
            "u_px": self.u_px,
            "v_px": self.v_px,
            "angle_image_rad": round(self.angle_image_rad, 4),
            "score": round(self.score, 4),
            "x_m": round(self.x_m, 4),
            "y_m": round(self.y_m, 4),
            "z_m": round(self.z_m, 4),
            "yaw_rad": round(self.yaw_rad, 4),
        }


@dataclass(frozen=True)
class Plan:
    """A ranked plan: grasps best first, the chosen pair, and (for learned policies) every pair's score."""

    policy: str
    grasps: tuple[GraspCandidate, ...]
    grasp: GraspCandidate
    action: Action
    # (n_grasps, n_actions) predicted success probabilities, or None for policies that score nothing
    pair_scores: np.ndarray | None = field(default=None, repr=False)
    reason: str = ""  # why this pair, in words (shown in the log and plan image)
    unreachable: tuple[str, ...] = ()  # better-ranked pairs the arm could not plan, and why

    def as_dict(self) -> dict:
        out = {
            "policy": self.policy,
            "action": self.action.name,
            "grasp": self.grasp.as_dict(),
            "n_candidates": len(self.grasps),
            "reason": self.reason,
        }
        if self.unreachable:
            out["unreachable"] = list(self.unreachable)
        return out


class NoGraspFound(Exception):
    """The depth frame shows nothing graspable: the bin is empty or the camera sees no object."""


class NoReachablePick(Exception):
    """There are grasps, but the arm can plan none of the pairs the policy would choose."""


# (grasp, action) -> None when the arm can plan the whole pick from where it is now, else why not.
# Given by the cell (the arm's planner); a policy only consults it, it never touches hardware.
ReachCheck = Callable[[GraspCandidate, Action], "str | None"]


def first_reachable(
    pairs: Iterable[tuple[int, Action]], grasps, reach: ReachCheck | None
) -> tuple[int, Action, tuple[str, ...]]:
    """The first (grasp index, action) of `pairs`, in the policy's order of preference, that `reach`
    passes, and why the ones before it failed. Raises NoReachablePick when none passes."""
    problems = []
    for index, action in pairs:
        problem = None if reach is None else reach(grasps[index], action)
        if problem is None:
            return index, action, tuple(problems)
        problems.append(f"grasp #{index + 1} {action.name}: {problem}")
    shown = "; ".join(problems[:3]) + (f"; ... ({len(problems) - 3} more)" if len(problems) > 3 else "")
    raise NoReachablePick(f"the arm can plan none of the {len(problems)} grasp-action pairs tried: {shown}")


class Policy:
    """Maps a depth frame to a ranked plan. Subclasses implement `plan`; nothing here touches hardware.

    With `reach`, the plan is the policy's most preferred pair that the arm can carry out.
    """

    name = "policy"

    def plan(self, frame, reach: ReachCheck | None = None) -> Plan:  # frame: core.observation.DepthFrame
        raise NotImplementedError
