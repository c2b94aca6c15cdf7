"""The NEXTAGE Open left arm as the planner sees it: URDF, gripper TCP frame, base placement, limits.

`nextage_open.urdf` beside this module holds the joint frames and position limits of the README's joint
table (kinematics only). The gripper is not in the URDF: `load_arm_model` adds the fixed frame LARM_TCP
from `NextageConfig.tcp_offset_m`. Everything the cell config may change lives in `NextageConfig`.

Frames. The cell frame has z up from the bin floor. The robot's WAIST frame (x forward, y to the robot's
left, z up) sits at `T_cell_base` in it. The tool frame LARM_TCP has its z axis along the approach
direction (out of the fingers) and its x axis along the finger closing direction; a `TcpPose`
(x, y, z, yaw) is the tool pointing straight down, z_tool = -z_cell, with x_tool at `yaw` about z_cell.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import pinocchio as pin

from core.poses import TcpPose

URDF_PATH = Path(__file__).with_name("nextage_open.urdf")

CHEST_JOINT_NAME = "CHEST_JOINT0"
LARM_JOINT_NAMES = tuple(f"LARM_JOINT{i}" for i in range(6))
LIMITED_JOINT_NAMES = (CHEST_JOINT_NAME, *LARM_JOINT_NAMES)  # the order of NextageConfig's limit tuples
WRIST_FRAME_NAME = "LARM_JOINT5_Link"
TCP_FRAME_NAME = "LARM_TCP"

# Hardware maxima of the joint speeds, from Kawada's OpenHRP model of the NEXTAGE Open (NX01C) that
# hrpsys loads: tork-a/rtmros_nextage, nextage_description/models/main.wrl, `uvlimit` of each joint
# (CHEST 110, LARM 172, 133, 229, 264, 224, 300 deg/s). The public URDF's 0.5 rad/s is a placeholder.
HARDWARE_MAX_VELOCITY_RAD_S = (1.91986, 3.00197, 2.32129, 3.99680, 4.60767, 3.90954, 5.23599)

# The paper's lab started from this pose (deg): chest 0, head 0 0, rarm -10 -25.7 -127.5 0 0 0,
# larm 23 -25.7 -127.5 -7 0 0. Joints the planner does not move rest here in the model.
PAPER_INITIAL_POSE_DEG = {
    "CHEST_JOINT0": 0.0,
    "HEAD_JOINT0": 0.0,
    "HEAD_JOINT1": 0.0,
    "RARM_JOINT0": -10.0,
    "RARM_JOINT1": -25.7,
    "RARM_JOINT2": -127.5,
    "RARM_JOINT3": 0.0,
    "RARM_JOINT4": 0.0,
    "RARM_JOINT5": 0.0,
    "LARM_JOINT0": 23.0,
    "LARM_JOINT1": -25.7,
    "LARM_JOINT2": -127.5,
    "LARM_JOINT3": -7.0,
    "LARM_JOINT4": 0.0,
    "LARM_JOINT5": 0.0,
}

# Tool frame in LARM_JOINT5_Link: the hand extends along the wrist's -x axis (README: with the wrist
# x axis pointing up the fingers point down), so z_tool = -x_wrist; the fingers close along z_wrist,
# which makes the paper's wrist orientation rpy = (-180, -90, yaw) deg a TcpPose of yaw `yaw`.
R_WRIST_TOOL = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
# A TcpPose of yaw 0: x_tool along x_cell, z_tool along -z_cell.
R_DOWN = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class NextageConfig:
    """Every number of the NEXTAGE backend's motion planning, filled field by field from TOML.

    Limit tuples hold one value per joint of LIMITED_JOINT_NAMES (CHEST_JOINT0, LARM_JOINT0..5), so that
    switching `use_chest_joint` needs no other change; the chest's value is unused while it is off.
    """

    # --- where the robot stands: its WAIST frame in the cell frame ---
    # Chosen by search, not taken from the paper. The paper's numbers read as WAIST coordinates (README)
    # would put the robot at the identity, but with this joint table a vertical tool there reaches little
    # of the 4 pi helix and none of the bin's far half near the floor. The default below
    # stands the robot 6 cm forward, 15 cm to the right, its WAIST 15 cm above the bin floor and turned
    # 0.3 rad clockwise, so that the bin and the helix lie in front of it and to its left, under the
    # left shoulder: over a grid of candidates, the most (grasp, action) pairs over the bin plan from it.
    # The arm alone reaches no grasp far beyond the bin centre together with the helix, and its wrist roll
    # (+-163 deg) cannot hold the +-90 deg spin at every grasp yaw; with use_chest_joint = true,
    # chest_assisted_config() plans every action from every grasp inside the walls (tested).
    base_x_m: float = 0.06
    base_y_m: float = -0.15
    base_z_m: float = 0.15
    base_yaw_rad: float = -0.3

    # --- the gripper ---
    tcp_offset_m: float = 0.17  # wrist flange (LARM_JOINT5_Link) to the fingertip centre, along -x_wrist
    # (the paper's two-finger hands: 0.16-0.19 m, README)

    # --- joints ---
    # Let IK turn the chest too (7 joints). Off by default: the controller bridge plays the `larm` group
    # only (hal/nextage/arm.py); on, the chest both extends the reach and takes the spin's excess yaw.
    use_chest_joint: bool = False  # off: the chest holds chest_rad
    chest_rad: float = 0.0
    # Half the hardware maxima (HARDWARE_MAX_VELOCITY_RAD_S): a conservative working speed for pulling
    # a harness out of a bin next to people; raise it towards the maxima once the cell is proven.
    velocity_limits_rad_s: tuple[float, ...] = tuple(round(0.5 * v, 4) for v in HARDWARE_MAX_VELOCITY_RAD_S)
    # Assumption: no public figure exists for the NEXTAGE's joint accelerations (hrpsys limits speeds
    # only). These bring every joint to its working speed above in about a third of a second; with them
    # the helix takes about as long as the paper's uniform-speed motions (tests/benchmark: motion.py).
    acceleration_limits_rad_s2: tuple[float, ...] = (3.0, 4.5, 3.5, 6.0, 7.0, 6.0, 8.0)
    joint_limit_margin_rad: float = 0.02  # IK stays this far inside the URDF position limits
    # Lab start pose, LARM_JOINT0..5 (PAPER_INITIAL_POSE_DEG); where a cell starts and what IK falls back to.
    home_larm_rad: tuple[float, ...] = tuple(
        round(math.radians(PAPER_INITIAL_POSE_DEG[n]), 6) for n in LARM_JOINT_NAMES
    )

    # --- controller timing ---
    control_period_s: float = 0.005  # hrpsys runs its servo loop at 200 Hz; limits are checked at this rate
    sample_period_s: float = 0.02  # trajectories go to playPatternOfGroup as points this far apart

    # --- IK ---
    ik_position_tolerance_m: float = 1e-4
    ik_orientation_tolerance_rad: float = 1e-3
    ik_max_iterations: int = 40  # per waypoint; a warm start along a dense path converges in 2-4
    ik_restarts: int = 8  # random restarts when one pose is solved from a cold seed (not along a path)
    path_step_m: float = 0.02  # Cartesian waypoints are interpolated this densely (position ...)
    path_step_rad: float = math.radians(5.0)  # (... and yaw)
    max_joint_step_rad: float = 0.35  # a larger joint change between dense neighbours is an IK branch jump,
    # once the gap there has been halved this many times: a joint that turns fast but continuously (the
    # elbow meets its limit and the wrist makes up for it) passes in small steps; a change of branch does not
    path_halvings: int = 3
    allow_yaw_flip: bool = True  # a top-down two-finger grasp is the same grasp turned by pi

    # --- time parametrisation ---
    limit_tolerance: float = 0.01  # sampled velocities / accelerations may exceed a limit by this share
    toppra_grid_step_rad: float = 0.05  # toppra's grid: at most this much joint motion between gridpoints,
    toppra_knot_splits: int = 2  # and at least this many grid intervals between two dense waypoints
    toppra_min_grid_points: int = 20
    toppra_max_grid_points: int = 600

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, list):  # TOML arrays arrive as lists
                object.__setattr__(self, f.name, tuple(float(v) for v in value))
        self._check()

    def _check(self) -> None:
        def bad(name, why):
            raise ValueError(f"backend.nextage.{name}: {why} (got {getattr(self, name)!r})")

        n = len(LIMITED_JOINT_NAMES)
        for name in ("velocity_limits_rad_s", "acceleration_limits_rad_s2"):
            value = getattr(self, name)
            if len(value) != n:
                bad(name, f"needs {n} values, for {', '.join(LIMITED_JOINT_NAMES)}")
            if min(value) <= 0:
                bad(name, "every limit must be positive")
        for joint, v, v_max in zip(LIMITED_JOINT_NAMES, self.velocity_limits_rad_s, HARDWARE_MAX_VELOCITY_RAD_S):
            if v > v_max:
                bad("velocity_limits_rad_s", f"{joint} above its hardware maximum {v_max} rad/s")
        if len(self.home_larm_rad) != len(LARM_JOINT_NAMES):
            bad("home_larm_rad", f"needs {len(LARM_JOINT_NAMES)} values, LARM_JOINT0..5")
        if not 0.0 < self.tcp_offset_m < 0.5:
            bad("tcp_offset_m", "must be in (0, 0.5) m")
        for name in (
            "control_period_s",
            "sample_period_s",
            "ik_position_tolerance_m",
            "ik_orientation_tolerance_rad",
            "path_step_m",
            "path_step_rad",
            "max_joint_step_rad",
            "toppra_grid_step_rad",
        ):
            if not getattr(self, name) > 0:
                bad(name, "must be positive")
        if self.sample_period_s < self.control_period_s:
            bad("sample_period_s", f"must not be shorter than control_period_s={self.control_period_s}")
        if self.toppra_knot_splits < 1:
            bad("toppra_knot_splits", "must be at least 1")
        for name in ("ik_max_iterations", "toppra_min_grid_points"):
            if getattr(self, name) < 2:
                bad(name, "must be at least 2")
        for name in ("ik_restarts", "path_halvings"):
            if getattr(self, name) < 0:
                bad(name, "must be >= 0")
        if self.toppra_max_grid_points < self.toppra_min_grid_points:
            bad("toppra_max_grid_points", f"must be >= toppra_min_grid_points={self.toppra_min_grid_points}")
        if not 0.0 <= self.limit_tolerance < 0.2:
            bad("limit_tolerance", "must be in [0, 0.2)")
        if not 0.0 <= self.joint_limit_margin_rad < 0.2:
            bad("joint_limit_margin_rad", "must be in [0, 0.2) rad")

    @property
    def active_joint_names(self) -> tuple[str, ...]:
        """The joints the planner moves, in the order of its joint vectors."""
        return ((CHEST_JOINT_NAME,) if self.use_chest_joint else ()) + LARM_JOINT_NAMES

    def active_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(velocity, acceleration) limits of the active joints."""
        keep = [LIMITED_JOINT_NAMES.index(n) for n in self.active_joint_names]
        return (np.array(self.velocity_limits_rad_s)[keep], np.array(self.acceleration_limits_rad_s2)[keep])

    def home_q(self) -> np.ndarray:
        """The start pose as an active joint vector."""
        chest = (self.chest_rad,) if self.use_chest_joint else ()
        return np.array(chest + tuple(self.home_larm_rad))

    def T_cell_base(self) -> pin.SE3:
        return pin.SE3(rot_z(self.base_yaw_rad), np.array([self.base_x_m, self.base_y_m, self.base_z_m]))


def chest_assisted_config(**changes) -> NextageConfig:
    """The configuration that plans all seven actions over the default bin: the chest joint on and the
    robot 12 cm forward, 10 cm to the right, WAIST 5 cm above the bin floor (tests/test_nextage_trajectory.py).
    It needs a bridge that plays the torso and larm groups in step."""
    placement = dict(use_chest_joint=True, base_x_m=0.12, base_y_m=-0.10, base_z_m=0.05, base_yaw_rad=0.0)
    return NextageConfig(**{**placement, **changes})


def load_arm_model(tcp_offset_m: float) -> tuple[pin.Model, int]:
    """The NEXTAGE model from the project URDF with the gripper TCP frame added; (model, TCP frame id)."""
    model = pin.buildModelFromUrdf(str(URDF_PATH))
    wrist_id = model.getFrameId(WRIST_FRAME_NAME)
    wrist = model.frames[wrist_id]
    T_wrist_tool = pin.SE3(R_WRIST_TOOL, np.array([-tcp_offset_m, 0.0, 0.0]))
    tcp_id = model.addFrame(
        pin.Frame(TCP_FRAME_NAME, wrist.parentJoint, wrist_id, wrist.placement * T_wrist_tool, pin.FrameType.OP_FRAME)
    )
    return model, tcp_id


def reference_configuration(model: pin.Model, chest_rad: float = 0.0) -> np.ndarray:
    """A full configuration of `model` at the paper's lab start pose, with the chest at `chest_rad`."""
    q = pin.neutral(model)
    for name, deg in PAPER_INITIAL_POSE_DEG.items():
        if model.existJointName(name):
            q[model.joints[model.getJointId(name)].idx_q] = math.radians(deg)
    q[model.joints[model.getJointId(CHEST_JOINT_NAME)].idx_q] = chest_rad
    return q


def tool_target(pose: TcpPose) -> pin.SE3:
    """The full tool pose of a TcpPose: pointing straight down, fingers closing along `yaw`."""
    return pin.SE3(rot_z(pose.yaw_rad) @ R_DOWN, np.array([pose.x_m, pose.y_m, pose.z_m]))


def tcp_pose_of(T_tool: pin.SE3) -> TcpPose:
    """The TcpPose of a tool pose (yaw of the closing direction projected on the horizontal plane)."""
    R = T_tool.rotation
    x, y, z = T_tool.translation
    return TcpPose(float(x), float(y), float(z), math.atan2(R[1, 0], R[0, 0]))


def tool_tilt_rad(T_tool: pin.SE3) -> float:
    """Angle between the tool's approach axis and straight down."""
    R = T_tool.rotation
    return math.atan2(math.hypot(R[0, 2], R[1, 2]), -R[2, 2])


def rot_z(angle_rad: float) -> np.ndarray:
    """Rotation by `angle_rad` about z."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
