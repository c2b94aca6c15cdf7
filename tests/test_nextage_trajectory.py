"""toppra timing under the limits, typed failures, and the NEXTAGE planner on the paper's primitives."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import toppra.algorithm

from core.actions import ACTIONS, action_by_name
from core.poses import TcpPose
from hal import primitives
from hal.errors import DeviceFault, Unreachable
from hal.geometry import BinGeometry
from hal.nextage import trajectory as trajectory_module
from hal.nextage.model import NextageConfig, chest_assisted_config
from hal.nextage.planner import NextagePlanner, densify
from hal.nextage.trajectory import JointLimits, TimingParams, check_trajectory, time_parametrize
from hal.types import Motion

LIMITS = JointLimits(
    lower_rad=[-2.0, -2.0, -2.0],
    upper_rad=[2.0, 2.0, 2.0],
    velocity_rad_s=[1.0, 0.5, 2.0],
    acceleration_rad_s2=[2.0, 1.0, 4.0],
)
NAMES = ("a", "b", "c")


def _cornered_path() -> np.ndarray:
    """Out along one joint, then sharply along another, densely sampled: the shape of a primitive's corner."""
    leg1 = np.linspace([0.0, 0.0, 0.0], [1.0, 0.0, 0.5], 30)
    leg2 = np.linspace([1.0, 0.0, 0.5], [1.0, 1.2, -0.5], 40)[1:]
    return np.vstack((leg1, leg2))


def _bent_path() -> np.ndarray:
    """A sharp bend that does not double back: timed as one spline, which bulges at the bend."""
    leg1 = np.linspace([0.0, 0.0, 0.0], [1.0, 0.0, 0.5], 30)
    leg2 = np.linspace([1.0, 0.0, 0.5], [1.1, 1.2, 0.6], 40)[1:]
    return np.vstack((leg1, leg2))


def _assert_within(trajectory, limits, tolerance=0.01):
    assert check_trajectory(trajectory, limits, tolerance) is None
    assert np.all(np.abs(trajectory.velocities_rad_s) <= limits.velocity_rad_s * (1 + tolerance) + 1e-9)
    assert np.all(np.abs(trajectory.accelerations_rad_s2) <= limits.acceleration_rad_s2 * (1 + tolerance) + 1e-9)
    assert np.all(trajectory.positions_rad >= limits.lower_rad) and np.all(trajectory.positions_rad <= limits.upper_rad)


@pytest.mark.parametrize("make_path", [_cornered_path, _bent_path])
def test_timed_trajectory_keeps_every_limit_at_every_sample(make_path):
    path = make_path()
    params = TimingParams(sample_period_s=0.02, check_period_s=0.005)
    trajectory = time_parametrize(path, NAMES, LIMITS, params)
    _assert_within(trajectory, LIMITS)
    np.testing.assert_allclose(trajectory.start, path[0], atol=1e-9)
    np.testing.assert_allclose(trajectory.end, path[-1], atol=1e-9)
    np.testing.assert_allclose(trajectory.velocities_rad_s[[0, -1]], 0.0, atol=1e-6)  # rest to rest
    steps = np.diff(trajectory.times_s)
    assert np.all(steps > 0) and np.all(steps[:-1] == pytest.approx(0.02)) and steps[-1] <= 1.25 * 0.02  # no sliver
    assert trajectory.duration_s == trajectory.times_s[-1]
    # the velocities are those of the positions (no separate, inconsistent spline)
    finite_difference = np.diff(trajectory.positions_rad, axis=0) / steps[:, None]
    mean_velocity = 0.5 * (trajectory.velocities_rad_s[1:] + trajectory.velocities_rad_s[:-1])
    assert np.max(np.abs(finite_difference - mean_velocity)) < 0.05
    # some joint runs at its limit somewhere (toppra is given 95 % of it): time-optimal, not merely safe
    assert np.max(np.abs(trajectory.velocities_rad_s) / LIMITS.velocity_rad_s) > 0.94


def test_a_path_that_turns_back_at_a_joint_limit_stays_inside_it():
    # the end of a spin: the wrist roll runs up to its limit and back; a spline through the turn swung
    # 0.1 mrad past it, so the path is cut there and each stretch timed from rest to rest
    out = np.linspace([0.0, 0.0, 0.0], [2.0, 0.1, 0.0], 25)
    back = np.linspace([2.0, 0.1, 0.0], [0.0, 0.15, 0.0], 31)[1:]
    trajectory = time_parametrize(np.vstack((out, back)), NAMES, LIMITS, TimingParams())
    _assert_within(trajectory, LIMITS)
    turn = int(np.argmax(trajectory.positions_rad[:, 0]))
    assert trajectory.positions_rad[turn, 0] == pytest.approx(2.0, abs=1e-3)
    assert np.abs(trajectory.velocities_rad_s[turn]).max() < 0.05  # it stops at the turn


def _path_into_a_held_limit() -> np.ndarray:
    """Joint a runs fast into 1.98 (an IK margin inside its 2.0 limit) and stays there while c turns fast:
    the kink a cubic spline through these rows swings past the limit (as the NEXTAGE elbow into the bin's
    near row, where the wrist turns to make up for it)."""
    run_in = np.linspace([0.5, 0.0, -1.5], [1.98, 0.1, -1.4], 11)
    held = run_in[-1] + np.arange(1, 8)[:, None] * np.array([0.0, 0.01, 0.3])
    return np.vstack((run_in, held))


def test_a_joint_held_at_its_limit_after_a_fast_run_in_stays_inside_the_range(monkeypatch):
    path = _path_into_a_held_limit()
    trajectory = time_parametrize(path, NAMES, LIMITS)
    _assert_within(trajectory, LIMITS)
    np.testing.assert_allclose(trajectory.start, path[0], atol=1e-9)
    np.testing.assert_allclose(trajectory.end, path[-1], atol=1e-9)
    # rows are added near the kink only
    rows, _, _ = trajectory_module._spline_inside_range(path, LIMITS)
    added = [q for q in rows if not np.any(np.all(np.isclose(path, q), axis=1))]
    assert 0 < len(added) <= 6
    for q in added:
        i = int(np.argmin(np.linalg.norm(path - q, axis=1)))
        assert 8 <= i <= 13  # around row 10, where the joint reaches its limit
    # a path of three rows, whose spline swings out between its two intervals, is mended the same way
    short = np.array([[0.0, 0.0, 0.0], [1.98, 0.2, 0.0], [1.98, 1.8, 0.0]])
    _assert_within(time_parametrize(short, NAMES, LIMITS), LIMITS)
    assert len(trajectory_module._spline_inside_range(short, LIMITS)[0]) > 3
    # a path the spline keeps inside the range comes back as it was
    np.testing.assert_array_equal(trajectory_module._spline_inside_range(_cornered_path(), LIMITS)[0], _cornered_path())
    # without the added rows the spline swings past the limit, and the timing is refused
    monkeypatch.setattr(trajectory_module, "_MAX_KNOT_ROUNDS", 0)
    with pytest.raises(DeviceFault, match="a position"):
        time_parametrize(path, NAMES, LIMITS)


def test_limits_hold_between_the_returned_samples_too():
    timed_params = TimingParams(sample_period_s=0.02, check_period_s=0.005)
    trajectory = time_parametrize(_bent_path(), NAMES, LIMITS, timed_params)
    fine = TimingParams(sample_period_s=0.001, check_period_s=0.001)
    finely = time_parametrize(_bent_path(), NAMES, LIMITS, fine)  # re-timed, checked every millisecond
    _assert_within(finely, LIMITS)
    assert finely.duration_s == pytest.approx(trajectory.duration_s, rel=0.05)


def test_default_toppra_spline_would_overshoot_and_is_not_used():
    # why the constant-acceleration parametrizer: toppra's default output breaks the acceleration limit here
    path = _bent_path()
    ss = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))))
    spline = toppra.SplineInterpolator(ss, path)
    constraints = [
        toppra.constraint.JointVelocityConstraint(LIMITS.velocity_rad_s),
        toppra.constraint.JointAccelerationConstraint(
            np.column_stack((-LIMITS.acceleration_rad_s2, LIMITS.acceleration_rad_s2))
        ),
    ]
    default = toppra.algorithm.TOPPRA(
        constraints, spline, gridpoints=np.linspace(0, ss[-1], 60), solver_wrapper="seidel"
    ).compute_trajectory(0, 0)
    times = np.linspace(0, default.duration, 2000)
    assert np.max(np.abs(default(times, 2)) / LIMITS.acceleration_rad_s2) > 1.05
    ours = time_parametrize(path, NAMES, LIMITS, TimingParams(min_grid_points=60, max_grid_points=60))
    _assert_within(ours, LIMITS)


def test_positions_between_samples_for_the_simulator():
    trajectory = time_parametrize(_cornered_path(), NAMES, LIMITS)
    np.testing.assert_allclose(trajectory.q_at(-1.0), trajectory.start)
    np.testing.assert_allclose(trajectory.q_at(trajectory.duration_s + 1.0), trajectory.q_end)
    t = 0.5 * (trajectory.times_s[3] + trajectory.times_s[4])
    np.testing.assert_allclose(trajectory.q_at(t), 0.5 * (trajectory.positions_rad[3] + trajectory.positions_rad[4]))


def test_a_standing_path_is_a_single_sample():
    trajectory = time_parametrize(np.zeros((4, 3)), NAMES, LIMITS)
    assert len(trajectory) == 1 and trajectory.duration_s == 0.0


def test_toppra_failure_becomes_unreachable(monkeypatch):
    def fail(self, sd_start, sd_end, return_data=False):
        self.problem_data.return_code = toppra.algorithm.ParameterizationReturnCode.ErrUnknown
        self.problem_data.sd_vec = None

    monkeypatch.setattr(toppra.algorithm.TOPPRA, "compute_parameterization", fail)
    with pytest.raises(Unreachable, match="time parametrisation"):
        time_parametrize(_cornered_path(), NAMES, LIMITS)


def test_a_path_outside_the_joint_range_is_refused_with_its_index():
    path = _cornered_path()
    path[12, 1] = 2.5
    with pytest.raises(Unreachable) as caught:
        time_parametrize(path, NAMES, LIMITS)
    assert caught.value.waypoint_index == 12


def test_limits_that_cannot_be_met_become_a_device_fault(monkeypatch):
    monkeypatch.setattr(trajectory_module, "_MAX_REFINEMENTS", 0)
    params = TimingParams(tolerance=0.0, min_grid_points=4, max_grid_points=4)
    with pytest.raises(DeviceFault, match="breaks the joint limits"):
        time_parametrize(_bent_path(), NAMES, LIMITS, params)


def test_non_finite_path_is_a_device_fault():
    path = _cornered_path()
    path[3, 0] = math.nan
    with pytest.raises(DeviceFault, match="not finite"):
        time_parametrize(path, NAMES, LIMITS)


# --- the planner on the paper's primitives ------------------------------------------------------------

HELIX = primitives.HelixParams()
BIN = BinGeometry(center_x_m=0.525, center_y_m=0.065)  # the cell config's default bin


@pytest.fixture(scope="module")
def planner():
    return NextagePlanner(NextageConfig())


def _grasps(margin_m: float, heights_m=(0.01, 0.06), yaws_deg=range(-180, 180, 45)):
    xs = np.linspace(BIN.center_x_m - BIN.size_x_m / 2 + margin_m, BIN.center_x_m + BIN.size_x_m / 2 - margin_m, 5)
    ys = np.linspace(BIN.center_y_m - BIN.size_y_m / 2 + margin_m, BIN.center_y_m + BIN.size_y_m / 2 - margin_m, 5)
    return [
        TcpPose(float(x), float(y), z, math.radians(yaw)) for x in xs for y in ys for z in heights_m for yaw in yaws_deg
    ]


def _polyline_distance(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """Distance of each point to the polyline through `polyline`'s rows."""
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    t = np.clip(
        np.einsum("pij,ij->pi", points[:, None, :] - a[None], ab) / np.maximum((ab * ab).sum(1), 1e-12), 0.0, 1.0
    )
    closest = a[None] + t[..., None] * ab[None]
    return np.min(np.linalg.norm(points[:, None, :] - closest, axis=2), axis=1)


def test_tcp_pose_is_forward_kinematics_in_the_cell_frame():
    config = NextageConfig(base_x_m=0.3, base_y_m=-0.2, base_z_m=0.1, base_yaw_rad=0.4)
    placed = NextagePlanner(config)
    at_origin = NextagePlanner(dataclasses.replace(config, base_x_m=0.0, base_y_m=0.0, base_z_m=0.0, base_yaw_rad=0.0))
    q = placed.home_q + 0.1
    T = config.T_cell_base() * at_origin.tool_pose(q)
    pose = placed.tcp_pose(q)
    np.testing.assert_allclose(pose.position, T.translation, atol=1e-12)
    assert pose.yaw_rad == pytest.approx(at_origin.tcp_pose(q).yaw_rad + 0.4)


def test_solve_pose_round_trips_through_tcp_pose(planner):
    grasp = TcpPose(0.45, 0.05, 0.04, 0.5)
    q = planner.solve_pose(grasp)
    reached = planner.tcp_pose(q)
    assert np.linalg.norm(reached.position - grasp.position) < 1e-4
    assert math.remainder(reached.yaw_rad - grasp.yaw_rad, math.pi) == pytest.approx(0.0, abs=1e-3)  # or its flip


def test_unreachable_waypoint_of_a_motion_is_named(planner):
    q = planner.solve_pose(TcpPose(0.45, 0.05, 0.10, 0.5))
    here = planner.tcp_pose(q)
    motion = Motion(
        "waypoints",
        (
            TcpPose(here.x_m, here.y_m, here.z_m + 0.02, here.yaw_rad),
            TcpPose(here.x_m + 0.02, here.y_m, here.z_m + 0.02, here.yaw_rad),
            TcpPose(1.5, 0.0, 0.3, here.yaw_rad),
        ),
    )
    with pytest.raises(Unreachable) as caught:
        planner.plan(motion, q)
    assert caught.value.waypoint_index == 2
    assert "waypoints waypoint 2 [1.5, 0.0, 0.3" in str(caught.value) and "residual" in str(caught.value)


def test_joint_path_follows_the_cartesian_helix_not_a_chord(planner):
    grasp = TcpPose(0.525, 0.02, 0.03, 0.5)
    q = planner.solve_pose(grasp)
    q = planner.plan(primitives.lift(grasp, HELIX), q).end
    motion = primitives.helix_motion(planner.tcp_pose(q), HELIX, action_by_name("f"))
    path = planner.solve_motion(motion, q)
    corners = np.vstack((planner.tcp_pose(q).position, [w.position for w in motion.waypoints]))
    dense = np.array([T.translation for T in path.poses])
    assert np.max(_polyline_distance(dense, corners)) < 1e-9  # the dense poses lie on the primitive's path
    assert np.max(np.linalg.norm(np.diff(dense, axis=0), axis=1)) <= planner.config.path_step_m + 1e-9
    reached = np.array([planner.tool_pose(row).translation for row in path.joints_rad[1:]])
    assert np.max(np.linalg.norm(reached - dense, axis=1)) < 2e-4
    trajectory = planner.time(path)
    swept = np.array([planner.tool_pose(row).translation for row in trajectory.positions_rad])
    assert np.max(_polyline_distance(swept, corners)) < 0.005  # the timed spline stays on it too


def test_helix_end_matches_the_primitive_through_forward_kinematics(planner):
    grasp = TcpPose(0.525, 0.02, 0.03, 0.5)
    for action in (action_by_name("h"), action_by_name("tf")):
        planned = planner.plan_action(grasp, action, HELIX, planner.solve_pose(grasp))
        motion, trajectory = planned[-1]
        assert motion.kind == "helix"
        end, expected = planner.tcp_pose(trajectory.end), motion.waypoints[-1]
        assert np.linalg.norm(end.position - expected.position) < 1e-3
        assert math.remainder(end.yaw_rad - expected.yaw_rad, 2 * math.pi) == pytest.approx(0.0, abs=2e-3)


def test_spin_turns_by_plus_and_minus_theta_s_from_a_flipped_grasp_too(planner):
    action = action_by_name("hs")
    for flip in (0.0, math.pi):
        grasp = TcpPose(0.525, 0.02, 0.03, 0.5 + flip)
        q = planner.solve_pose(grasp)
        planned = planner.plan_action(grasp, action, HELIX, q)
        motion, trajectory = planned[-1]
        assert motion.kind == "spin"
        yaws = np.unwrap([planner.tcp_pose(row).yaw_rad for row in trajectory.positions_rad])
        turn = yaws - yaws[0]
        assert np.max(turn) == pytest.approx(action.spin_angle_rad, abs=2e-3)
        assert np.min(turn) == pytest.approx(-action.spin_angle_rad, abs=2e-3)
        assert turn[-1] == pytest.approx(0.0, abs=2e-3)


def test_approach_from_home_ends_on_the_grasp_or_its_flip(planner):
    grasp = TcpPose(0.525, 0.02, 0.03, 0.5)
    q = planner.home_q
    for motion in (
        primitives.approach(planner.tcp_pose(q), grasp, primitives.PickGeometry()),
        primitives.descend(grasp),
    ):
        q = planner.plan(motion, q).end
    end = planner.tcp_pose(q)
    assert np.linalg.norm(end.position - grasp.position) < 1e-3
    assert math.remainder(end.yaw_rad - grasp.yaw_rad, math.pi) == pytest.approx(0.0, abs=2e-3)


def test_action_trajectories_chain_and_keep_the_limits(planner):
    grasp = TcpPose(0.525, 0.02, 0.03, 0.5)
    planned = planner.plan_action(grasp, action_by_name("tfs"), HELIX, planner.solve_pose(grasp))
    assert [m.kind for m, _ in planned] == ["lift", "helix", "spin"]
    for (_, before), (_, after) in zip(planned, planned[1:]):
        np.testing.assert_allclose(after.start, before.end, atol=1e-12)
    for _, trajectory in planned:
        assert trajectory.joint_names == planner.joint_names
        assert check_trajectory(trajectory, planner.limits, planner.config.limit_tolerance) is None
        assert np.all(np.diff(trajectory.times_s) > 0)


def test_chest_joint_can_take_part():
    planner = NextagePlanner(NextageConfig(use_chest_joint=True))
    assert planner.joint_names[0] == "CHEST_JOINT0"
    grasp = TcpPose(0.525, 0.02, 0.03, 0.5)
    planned = planner.plan_action(grasp, action_by_name("hs"), HELIX, planner.solve_pose(grasp))
    assert all(t.positions_rad.shape[1] == 7 for _, t in planned)


def _missing_actions(planner: NextagePlanner, grasps) -> list[tuple[list[float], int]]:
    """(grasp, actions that plan) for every grasp from which fewer than all seven actions plan."""
    missing = []
    for grasp in grasps:
        try:
            possible = planner.actions_possible_from(planner.solve_pose(grasp))
        except Unreachable:
            possible = 0
        if possible < len(ACTIONS):
            missing.append((grasp.as_list(), possible))
    return missing


def test_every_action_is_reachable_from_the_bin_corners_and_centre_with_the_chest_joint():
    # the hardest grasps of the full grid below (corners, at both heights and all yaws) and its centre
    planner = NextagePlanner(chest_assisted_config())
    grasps = [
        g for g in _grasps(margin_m=0.03, heights_m=(0.01, 0.06), yaws_deg=range(0, 180, 45)) if _is_corner_or_centre(g)
    ]
    assert len(grasps) == 40
    assert _missing_actions(planner, grasps) == []


@pytest.mark.slow
def test_every_action_is_reachable_from_grasps_over_the_bin_with_the_chest_joint():
    # 5 x 5 grasp centres 3 cm inside the walls, at 1 and 6 cm, 4 yaws in [0, pi): with the flip a
    # top-down grasp at yaw + pi is the same one, so these are 8 directions over [-pi, pi). 90 s here.
    planner = NextagePlanner(chest_assisted_config())
    grasps = _grasps(margin_m=0.03, heights_m=(0.01, 0.06), yaws_deg=range(0, 180, 45))
    assert len(grasps) == 200
    assert _missing_actions(planner, grasps) == []


def _is_corner_or_centre(grasp: TcpPose) -> bool:
    dx, dy = abs(grasp.x_m - BIN.center_x_m), abs(grasp.y_m - BIN.center_y_m)
    corner = dx > BIN.size_x_m / 2 - 0.031 and dy > BIN.size_y_m / 2 - 0.031
    return corner or (dx < 1e-9 and dy < 1e-9)


def test_chest_assisted_actions_time_within_the_limits(planner):
    chest = NextagePlanner(chest_assisted_config())
    corner = TcpPose(0.695, 0.255, 0.01, math.radians(135))  # the far left corner of the tested grid
    for action in (action_by_name("tfs"), action_by_name("hs")):
        for _motion, trajectory in chest.plan_action(corner, action, HELIX, chest.solve_pose(corner)):
            assert check_trajectory(trajectory, chest.limits, chest.config.limit_tolerance) is None


def test_default_arm_alone_covers_what_its_reach_allows(planner):
    # Without the chest the arm reaches about half of the (grasp, action) pairs over the default bin
    # (NextageConfig's placement note); this keeps that from silently getting worse.
    grasps = _grasps(margin_m=0.03, heights_m=(0.03,), yaws_deg=(0, 90))
    planned = 0
    for grasp in grasps:
        try:
            planned += planner.actions_possible_from(planner.solve_pose(grasp))
        except Unreachable:
            pass
    assert planned / (len(ACTIONS) * len(grasps)) >= 0.45
    representative = TcpPose(0.525, 0.02, 0.03, 0.5)  # benchmarks/motion.py plans from here
    assert planner.actions_possible_from(planner.solve_pose(representative)) == len(ACTIONS)


def test_the_way_to_a_grasp_is_planned_once_for_all_its_actions_and_plans_as_without_the_cache(planner, monkeypatch):
    geometry = primitives.PickGeometry()
    start = planner.solve_pose(TcpPose(geometry.place_x_m, geometry.place_y_m, geometry.place_z_m, 0.0))
    grasp = TcpPose(0.525, 0.02, 0.03, 0.5)
    picks = [primitives.PickSteps(grasp, a, HELIX, geometry, (0.525, 0.065)) for a in (ACTIONS[0], ACTIONS[-1])]
    planner.clear_plan_cache()
    uncached = []
    for pick in picks:
        uncached.append(planner.plan_pick(pick, start))
        planner.clear_plan_cache()
    chains = []
    real_plan_chain = planner.plan_chain

    def first_kind(steps, q):  # what a chain starts with: "approach" for the way to the grasp
        return steps[0](planner.tcp_pose(q)).kind

    monkeypatch.setattr(
        planner, "plan_chain", lambda steps, q: chains.append(first_kind(steps, q)) or real_plan_chain(steps, q)
    )
    cached = [planner.plan_pick(pick, start) for pick in picks]
    assert chains.count("approach") == 1  # approach + descend once; then each action's own chain
    for before, after in zip(uncached, cached):
        assert [m for m, _ in before] == [m for m, _ in after]
        for (_, t0), (_, t1) in zip(before, after):
            np.testing.assert_array_equal(t0.positions_rad, t1.positions_rad)
    far = TcpPose(1.5, 0.0, 0.03, 0.0)  # out of reach: the failure is remembered and raised again, unchanged
    unreachable = primitives.PickSteps(far, ACTIONS[0], HELIX, geometry, (0.525, 0.065))
    problems = [planner.pick_problem(unreachable, start) for _ in range(2)]
    assert problems[0] is not None and problems[0] == problems[1]
    assert chains.count("approach") == 2


def test_a_place_from_a_wrist_at_its_limit_turns_so_that_the_next_approach_plans(monkeypatch):
    # a lift top seen in the sim's Table V: wrist roll 0.09 rad from its limit. Kept at the grasp yaw, the place
    # ended with the wrist roll and the elbow at their limits, and no approach into the bin planned from there
    from hal.nextage import planner as planner_module

    chest = NextagePlanner(chest_assisted_config())
    q_lifted = np.array([0.3963, -0.972, -0.9326, -1.961, -1.3695, 1.4213, -2.739])  # TCP at (0.412, 0.043, 0.32)
    geometry = primitives.PickGeometry()
    place = primitives.place(chest.tcp_pose(q_lifted), geometry)
    grasp = TcpPose(0.4817, 0.059, 0.03, -0.7854)

    def next_approach(q_placed):
        return chest.plan(primitives.approach(chest.tcp_pose(q_placed), grasp, geometry), q_placed)

    q_placed = chest.plan(place, q_lifted).end
    end = chest.tcp_pose(q_placed)
    assert (end.x_m, end.y_m, end.z_m) == pytest.approx(
        (geometry.place_x_m, geometry.place_y_m, geometry.place_z_m), abs=1e-3
    )
    wrist = chest.joint_names.index("LARM_JOINT5")
    assert min(q_placed[wrist] - chest.ik.lower[wrist], chest.ik.upper[wrist] - q_placed[wrist]) >= 0.5
    next_approach(q_placed)  # plans

    monkeypatch.setattr(planner_module, "_ENDING_TURNS_RAD", (0.0,))  # the grasp yaw kept, as before
    with pytest.raises(Unreachable):
        next_approach(chest.plan(place, q_lifted).end)


def test_an_approach_past_the_elbow_limit_plans_in_smaller_steps_where_the_wrist_turns_fast():
    # a ring's grasp in the sim's hand-built scenes, in the bin's near row: on the way down the elbow meets its
    # limit and the wrist turns 0.43 rad between two 2 cm poses, which the branch check refused before
    chest = NextagePlanner(chest_assisted_config())
    geometry = primitives.PickGeometry()
    grasp = TcpPose(0.3786, 0.0465, 0.0045, 3.3111)
    motion = primitives.approach(chest.tcp_pose(chest.q_home), grasp, geometry)
    path = chest.solve_motion(motion, chest.q_home)
    poses, _ = densify(
        chest.tool_pose(chest.q_home),
        motion.waypoints,
        list(path.yaws_rad),
        chest.config.path_step_m,
        chest.config.path_step_rad,
    )
    assert len(path.poses) > len(poses)  # poses were put in between
    assert np.max(np.abs(np.diff(path.joints_rad, axis=0))) <= chest.config.max_joint_step_rad
    for pose, q in zip(path.poses, path.joints_rad[1:]):
        assert np.linalg.norm(chest.tool_pose(q).translation - pose.translation) < 1e-3
    chest.time(path)  # and it times within the limits
    strict = NextagePlanner(dataclasses.replace(chest_assisted_config(), path_halvings=0))
    with pytest.raises(Unreachable, match="changed branch"):
        strict.solve_motion(motion, strict.q_home)
