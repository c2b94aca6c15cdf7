"""Force check: did the harness come out alone? Decided from the wrist force (paper's FM-R)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from py_trees.common import Status

from behaviors import blackboard as keys
from behaviors.base import CellBehaviour
from hal.interfaces import Clock, ForceTorqueSensor, Gripper

FREE, ENTANGLED, DROPPED = "free", "entangled", "dropped"


@dataclass(frozen=True)
class ForceCheckParams:
    harness_weight_n: float = 0.80  # one harness hanging alone from the gripper
    hold_window_s: float = 0.5  # the arm holds still this long while the load is averaged
    # hold load above this many harness weights: it drags others. A harness lifted to the helix height still
    # has its tail in the pile, which pulls it down, so a lone one reads more than its weight; the ratio trades
    # put-backs against carried-out tangles (docs/simulation.md). A real cell should sweep its own loads.
    entangled_ratio: float = 2.5
    rise_threshold_n: float = 1.5  # a pull this far above one weight at the end of the action: entangled
    rise_window_s: float = 0.3  # "the end of the action": its last this many seconds
    dropped_ratio: float = 0.4  # hold load below this many harness weights: nothing hangs there
    read_timeout_s: float = 0.2


def judge_force(
    hold_forces_n: np.ndarray, action_trace: np.ndarray, params: ForceCheckParams, holding: bool
) -> tuple[str, str]:
    """(verdict, why) from the load while holding still and the (t_s, |F| N) trace of the action.

    A pull that is still up at the end of the action means the target still drags another
    harness; one that has fallen back to a single weight means it tore free.
    """
    hold_n = float(np.median(hold_forces_n))
    weight = params.harness_weight_n
    if not holding or hold_n < params.dropped_ratio * weight:
        return DROPPED, f"load {hold_n:.2f} N: gripper holds nothing"
    if hold_n > params.entangled_ratio * weight:
        return ENTANGLED, f"load {hold_n:.2f} N > {params.entangled_ratio:.1f} x {weight:.2f} N harness weight"
    if len(action_trace):
        t, f = np.asarray(action_trace, dtype=float).T
        end_n = float(np.median(f[t >= t[-1] - params.rise_window_s]))
        if end_n - weight > params.rise_threshold_n:
            return ENTANGLED, f"pull still {end_n:.2f} N at the end of the action"
    return FREE, f"load {hold_n:.2f} N matches one harness ({weight:.2f} N)"


class ForceCheck(CellBehaviour):
    """Hold still for a window, sampling the wrist every tick, then judge."""

    READS = (keys.FORCE_TRACE,)
    WRITES = (keys.FORCE_VERDICT,)

    def __init__(
        self,
        wrist: ForceTorqueSensor,
        gripper: Gripper,
        clock: Clock,
        params: ForceCheckParams,
        name: str = "force check",
    ):
        super().__init__(name)
        self.wrist = wrist
        self.gripper = gripper
        self.clock = clock
        self.params = params
        self._samples: list[float] = []
        self._started_s = 0.0

    def initialise(self) -> None:
        self._samples = []
        self._started_s = self.clock.now()

    def step(self) -> Status:
        self._samples.append(self.wrist.read(self.params.read_timeout_s).force_magnitude_n)
        if self.clock.now() - self._started_s < self.params.hold_window_s:
            return Status.RUNNING
        trace = self.bb.get(keys.FORCE_TRACE) or []
        self.gripper.after_lift()  # the action has lifted the harness: a hand without feedback feels it now
        verdict, why = judge_force(np.array(self._samples), trace, self.params, self.gripper.is_holding())
        self.bb.set(keys.FORCE_VERDICT, verdict, overwrite=True)
        self.feedback_message = f"{verdict}: {why}"
        return Status.SUCCESS
