"""The paper's baselines (section V.B): each takes the best FGE grasp and a fixed rule for the action.

DL: always direct lift. RAND: a random action. TFS: always the most complex action, `tfs`.
"""

from __future__ import annotations

import numpy as np

from core.actions import ACTIONS, DIRECT_LIFT, MOST_COMPLEX, Action
from core.observation import DepthFrame
from policy.fge import FgeParams, detect_grasps
from policy.plan import Plan, Policy, ReachCheck, first_reachable


def workspace_mask(frame: DepthFrame, workspace_xy_m: tuple[float, float, float, float]) -> np.ndarray:
    """Pixels whose cell-frame point lies in the box (x_min, x_max, y_min, y_max); no-data pixels are out."""
    x0, x1, y0, y1 = workspace_xy_m
    p = frame.camera.points_cell(frame.depth_m)
    with np.errstate(invalid="ignore"):
        return (p[..., 0] >= x0) & (p[..., 0] <= x1) & (p[..., 1] >= y0) & (p[..., 1] <= y1)


def detect_grasps_in(frame: DepthFrame, fge: FgeParams, workspace_xy_m=None) -> list:
    """FGE candidates, best first, centred inside the workspace box (the bin interior) if one is given."""
    allowed = None if workspace_xy_m is None else workspace_mask(frame, workspace_xy_m)
    return detect_grasps(frame, fge, allowed)  # raises NoGraspFound when nothing is graspable


class _BestGraspPolicy(Policy):
    def __init__(self, fge: FgeParams, workspace_xy_m: tuple[float, float, float, float] | None = None):
        self.fge = fge
        self.workspace_xy_m = workspace_xy_m

    def choose_action(self) -> tuple[Action, str]:
        raise NotImplementedError

    def plan(self, frame: DepthFrame, reach: ReachCheck | None = None) -> Plan:
        grasps = tuple(detect_grasps_in(frame, self.fge, self.workspace_xy_m))
        action, reason = self.choose_action()
        index, _, unreachable = first_reachable(((i, action) for i in range(len(grasps))), grasps, reach)
        if index:
            reason += f" (grasp #{index + 1}: the {index} better ones are out of the arm's reach)"
        return Plan(self.name, grasps, grasps[index], action, reason=reason, unreachable=unreachable)


class DirectLiftPolicy(_BestGraspPolicy):
    name = "dl"

    def choose_action(self):
        return DIRECT_LIFT, "DL baseline: best FGE grasp, direct lift"


class TfsPolicy(_BestGraspPolicy):
    name = "tfs"

    def choose_action(self):
        return MOST_COMPLEX, "TFS baseline: best FGE grasp, most complex action"


class RandomActionPolicy(_BestGraspPolicy):
    name = "rand"

    def __init__(self, fge: FgeParams, seed: int, workspace_xy_m=None):
        super().__init__(fge, workspace_xy_m)
        self._rng = np.random.default_rng(seed)

    def choose_action(self):
        action = ACTIONS[int(self._rng.integers(len(ACTIONS)))]
        return action, "RAND baseline: best FGE grasp, random action"


BASELINES = ("dl", "rand", "tfs")


def make_baseline(name: str, fge: FgeParams, seed: int, workspace_xy_m=None) -> Policy:
    if name == "dl":
        return DirectLiftPolicy(fge, workspace_xy_m)
    if name == "tfs":
        return TfsPolicy(fge, workspace_xy_m)
    if name == "rand":
        return RandomActionPolicy(fge, seed, workspace_xy_m)
    raise ValueError(f"unknown baseline policy {name!r}; expected one of {', '.join(BASELINES)}")
