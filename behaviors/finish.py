"""The end of an attempt: place the harness in the output bin, or put it back (recovery)."""

from __future__ import annotations

import py_trees
from py_trees.common import Status

from behaviors import blackboard as keys
from behaviors.base import CellBehaviour, MoveArm
from behaviors.force_check import DROPPED, ENTANGLED
from behaviors.grasp import OpenGripper
from hal import primitives


class ShouldRecover(CellBehaviour):
    """SUCCESS when recovery is on and the force check says the target still drags others."""

    READS = (keys.FORCE_VERDICT,)

    def __init__(self, recovery_enabled: bool, name: str = "entangled?"):
        super().__init__(name)
        self.recovery_enabled = recovery_enabled

    def step(self) -> Status:
        entangled = self.bb.get(keys.FORCE_VERDICT) == ENTANGLED
        self.feedback_message = (
            "recovery off" if not self.recovery_enabled else ("still entangled" if entangled else "came out alone")
        )
        return Status.SUCCESS if (self.recovery_enabled and entangled) else Status.FAILURE


class NothingHeld(CellBehaviour):
    """SUCCESS (and result `dropped`) when the harness was lost on the way: nothing to place."""

    READS = (keys.FORCE_VERDICT,)
    WRITES = (keys.RESULT,)

    def step(self) -> Status:
        if self.bb.get(keys.FORCE_VERDICT) == DROPPED:
            self.bb.set(keys.RESULT, "dropped", overwrite=True)
            return Status.SUCCESS
        return Status.FAILURE


class CarryTo(MoveArm):
    """Carry what the gripper holds to the output bin (`place`) or back over the bin (`recover`)."""

    WRITES = (keys.RESULT,)

    def __init__(self, arm, kind: str, geometry: primitives.PickGeometry, bin_center_xy_m, name: str):
        super().__init__(name, arm)
        self.kind = kind
        self.geometry = geometry
        self.bin_center_xy_m = bin_center_xy_m

    def make_motion(self):
        start = self.arm.tcp_pose()
        if self.kind == "place":
            return primitives.place(start, self.geometry)
        return primitives.recover(start, self.bin_center_xy_m, self.geometry)

    def step(self) -> Status:
        status = super().step()
        if status is Status.SUCCESS:
            self.bb.set(keys.RESULT, "placed" if self.kind == "place" else "recovered", overwrite=True)
        return status


class ClearOfBin(MoveArm):
    """Out of the camera's view (`primitives.clear_of_bin`) before the next capture: after a put-back, a
    harness lost on the way, or a grasp that closed on nothing."""

    def __init__(self, arm, geometry: primitives.PickGeometry, name: str = "clear of bin"):
        super().__init__(name, arm)
        self.geometry = geometry

    def make_motion(self):
        return primitives.clear_of_bin(self.arm.tcp_pose(), self.geometry)


def place_or_recover(arm, gripper, geometry, bin_center_xy_m, recovery_enabled: bool) -> py_trees.behaviour.Behaviour:
    """Selector: nothing held -> open, clear of the bin; entangled and recovery on -> put back, clear of the
    bin; otherwise place."""
    dropped = py_trees.composites.Sequence(
        "dropped",
        memory=True,
        children=[
            NothingHeld("dropped?"),
            OpenGripper(gripper, name="release"),  # a wrist verdict: what the fingers may still hold falls back in
            ClearOfBin(arm, geometry),
        ],
    )
    recover = py_trees.composites.Sequence(
        "recover",
        memory=True,
        children=[
            ShouldRecover(recovery_enabled),
            CarryTo(arm, "recover", geometry, bin_center_xy_m, name="put back"),
            OpenGripper(gripper, name="release"),
            ClearOfBin(arm, geometry),
        ],
    )
    place = py_trees.composites.Sequence(
        "place",
        memory=True,
        children=[
            CarryTo(arm, "place", geometry, bin_center_xy_m, name="carry to output"),
            OpenGripper(gripper, name="drop"),
        ],
    )
    return py_trees.composites.Selector("place or recover", memory=True, children=[dropped, recover, place])
