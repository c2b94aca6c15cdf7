"""The pick tree: capture -> plan -> grasp -> lift -> helix -> [spin] -> force check -> place | recover."""

from __future__ import annotations

import py_trees

from behaviors.disentangle import Helix, Lift, Spin
from behaviors.finish import ClearOfBin, place_or_recover
from behaviors.force_check import ForceCheck
from behaviors.grasp import Approach, CloseGripper, Descend, OpenGripper
from behaviors.perception import Capture, PlanPick
from cell.config import CellConfig
from cell.safety import SafetySupervisor
from hal.interfaces import Arm, Backend
from hal.primitives import PickSteps, pose_of
from policy.plan import Policy


def build_pick_tree(
    config: CellConfig, backend: Backend, policy: Policy, arm: Arm | None = None
) -> py_trees.behaviour.Behaviour:
    """One pick attempt as a sequence with memory; the runner ticks it again for the next attempt.

    `arm` is what the behaviours command: the runner passes the safety supervisor wrapping
    the backend's arm, so nothing reaches the hardware unchecked.
    """
    arm = arm or backend.arm
    gripper, wrist, clock = backend.gripper, backend.wrist, backend.clock
    ft_timeout_s = config.force_check.read_timeout_s
    bin_center_xy_m = (config.bin.center_x_m, config.bin.center_y_m)

    def reach(grasp, action):  # the whole attempt planned (and fenced) before the policy commits to it
        return arm.pick_problem(PickSteps(pose_of(grasp), action, config.helix, config.pick, bin_center_xy_m))

    close = py_trees.composites.Sequence(
        "grasp",
        memory=True,
        children=[
            OpenGripper(gripper, name="open"),
            Approach(arm, config.pick),
            Descend(arm),
            CloseGripper(gripper),
        ],
    )
    # closed on nothing: open (a thin cable the width reading missed falls back) and out of the bin before the
    # attempt ends, so that the next frame is not taken with the arm down in the pile, hiding it from the camera;
    # the attempt still fails (holding False: an empty grasp)
    leave = py_trees.composites.Sequence(
        "leave",
        memory=True,
        children=[
            OpenGripper(gripper, name="reopen"),
            ClearOfBin(arm, config.pick, name="leave bin"),
        ],
    )
    grasp = py_trees.composites.Selector(
        "grasp or leave",
        memory=True,
        children=[
            close,
            py_trees.decorators.SuccessIsFailure("empty grasp", leave),
        ],
    )
    return py_trees.composites.Sequence(
        "pick",
        memory=True,
        children=[
            Capture(backend.camera, config.camera.capture_timeout_s),
            PlanPick(
                policy,
                clock,
                config.camera.max_frame_age_s,
                last_motion_end_s=(lambda: arm.last_motion_end_s) if isinstance(arm, SafetySupervisor) else None,
                reach=reach,
            ),
            grasp,
            Lift(arm, wrist, config.helix, ft_timeout_s),
            Helix(arm, wrist, config.helix, ft_timeout_s),
            Spin(arm, wrist, config.helix, ft_timeout_s),
            ForceCheck(wrist, gripper, clock, config.force_check),
            place_or_recover(arm, gripper, config.pick, bin_center_xy_m, config.task.recovery),
        ],
    )
