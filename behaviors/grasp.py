"""Approach, descend and close on the planned grasp."""

from __future__ import annotations

from py_trees.common import Status

from behaviors import blackboard as keys
from behaviors.base import CellBehaviour, MoveArm
from hal import primitives
from hal.interfaces import Gripper


class Approach(MoveArm):
    READS = (keys.PLAN,)
    WRITES = (keys.GRASP_POSE,)

    def __init__(self, arm, geometry: primitives.PickGeometry, name: str = "approach"):
        super().__init__(name, arm)
        self.geometry = geometry

    def make_motion(self):
        grasp = primitives.pose_of(self.bb.get(keys.PLAN).grasp)
        self.bb.set(keys.GRASP_POSE, grasp, overwrite=True)
        return primitives.approach(self.arm.tcp_pose(), grasp, self.geometry)


class Descend(MoveArm):
    READS = (keys.GRASP_POSE,)

    def __init__(self, arm, name: str = "descend"):
        super().__init__(name, arm)

    def make_motion(self):
        return primitives.descend(self.bb.get(keys.GRASP_POSE))


class GripperAction(CellBehaviour):
    """Open or close the gripper and wait (tick by tick) until the fingers stop."""

    def __init__(self, gripper: Gripper, close: bool, name: str):
        self.gripper = gripper
        self.close = close
        self._commanded = False
        super().__init__(name)

    def initialise(self) -> None:
        self._commanded = False

    def step(self) -> Status:
        if not self._commanded:
            (self.gripper.close if self.close else self.gripper.open)()
            self._commanded = True
        if self.gripper.is_moving():
            return Status.RUNNING
        return self.finished()

    def finished(self) -> Status:
        return Status.SUCCESS


class CloseGripper(GripperAction):
    """Close and report whether the fingers stopped on something. Empty is FAILURE, not a fault."""

    WRITES = (keys.HOLDING,)

    def __init__(self, gripper: Gripper, name: str = "close"):
        super().__init__(gripper, close=True, name=name)

    def finished(self) -> Status:
        holding = self.gripper.is_holding()
        self.bb.set(keys.HOLDING, holding, overwrite=True)
        if not holding:
            self.feedback_message = f"closed on nothing (width {self.gripper.width_m() * 1000:.1f} mm)"
            return Status.FAILURE
        self.feedback_message = f"holding, width {self.gripper.width_m() * 1000:.1f} mm"
        return Status.SUCCESS


class OpenGripper(GripperAction):
    def __init__(self, gripper: Gripper, name: str = "open"):
        super().__init__(gripper, close=False, name=name)
