"""Capture a depth frame and plan on it."""

from __future__ import annotations

import time

from py_trees.common import Status

from behaviors import blackboard as keys
from behaviors.base import CellBehaviour
from hal.interfaces import Clock, DepthCamera
from policy.plan import NoGraspFound, NoReachablePick, Policy, ReachCheck


class Capture(CellBehaviour):
    """One frame from the camera, validated before anything plans on it."""

    WRITES = (keys.FRAME,)

    def __init__(self, camera: DepthCamera, timeout_s: float, name: str = "capture"):
        super().__init__(name)
        self.camera = camera
        self.timeout_s = timeout_s

    def step(self) -> Status:
        # A capture is one short blocking call bounded by its timeout (a scan, ~1 s on a PhoXi). The camera
        # accounts for its own time: a real one spends it, a simulated one advances its clock by the scan
        # time it models (the renderer's own cost is the simulator's, not the cell's).
        frame = self.camera.capture(self.timeout_s)
        frame.validate()
        self.bb.set(keys.FRAME, frame, overwrite=True)
        valid = frame.depth_m.size - int((frame.depth_m != frame.depth_m).sum())
        self.feedback_message = f"frame {frame.sequence}: {valid / frame.depth_m.size:.0%} valid pixels"
        return Status.SUCCESS


class PlanPick(CellBehaviour):
    """Ask the policy for a ranked plan. An empty bin is a FAILURE with `bin_empty` set, not a fault.

    With `reach`, the policy takes its best pair that the arm can plan from where it is; when there is
    none the cell stops (Unreachable): capturing again would show the same bin.
    """

    READS = (keys.FRAME,)
    WRITES = (keys.PLAN, keys.BIN_EMPTY)

    def __init__(
        self,
        policy: Policy,
        clock: Clock,
        max_frame_age_s: float,
        name: str = "plan",
        last_motion_end_s=None,
        reach: ReachCheck | None = None,
    ):
        super().__init__(name)
        self.policy = policy
        self.clock = clock
        self.max_frame_age_s = max_frame_age_s
        self.last_motion_end_s = last_motion_end_s  # () -> s: when the arm last stopped moving, if known
        self.reach = reach

    def step(self) -> Status:
        frame = self.bb.get(keys.FRAME)
        age_s = self.clock.now() - frame.stamp_s
        if age_s > self.max_frame_age_s:
            self.raise_fault(
                "StaleFrame",
                f"depth frame is {age_s:.2f} s old (limit {self.max_frame_age_s} s): "
                "the scene may have moved since; capture again",
            )
        if self.last_motion_end_s is not None and frame.stamp_s < self.last_motion_end_s():
            self.raise_fault(
                "StaleFrame",
                f"depth frame {frame.sequence} was taken before the last motion ended: "
                "the bin has changed since; capture again",
            )
        started = time.monotonic()
        try:
            plan = self.policy.plan(frame, self.reach)
        except NoGraspFound as nothing:
            self.bb.set(keys.BIN_EMPTY, True, overwrite=True)
            self.feedback_message = f"nothing to grasp: {nothing}"
            return Status.FAILURE
        except NoReachablePick as out_of_reach:
            self.raise_fault("Unreachable", str(out_of_reach))
        finally:
            self.clock.add_compute_time(time.monotonic() - started)
        self.bb.set(keys.PLAN, plan, overwrite=True)
        self.bb.set(keys.BIN_EMPTY, False, overwrite=True)
        self.feedback_message = f"{plan.action.name} at ({plan.grasp.u_px}, {plan.grasp.v_px})"
        return Status.SUCCESS
