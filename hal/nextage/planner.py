"""Cartesian motion -> timed joint trajectory for the NEXTAGE left arm; shared by the robot and the simulator.

`NextagePlanner.plan(motion, q_start)` densifies the motion's TCP waypoints in Cartesian space (position
linear, yaw linear, a few cm / degrees apart) so that the joints follow the Cartesian path and not a
joint-space chord, solves IK along it warm-started from `q_start` (every waypoint checked, branch jumps
refused), and times the joint path with toppra under the configured limits.

Yaw flips. A two-finger top-down grasp at yaw and at yaw + pi is the same grasp. For motions that end
wherever the gripper may be turned freely (FLIP_FREE_KINDS: approach, place, recover, home) the planner
tries more than one. For `approach` it keeps the one from which more of the seven actions can follow: it looks
ahead (lift, each helix angle, each spin of core.actions, with `lookahead_helix`) from both, because
the wrist roll (LARM_JOINT5, +-163 deg) cannot hold a +-90 deg spin at every grasp yaw, and which of
the two grasps can depends on where the helix ends. Ties go to the one with more wrist-roll room.
The endings (place, recover, home) let go at their end, so their final yaw is free: they keep the grasp
yaw unless that leaves the wrist roll near its limit, and then turn by pi or pi/2 on the way over.
Motions done while holding the harness for the action (descend, lift, helix, spin, waypoints) keep the
rotation the primitive asks for: their yaws are shifted as a whole by the multiple of pi that matches
the gripper's actual yaw, so a spin from a flipped grasp still turns by exactly +theta_S and -theta_S.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from core.actions import ACTIONS, Action
from core.poses import TcpPose
from hal import primitives
from hal.errors import DeviceFault, Unreachable
from hal.nextage.ik import DlsIkSolver, IkParams
from hal.nextage.model import (
    CHEST_JOINT_NAME,
    R_DOWN,
    NextageConfig,
    load_arm_model,
    reference_configuration,
    rot_z,
    tcp_pose_of,
    tool_target,
)
from hal.nextage.trajectory import JointLimits, JointTrajectory, TimingParams, time_parametrize
from hal.types import Motion

FLIP_FREE_KINDS = ("approach", "place", "recover", "home")
ENDING_KINDS = ("place", "recover", "home")  # the gripper lets go at their end: its final yaw is free
# an ending's end with less wrist-roll room than this is passed over for another final yaw: the next approach
# starts there, and from a wrist roll at its limit no grasp of another yaw may be reached
_ENDING_WRIST_ROOM_RAD = 0.5
_ENDING_TURNS_RAD = (0.0, math.pi, -math.pi, math.pi / 2, -math.pi / 2)  # the grasp yaw, its flips, quarter turns
WRIST_ROLL_JOINT = "LARM_JOINT5"
DEVICE = "arm"
# With the chest active: it moves as freely as an arm joint (a dearer chest left spins stuck at the
# wrist-roll limit), and is pulled back towards chest_rad in the null space so it does not drift.
_CHEST_WEIGHT = 1.0
_CHEST_POSTURE_GAIN = 0.05  # per IK step, share of the way back to chest_rad in the null space
_TO_GRASP_CACHE_SIZE = 32  # grasps remembered by the reach check (a plan considers about ten)


@dataclass(frozen=True)
class JointPath:
    """A motion's IK result: the start and one joint row per dense Cartesian pose."""

    motion: Motion
    poses: tuple[pin.SE3, ...]  # dense tool targets in the cell frame, not counting the start
    waypoint_of_pose: tuple[int, ...]  # which motion waypoint each dense pose leads to
    joints_rad: np.ndarray  # (1 + len(poses), n): q_start, then the solution of every dense pose
    yaws_rad: tuple[float, ...]  # the motion's waypoint yaws as planned (after any flip)


class NextagePlanner:
    """`lookahead_helix`: the helix the cell runs (the paper's by default), used to pick the grasp flip;
    None picks by wrist-roll room alone."""

    def __init__(
        self,
        config: NextageConfig = NextageConfig(),
        lookahead_helix: primitives.HelixParams | None = primitives.HelixParams(),
    ):
        self.config = config
        self.lookahead_helix = lookahead_helix
        self.model, self.tcp_frame_id = load_arm_model(config.tcp_offset_m)
        self.joint_names = config.active_joint_names
        self.T_cell_base = config.T_cell_base()
        q_reference = reference_configuration(self.model, config.chest_rad)
        idx_q = [self.model.joints[self.model.getJointId(n)].idx_q for n in self.joint_names]
        lower = self.model.lowerPositionLimit[idx_q].copy()
        upper = self.model.upperPositionLimit[idx_q].copy()
        velocity, acceleration = config.active_limits()
        self.limits = JointLimits(lower, upper, velocity, acceleration)
        chest = np.array([n == CHEST_JOINT_NAME for n in self.joint_names])
        margin = config.joint_limit_margin_rad
        self.ik = DlsIkSolver(
            self.model,
            self.tcp_frame_id,
            self.joint_names,
            q_reference,
            IkParams(
                position_tolerance_m=config.ik_position_tolerance_m,
                orientation_tolerance_rad=config.ik_orientation_tolerance_rad,
                max_iterations=config.ik_max_iterations,
                restarts=config.ik_restarts,
                max_joint_step_rad=config.max_joint_step_rad,
            ),
            lower=lower + margin,
            upper=upper - margin,
            device=DEVICE,
            joint_weights=np.where(chest, _CHEST_WEIGHT, 1.0),
            posture_gains=np.where(chest, _CHEST_POSTURE_GAIN, 0.0),
            q_posture=np.where(chest, config.chest_rad, 0.0),
        )
        self.timing = TimingParams(
            sample_period_s=config.sample_period_s,
            check_period_s=config.control_period_s,
            tolerance=config.limit_tolerance,
            grid_step_rad=config.toppra_grid_step_rad,
            knot_splits=config.toppra_knot_splits,
            min_grid_points=config.toppra_min_grid_points,
            max_grid_points=config.toppra_max_grid_points,
        )
        self._wrist_roll = self.joint_names.index(WRIST_ROLL_JOINT)
        # the way to a grasp does not depend on the action that follows: a reach check over the seven actions
        # of one grasp plans it once (planning is deterministic; failures are remembered too)
        self._to_grasp_cache: OrderedDict[tuple, list | Exception] = OrderedDict()

    # --- kinematics in the cell frame

    @property
    def home_q(self) -> np.ndarray:
        """The start pose (NextageConfig.home_larm_rad, and chest_rad when the chest is active)."""
        return self.config.home_q()

    q_home = home_q  # the name the simulator's motion source asks for

    def tool_pose(self, q: np.ndarray) -> pin.SE3:
        """The tool frame (LARM_TCP) in the cell frame."""
        return self.T_cell_base * self.ik.forward(np.asarray(q, dtype=float))

    def tcp_pose(self, q: np.ndarray) -> TcpPose:
        """Forward kinematics to the cell frame: the TCP position and the yaw of the closing direction."""
        return tcp_pose_of(self.tool_pose(q))

    def solve_pose(self, pose: TcpPose, q_seed: np.ndarray | None = None) -> np.ndarray:
        """Joints for one TcpPose (or its flip) from a cold seed, e.g. to start a simulation at a grasp."""
        seed = self.home_q if q_seed is None else np.asarray(q_seed, dtype=float)
        yaws = (pose.yaw_rad, pose.yaw_rad + math.pi) if self.config.allow_yaw_flip else (pose.yaw_rad,)
        solutions = []
        for yaw in yaws:
            target = self.T_cell_base.actInv(tool_target(TcpPose(pose.x_m, pose.y_m, pose.z_m, yaw)))
            solution = self.ik.solve(target, seed)
            if solution.converged:
                solutions.append(solution.q)
        if not solutions:
            raise Unreachable(
                DEVICE, f"pose {pose.as_list()} has no IK solution within the joint limits", waypoint_index=0
            )
        return max(solutions, key=self._grasp_preference)

    # --- planning

    def plan(self, motion: Motion, q_start: np.ndarray) -> JointTrajectory:
        """The timed joint trajectory of `motion` from joints `q_start`; raises `Unreachable` before moving."""
        return self.time(self.solve_motion(motion, q_start))

    def plan_action(
        self, grasp: TcpPose, action: Action, helix: primitives.HelixParams, q_grasp: np.ndarray
    ) -> list[tuple[Motion, JointTrajectory]]:
        """Lift, helix and spin of `action` from joints `q_grasp` at `grasp`, built as the behaviours build
        them (the lift from the grasp pose, helix and spin from the arm's pose after the motion before)."""
        steps = primitives.PickSteps(grasp, action, helix, primitives.PickGeometry(), (0.0, 0.0)).action_steps()
        return self.plan_chain(steps, q_grasp)

    def plan_pick(self, pick: primitives.PickSteps, q_start: np.ndarray) -> list[tuple[Motion, JointTrajectory]]:
        """Every motion of a pick attempt from joints `q_start`: to the grasp, the action, both endings (place;
        recover and clear of the bin) from the action's end, and the way out should the grasp close on nothing.
        Raises `Unreachable` / `DeviceFault` on the first that fails."""
        planned, leave = self._plan_to_grasp(pick, q_start)
        planned += self.plan_chain(pick.action_steps(), planned[-1][1].end)
        q_end = planned[-1][1].end
        for chain in pick.endings():
            planned += self.plan_chain(chain, q_end)
        return planned + leave

    def _plan_to_grasp(
        self, pick: primitives.PickSteps, q_start: np.ndarray
    ) -> tuple[list[tuple[Motion, JointTrajectory]], list[tuple[Motion, JointTrajectory]]]:
        """The way to the grasp and, from there, out of the bin after an empty grasp: the same for every action."""
        q_start = np.asarray(q_start, dtype=float)
        key = (pick.grasp, pick.geometry, q_start.tobytes())
        if key not in self._to_grasp_cache:
            try:
                to_grasp = self.plan_chain(pick.to_grasp(), q_start)
                self._to_grasp_cache[key] = to_grasp, self.plan_chain(pick.after_empty_grasp(), to_grasp[-1][1].end)
            except (Unreachable, DeviceFault) as problem:
                self._to_grasp_cache[key] = problem
            if len(self._to_grasp_cache) > _TO_GRASP_CACHE_SIZE:
                self._to_grasp_cache.popitem(last=False)
        planned = self._to_grasp_cache[key]
        if isinstance(planned, Exception):
            raise planned.with_traceback(None)  # raised again for each action: do not pile up tracebacks
        to_grasp, leave = planned
        return list(to_grasp), list(leave)

    def clear_plan_cache(self) -> None:
        self._to_grasp_cache.clear()

    def pick_problem(self, pick: primitives.PickSteps, q_start: np.ndarray) -> str | None:
        """Why `plan_pick` fails from joints `q_start` (the planner's own words), or None if it plans."""
        try:
            self.plan_pick(pick, q_start)
        except (Unreachable, DeviceFault) as problem:
            return str(problem)
        return None

    def plan_chain(
        self, steps: list[primitives.MotionStep], q_start: np.ndarray
    ) -> list[tuple[Motion, JointTrajectory]]:
        """Each step's motion built from the pose where the one before ends (forward kinematics), planned."""
        planned, q = [], np.asarray(q_start, dtype=float)
        for make in steps:
            motion = make(self.tcp_pose(q))
            trajectory = self.plan(motion, q)
            planned.append((motion, trajectory))
            q = trajectory.end
        return planned

    def time(self, path: JointPath) -> JointTrajectory:
        return time_parametrize(path.joints_rad, self.joint_names, self.limits, self.timing, device=DEVICE)

    def solve_motion(self, motion: Motion, q_start: np.ndarray) -> JointPath:
        """IK along the densified motion; an approach takes the better of the two grasp yaws, an ending
        (`_solve_ending`) a final yaw that leaves the wrist room."""
        q_start = np.asarray(q_start, dtype=float)
        if q_start.shape != (len(self.joint_names),):
            raise ValueError(f"q_start must have {len(self.joint_names)} joints ({', '.join(self.joint_names)})")
        # a read-back a hair outside a limit (encoder noise) starts from the limit
        q_start = np.clip(q_start, self.limits.lower_rad, self.limits.upper_rad)
        T_start = self.tool_pose(q_start)
        start_yaw = tcp_pose_of(T_start).yaw_rad
        if motion.kind in ENDING_KINDS:
            return self._solve_ending(motion, T_start, q_start, start_yaw)
        candidates = _yaw_candidates(motion, start_yaw, self.config.allow_yaw_flip)
        solved, first_error = [], None
        for yaws in candidates:
            try:
                solved.append(self._solve_with_yaws(motion, yaws, T_start, q_start))
            except Unreachable as error:
                first_error = first_error or error
            if solved and motion.kind != "approach":
                break  # the first that works; only an approach compares the two
        if not solved:
            raise first_error
        if len(solved) == 1:
            return solved[0]
        return max(solved, key=lambda path: self._grasp_preference(path.joints_rad[-1]))

    def _solve_ending(self, motion: Motion, T_start: pin.SE3, q_start: np.ndarray, start_yaw: float) -> JointPath:
        """A place, put-back or clear of the bin, which rises first at the yaw it holds: the first final yaw
        (turned on the way over, `_ENDING_TURNS_RAD`) that leaves the wrist roll room for the next approach,
        else the one that leaves it most. Measured in the sim's Table V, a place kept at the grasp yaw ended
        twice in 16 runs with the wrist roll and the elbow at their limits, and no grasp planned from there."""
        nearest = _yaw_candidates(motion, start_yaw, self.config.allow_yaw_flip)[0]  # the rise keeps the yaw held
        best, best_room, first_error = None, -math.inf, None
        for turn in _ENDING_TURNS_RAD if len(nearest) > 1 else (0.0,):
            yaws = nearest[:1] + [yaw + turn for yaw in nearest[1:]]
            try:
                path = self._solve_with_yaws(motion, yaws, T_start, q_start)
            except Unreachable as error:
                if error.waypoint_index == 0:
                    raise  # the rise, which every turn shares, does not plan
                first_error = first_error or error
                continue
            room = self._wrist_room(path.joints_rad[-1])
            if room >= _ENDING_WRIST_ROOM_RAD:
                return path
            if room > best_room:
                best, best_room = path, room
        if best is None:
            raise first_error
        return best

    def _solve_with_yaws(self, motion: Motion, yaws: list[float], T_start: pin.SE3, q_start: np.ndarray) -> JointPath:
        poses, owner = densify(T_start, motion.waypoints, yaws, self.config.path_step_m, self.config.path_step_rad)
        targets = [self.T_cell_base.actInv(T) for T in poses]
        try:
            solved, source, joints = self.ik.solve_refined_path(targets, q_start, self.config.path_halvings)
        except Unreachable as error:
            k = owner[error.waypoint_index]
            waypoint = motion.waypoints[k]
            raise Unreachable(
                DEVICE,
                f"{motion.kind} waypoint {k} {waypoint.as_list()} (yaw planned "
                f"{yaws[k]:.3f} rad): dense pose {error.waypoint_index} of {len(poses)}: "
                f"{error.message}",
                waypoint_index=k,
            ) from None
        return JointPath(
            motion,
            tuple(self.T_cell_base * T for T in solved),
            tuple(owner[i] for i in source),
            np.vstack((q_start, joints)),
            tuple(yaws),
        )

    def _grasp_preference(self, q: np.ndarray) -> tuple[int, float]:
        """(actions that can follow from q, wrist-roll room): the larger, the better a grasp configuration."""
        return (self.actions_possible_from(q) if self.lookahead_helix is not None else 0, self._wrist_room(q))

    def actions_possible_from(self, q: np.ndarray) -> int:
        """How many of the seven actions plan from joints q at (or right above) a grasp: lift to h_0,
        then each action's helix and spin, built as the behaviours build them. IK only, no timing."""
        helix = self.lookahead_helix or primitives.HelixParams()
        here = self.tcp_pose(q)
        try:
            q_lifted = self.solve_motion(primitives.lift(here, helix), q).joints_rad[-1]
        except Unreachable:
            return 0
        lifted = self.tcp_pose(q_lifted)
        helix_ends = self._helix_ends(lifted, q_lifted, helix, sorted({a.helix_angle_rad for a in ACTIONS}))
        possible = 0
        for action in ACTIONS:
            q_end = helix_ends.get(action.helix_angle_rad)
            if q_end is None:
                continue
            if action.has_spin:
                try:
                    self.solve_motion(primitives.spin_motion(self.tcp_pose(q_end), action), q_end)
                except Unreachable:
                    continue
            possible += 1
        return possible

    def _helix_ends(
        self, lifted: TcpPose, q_lifted: np.ndarray, helix: primitives.HelixParams, angles_rad: list[float]
    ) -> dict[float, np.ndarray]:
        """Joints at the end of the helix for each angle that plans; one IK pass along the longest helix
        serves the shorter ones whose waypoints are its first ones (theta_H picks a stop on one H)."""
        ends = {0.0: q_lifted}
        if max(angles_rad) <= 0.0:
            return ends
        longest = Motion("helix", primitives.helix_path(lifted, helix, max(angles_rad)))
        try:
            path, reached = self.solve_motion(longest, q_lifted), len(longest.waypoints)
        except Unreachable as error:
            path, reached = None, error.waypoint_index
        for angle in angles_rad:
            if angle <= 0.0:
                continue
            waypoints = primitives.helix_path(lifted, helix, angle)
            n = len(waypoints)
            is_prefix = waypoints == longest.waypoints[:n]
            if is_prefix and path is not None:
                last_pose = max(i for i, k in enumerate(path.waypoint_of_pose) if k == n - 1)
                ends[angle] = path.joints_rad[1 + last_pose]
            elif is_prefix and n > reached:
                continue  # it holds the waypoint the longest one failed on
            else:
                try:
                    ends[angle] = self.solve_motion(Motion("helix", waypoints), q_lifted).joints_rad[-1]
                except Unreachable:
                    continue
        return ends

    def _wrist_room(self, q: np.ndarray) -> float:
        """How far the wrist roll is from its nearer limit."""
        j = self._wrist_roll
        return float(min(q[j] - self.ik.lower[j], self.ik.upper[j] - q[j]))


def densify(
    T_start: pin.SE3, waypoints, yaws: list[float], step_m: float, step_rad: float
) -> tuple[list[pin.SE3], list[int]]:
    """Vertical tool poses every `step_m` / `step_rad` along the waypoints (yaws as given), from T_start.

    Position and yaw are interpolated linearly, segment by segment. A start that is not pointing
    straight down (a home pose, say) is turned down over the first segment: its tilt shrinks to zero
    along it while the yaw turns linearly. Returns the poses and, for each, its waypoint's index.
    """
    start_yaw = tcp_pose_of(T_start).yaw_rad
    R_tilt = (rot_z(start_yaw) @ R_DOWN).T @ T_start.rotation  # what keeps the start from pointing down
    tilt = pin.log3(R_tilt)
    tilt_rad = float(np.linalg.norm(tilt))
    poses, owner = [], []
    p_prev, yaw_prev = T_start.translation, start_yaw
    for k, (waypoint, yaw) in enumerate(zip(waypoints, yaws)):
        p_next = waypoint.position
        rotation_rad = abs(yaw - yaw_prev) + (tilt_rad if k == 0 else 0.0)
        n = max(1, math.ceil(max(np.linalg.norm(p_next - p_prev) / step_m, rotation_rad / step_rad)))
        for i in range(1, n + 1):
            t = i / n
            R = rot_z(yaw_prev + t * (yaw - yaw_prev)) @ R_DOWN
            if k == 0 and tilt_rad > 1e-9:
                R = R @ pin.exp3((1.0 - t) * tilt)
            poses.append(pin.SE3(R, (1.0 - t) * p_prev + t * p_next))
            owner.append(k)
        p_prev, yaw_prev = p_next, yaw
    return poses, owner


def _yaw_candidates(motion: Motion, start_yaw: float, allow_flip: bool) -> list[list[float]]:
    """The waypoint yaw sequences worth trying, best guess first (see the module docstring)."""
    given = [w.yaw_rad for w in motion.waypoints]
    if motion.kind not in FLIP_FREE_KINDS:
        # one rigid shift by a multiple of pi: the gripper's actual yaw is the motion's last yaw (mod pi)
        period = math.pi if allow_flip else 2 * math.pi
        shift = period * round((start_yaw - given[-1]) / period)
        return [[y + shift for y in given]]
    period = math.pi if allow_flip else 2 * math.pi
    nearest, previous = [], start_yaw  # every waypoint turned the shortest way (mod pi) from the one before
    for y in given:
        previous = y + period * round((previous - y) / period)
        nearest.append(previous)
    if not allow_flip:
        return [nearest]
    # the other grasp: the trailing waypoints that share the final yaw (mod pi) turned by pi
    run_start = len(given) - 1
    while run_start > 0 and _same_mod_pi(given[run_start - 1], given[-1]):
        run_start -= 1
    before = start_yaw if run_start == 0 else nearest[run_start - 1]
    sign = -1.0 if nearest[run_start] >= before else 1.0  # the turn the other way round
    flipped = nearest[:run_start] + [y + sign * math.pi for y in nearest[run_start:]]
    return [nearest, flipped]


def _same_mod_pi(a: float, b: float) -> bool:
    d = (a - b) % math.pi
    return min(d, math.pi - d) < 1e-6
