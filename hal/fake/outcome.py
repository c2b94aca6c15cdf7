"""The outcome model: how hard a grasped harness is to free, and how much a given effort frees it.

    difficulty D = sum of w * log(1 + count) over the visible counts (crossings over the target near /
                   far from the grasp, crossings under it, connector hooks), + w_end * closeness of the
                   grasp to a harness end + w_objects * objects in the bin + w_threaded * hidden threaded
                   loops + the harness's hidden proneness
    p(effort)    = lift * sigmoid(base - D + helix_logit(theta) + spin * spin_gain(theta, hooks))

`lift` (0..1) is the share of the initial lift done, `theta` the helix angle executed so far (helix_logit
is piecewise linear over the configured knots, flat beyond the last), `spin` (0..1) the share of a two-way
spin done. The spin gain depends on the helix angle it follows (after half a turn connectors still hang
on others and a spin frees them; after a full turn most are free already) and is mostly on connector
hooks: spin_logit(theta) * (base_share + (1 - base_share) * min(hooks, cap) / cap). It is capped so that
for every grasp success can only grow with the action complexity of Table I (hs never beats f, fs never
beats tf).

One latent u ~ U(0, 1) is drawn per attempt at grasp time; the harness is free from the first moment
p(effort so far) > u. p only grows with effort, so a freed harness stays free, and an attempt that
succeeds with one action would succeed with every more complex one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hal.fake.config import FakeConfig
from hal.fake.entanglement import EntanglementFeatures


@dataclass(frozen=True)
class Effort:
    lift: float = 0.0  # share of the initial lift done, 0..1
    helix_rad: float = 0.0  # helix angle executed so far
    spin: float = 0.0  # share of a two-way spin done, 0..1

    def as_dict(self) -> dict:
        return {"lift": round(self.lift, 4), "helix_rad": round(self.helix_rad, 4), "spin": round(self.spin, 4)}


FULL_EFFORT = Effort(1.0, 4 * math.pi, 1.0)  # `tfs`, the most any action of Table I does


class OutcomeModel:
    def __init__(self, config: FakeConfig):
        self.config = config
        # a spin after the helix of knot k may gain at most what the helix up to knot k + 1 gains
        steps = np.diff(config.helix_logit)
        self._spin_caps = np.append(steps, np.inf)

    def difficulty(self, f: EntanglementFeatures, proneness: float) -> float:
        c = self.config
        closeness = max(0.0, 1.0 - f.end_distance_m / c.end_scale_m)
        log1p = math.log1p
        return (
            c.weight_over_near * log1p(f.over_near)
            + c.weight_over_far * log1p(f.over_far)
            + c.weight_under_near * log1p(f.under_near)
            + c.weight_under_far * log1p(f.under_far)
            + c.weight_hook * log1p(f.hooks)
            + c.weight_end * closeness
            + c.weight_objects * f.n_objects
            + c.weight_threaded * f.threaded
            + proneness
        )

    def spin_gain(self, f: EntanglementFeatures, helix_rad: float) -> float:
        c = self.config
        knots = c.helix_logit_angles_rad
        hooks = min(f.hooks, c.spin_hook_cap) / max(c.spin_hook_cap, 1)
        gain = float(np.interp(helix_rad, knots, c.spin_logit)) * (c.spin_base_share + (1 - c.spin_base_share) * hooks)
        cap = float(self._spin_caps[max(0, int(np.searchsorted(knots, helix_rad + 1e-6, side="right")) - 1)])
        return min(gain, cap)

    def logit(self, f: EntanglementFeatures, difficulty: float, effort: Effort) -> float:
        c = self.config
        helix = float(np.interp(effort.helix_rad, c.helix_logit_angles_rad, c.helix_logit))
        return c.base_logit - difficulty + helix + min(effort.spin, 1.0) * self.spin_gain(f, effort.helix_rad)

    def p_success(self, f: EntanglementFeatures, difficulty: float, effort: Effort) -> float:
        lift = min(max(effort.lift, 0.0), 1.0)
        if lift <= 0.0:
            return 0.0
        return lift / (1.0 + math.exp(-self.logit(f, difficulty, effort)))

    def peak_pull_n(self, hopeless: bool, u: float) -> float:
        """Peak pull of a harness that is still entangled. Only one that no action of Table I would free
        can pull harder than the grip holds (and then slips out): slipping never takes a success away."""
        c = self.config
        if hopeless:
            return c.drag_force_min_n + (c.drag_force_max_n - c.drag_force_min_n) * u
        top = min(c.drag_force_max_n, 0.95 * c.grip_force_limit_n)
        low = min(c.drag_force_min_n, top)
        return low + (top - low) * u
