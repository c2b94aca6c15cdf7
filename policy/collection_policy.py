"""The policy that collects ASP training data: an FGE grasp and an action chosen per attempt.

Grasp: by default a uniformly random one of the FGE candidates (the top_k the learned policy
will score), not always the best. The learned policy chooses among all those candidates, so
its training data must show them: a model that has only seen rank-1 grasps has no basis for
preferring rank 4 when rank 1 is entangled. `grasps="best"` takes the best FGE grasp, as
the paper's baselines do.

Action: `cycle` runs the seven of Table I in turn (exactly balanced, as the paper collected
each action on every clutter), `random` draws one uniformly (no correlation with the task's
progress).
"""

from __future__ import annotations

import numpy as np

from core.actions import ACTIONS
from core.observation import DepthFrame
from policy.baselines import detect_grasps_in
from policy.fge import FgeParams
from policy.plan import Plan, Policy, ReachCheck, first_reachable

ACTION_MODES = ("cycle", "random")
GRASP_MODES = ("random", "best")


class CollectionPolicy(Policy):
    name = "collect"

    def __init__(
        self, fge: FgeParams, workspace_xy_m=None, actions: str = "cycle", grasps: str = "random", seed: int = 0
    ):
        if actions not in ACTION_MODES:
            raise ValueError(f"actions must be one of {', '.join(ACTION_MODES)}, got {actions!r}")
        if grasps not in GRASP_MODES:
            raise ValueError(f"grasps must be one of {', '.join(GRASP_MODES)}, got {grasps!r}")
        self.fge = fge
        self.workspace_xy_m = workspace_xy_m
        self.actions = actions
        self.grasps = grasps
        self._rng = np.random.default_rng(seed)
        self._planned = 0

    def plan(self, frame: DepthFrame, reach: ReachCheck | None = None) -> Plan:
        candidates = tuple(detect_grasps_in(frame, self.fge, self.workspace_xy_m))
        drawn = 0 if self.grasps == "best" else int(self._rng.integers(len(candidates)))
        if self.actions == "cycle":
            action = ACTIONS[self._planned % len(ACTIONS)]
        else:
            action = ACTIONS[int(self._rng.integers(len(ACTIONS)))]
        self._planned += 1
        # the drawn grasp, or the next one the arm can reach with this action
        order = [(drawn + k) % len(candidates) for k in range(len(candidates))]
        rank, _, unreachable = first_reachable(((i, action) for i in order), candidates, reach)
        return Plan(
            self.name,
            candidates,
            candidates[rank],
            action,
            unreachable=unreachable,
            reason=f"collection: FGE grasp #{rank + 1} of {len(candidates)} ({self.grasps}), "
            f"action {action.name} ({self.actions})",
        )
