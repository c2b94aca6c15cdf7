"""The simulated devices on hand-built scenes: depth, grasp welds, arm motions, wrist force, faults."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cell.sim_protocol import grasp_in_order, run_actions
from core.observation import CameraModel
from core.poses import TcpPose
from hal.errors import DeviceFault, DeviceTimeout, SafetyStop, Unreachable
from hal.fake.harness import ConnectorSpec
from hal.geometry import BinGeometry, GripperGeometry
from hal.sim import NextageSource, SimConfig, build_sim_backend
from hal.sim.handmade import as_placements, polyline_layout, straight
from hal.sim.harness import HarnessLayout
from hal.sim.trajectory import CartesianSource
from hal.types import Motion, MotionState
from policy.plan import GraspCandidate

CAMERA = CameraModel.looking_down(400, 440, 909.0, (0.525, 0.065, 1.0))
BIN = BinGeometry(center_x_m=0.525, center_y_m=0.065)
HAND = GripperGeometry()
R = 0.0045  # cable radius of the hand-built harnesses


def backend_with(*layouts, settle=True, trajectory_source=None, **config):
    backend = build_sim_backend(SimConfig(**config), CAMERA, BIN, HAND, 0, 0, trajectory_source=trajectory_source)
    backend.load_scene(as_placements(*layouts), settle=settle)
    backend.connect()
    return backend


def cables_along_x(*ys):
    """Straight harnesses on the floor from x = 0.40 to 0.65 at the given y."""
    return [straight((0.40, y, R), (0.65, y, R)) for y in ys]


def run(backend, motion, step_s=0.05):
    backend.arm.start_motion(motion)
    while backend.arm.poll_motion().state is MotionState.RUNNING:
        backend.clock.sleep(step_s)


def close_at(backend, pose, before_close_s=0.0):
    run(backend, Motion("approach", (TcpPose(pose.x_m, pose.y_m, 0.1, pose.yaw_rad),), 0.5))
    run(backend, Motion("descend", (pose,), 0.5))
    backend.clock.sleep(before_close_s)
    backend.gripper.close()
    while backend.gripper.is_moving():
        backend.clock.sleep(0.05)


def lift(backend, z_m=0.3, duration_s=1.2):
    p = backend.arm.tcp_pose()
    run(backend, Motion("lift", (TcpPose(p.x_m, p.y_m, z_m, p.yaw_rad),), duration_s))


def highest_z(backend, index):
    starts, ends = backend.world.segment_ends(index)
    return float(max(starts[:, 2].max(), ends[:, 2].max()))


# ---------------------------------------------------------------- depth


def test_depth_of_an_empty_bin_is_its_floor_and_walls_and_of_a_cable_its_top():
    empty = build_sim_backend(SimConfig(), CAMERA, BIN, HAND, 0, 0)
    depth, ids = empty.camera.render_clean()
    assert depth.dtype == np.float32 and depth.shape == (440, 400)
    u, v, d = CAMERA.cell_to_pixel(np.array([BIN.center_x_m, BIN.center_y_m, 0.0]))
    assert depth[int(round(v)), int(round(u))] == pytest.approx(d, abs=1e-4)  # 1.0 m down to the floor
    heights = CAMERA.points_cell(depth)[..., 2]
    interior = np.abs(CAMERA.points_cell(depth)[..., 0] - BIN.center_x_m) < BIN.size_x_m / 2 - 0.01
    assert np.all(np.abs(heights[interior & (np.abs(CAMERA.points_cell(depth)[..., 1] - BIN.center_y_m) < 0.2)]) < 1e-4)
    # the view ends inside the rim: at the image's edges it sees the walls' inner faces
    assert np.all((heights > -1e-4) & (heights < BIN.wall_height_m + 1e-3))
    assert heights[:, 0].max() > 0.01 and heights[0, :].max() > 0.01
    assert np.all(ids == -1)

    backend = backend_with(*cables_along_x(0.065))
    depth, ids = backend.camera.render_clean()
    heights = CAMERA.points_cell(depth)[..., 2]
    u, v, _ = CAMERA.cell_to_pixel(np.array([0.525, 0.065, 2 * R]))
    top = heights[int(round(v)) - 1 : int(round(v)) + 2, int(round(u))]
    assert top.max() == pytest.approx(2 * R, abs=0.001)  # the cable's top, 9 mm above the floor
    assert ids[int(round(v)), int(round(u))] == backend.world.harnesses[0].harness_id
    assert heights[ids == -1].max() < BIN.wall_height_m + 1e-3

    frame = backend.camera.capture(3.0)
    frame.validate()
    assert 0.0 < np.isnan(frame.depth_m).mean() < 0.1  # dropouts, like the fake camera
    noisy = frame.heights_cell()[int(round(v)), int(round(u))]
    assert np.isnan(noisy) or abs(noisy - heights[int(round(v)), int(round(u))]) < 0.005


def test_depth_of_a_pile_lies_between_the_floor_and_the_harness_tops():
    backend = build_sim_backend(SimConfig(), CAMERA, BIN, HAND, 6, 3)
    depth, ids = backend.camera.render_clean()
    heights = CAMERA.points_cell(depth)[..., 2]
    world = backend.world
    top = max(highest_z(backend, i) for i in range(len(world.harnesses)))
    seen = ids >= 0
    assert seen.mean() > 0.1
    assert heights[seen].min() > -0.001
    assert heights[seen].max() <= top + 0.02  # capsule tops and connector blocks over the segment axes
    assert len(np.unique(ids[seen])) >= 4  # most harnesses show


# ---------------------------------------------------------------- grasp


def test_the_grasp_holds_what_the_fingers_closed_on_and_nothing_else():
    # A and B 2.5 cm apart (both between 40 mm fingers), C well away
    backend = backend_with(*cables_along_x(0.0, 0.025, 0.13))
    backend.wrist.set_bias()
    start = backend.snapshot()
    across = math.pi / 2  # fingers close along y, across the cables

    close_at(backend, TcpPose(0.52, 0.13, R, across))
    assert backend.gripper.is_holding()
    assert backend.world.held_ids() == (backend.world.harnesses[2].harness_id,)
    assert backend.world.held_part() == "cable"
    assert backend.gripper.width_m() == pytest.approx(2 * R, abs=1e-3)
    lift(backend)
    assert highest_z(backend, 2) > 0.25
    assert highest_z(backend, 0) < 0.02 and highest_z(backend, 1) < 0.02  # the others stay down
    tcp = backend.arm.tcp_pose()
    grasped = backend.world.segment_ends(2)[0]
    assert np.min(np.linalg.norm(grasped - tcp.position, axis=1)) < 0.03  # the weld tracks the fingers

    backend.restore(start)
    close_at(backend, TcpPose(0.52, 0.0125, R, across))
    assert set(backend.world.held_ids()) == {h.harness_id for h in backend.world.harnesses[:2]}
    assert backend.gripper.width_m() == pytest.approx(4 * R, abs=1e-3)

    backend.restore(start)
    close_at(backend, TcpPose(0.52, 0.075, R, across))  # floor between the cables
    assert not backend.gripper.is_holding() and backend.world.held_part() is None
    assert backend.gripper.width_m() == pytest.approx(0.0, abs=1e-9)

    backend.restore(start)
    close_at(backend, TcpPose(0.52, 0.13, R + 0.01, across))  # tips above the cable: they close over it
    assert not backend.gripper.is_holding()


def torquescales(backend):
    """The held welds' torque shares, per harness index."""
    world, out = backend.world, {}
    for index, h in enumerate(world.harnesses):
        held = [eq for eq in h.welds if eq in world.held_welds]
        if held:
            out[index] = sorted(float(world.model.eq_data[eq, 10]) for eq in held)
    return out


def test_one_caught_segment_per_harness_is_held_in_full_and_the_others_by_position():
    hairpin = polyline_layout(np.array([(0.40, 0.050, R), (0.62, 0.050, R), (0.62, 0.075, R), (0.40, 0.075, R)]))
    backend = backend_with(hairpin, *cables_along_x(0.13))
    start = backend.snapshot()
    across = math.pi / 2
    close_at(backend, TcpPose(0.50, 0.0625, R, across))  # both legs of the hairpin between the fingers
    held = torquescales(backend)[0]
    assert len(held) >= 2 and held.count(1.0) == 1 and set(held) == {0.0, 1.0}
    lift(backend)
    backend.clock.sleep(2.0)  # carried still (full welds on two segments of one harness once diverged)
    assert highest_z(backend, 0) > 0.25 and backend.gripper.is_holding()
    assert float(np.abs(backend.world.data.qvel).max()) < 0.5

    backend.restore(start)
    close_at(backend, TcpPose(0.50, 0.0625, R, across))
    assert torquescales(backend) == {0: held}  # the same after a restore

    two = backend_with(*cables_along_x(0.0, 0.025))
    close_at(two, TcpPose(0.52, 0.0125, R, across))
    scales = torquescales(two)  # each of two harnesses has its own segment held in full
    assert set(scales) == {0, 1} and all(held.count(1.0) == 1 for held in scales.values())


@pytest.mark.parametrize("weld_joined_segments", [False, True])
def test_a_segment_caught_beside_the_held_one_across_their_joint_is_left_to_the_joint(weld_joined_segments):
    backend = backend_with(*cables_along_x(0.0), weld_joined_segments=weld_joined_segments)
    world = backend.world
    starts, _ = world.segment_ends(0)
    joint_x = float(starts[2, 0])  # where the second segment ends and the third begins
    close_at(backend, TcpPose(joint_x + 0.002, 0.0, R, math.pi / 2))  # the fingers straddle that joint
    assert sorted(k for k, eq in enumerate(world.harness(0).welds) if eq in world.held_welds) == (
        [1, 2] if weld_joined_segments else [2]
    )  # the one nearer the TCP holds
    lift(backend)
    assert highest_z(backend, 0) > 0.25 and backend.gripper.is_holding()


def test_a_connector_is_clamped_by_its_sides_once_the_fingertips_reach_far_enough_down():
    # a housing standing 30 mm tall: the FGE's 9 mm insertion leaves the tips above its centre line, where a
    # round cable would slip out, but flat sides are clamped
    line = np.array([[0.40 + 0.04 * k, 0.065, R] for k in range(7)])
    housing = ConnectorSpec(0, False, (0.030, 0.020, 0.030))  # along the cable, across, height
    backend = backend_with(HarnessLayout((line,), (), (housing,), R))
    world, config = backend.world, backend.world.config
    geom = int(world.harnesses[0].connector_geoms[0])
    centre = world.data.geom_xpos[geom].copy()
    top_z = float(centre[2] + (np.abs(world.data.geom_xmat[geom].reshape(3, 3)) @ world.model.geom_size[geom])[2])
    assert top_z > 0.025  # it stands on the floor
    start = backend.snapshot()
    along_cable = 0.0  # the fingers close along x, on the 30 mm faces

    tip_z = top_z - 0.009
    assert tip_z > centre[2] + config.grasp_centre_tolerance_m
    close_at(backend, TcpPose(float(centre[0]), float(centre[1]), tip_z, along_cable))
    assert world.held_ids() == (world.harnesses[0].harness_id,) and world.held_part() == "connector"
    assert 0.028 <= backend.gripper.width_m() <= math.hypot(0.030, 0.020)  # its extent along the closing

    backend.restore(start)
    close_at(
        backend, TcpPose(float(centre[0]), float(centre[1]), top_z - config.block_grip_depth_m + 0.002, along_cable)
    )
    assert not backend.gripper.is_holding()  # only its top 3 mm between the tips: they slide off


def test_grasps_on_an_avoided_part_are_passed_over_and_noted():
    # sim_actions --avoid-grasps-on connector: the best grasp holds the housing, the next one the cable
    line = np.array([[0.40 + 0.04 * k, 0.065, R] for k in range(7)])
    backend = backend_with(HarnessLayout((line,), (), (ConnectorSpec(0, False, (0.030, 0.020, 0.030)),), R))
    geom = int(backend.world.harnesses[0].connector_geoms[0])
    centre = backend.world.data.geom_xpos[geom]
    top_z = float(centre[2] + 0.015)
    on_connector = GraspCandidate(0, 0, 0.0, 1.0, float(centre[0]), float(centre[1]), top_z - 0.009, 0.0)
    on_cable = GraspCandidate(0, 0, 0.0, 0.5, 0.52, 0.065, R, math.pi / 2)
    skipped, start = [], backend.snapshot()
    assert grasp_in_order(backend, [on_connector, on_cable], [0, 1], skipped)[0] == 0
    assert backend.world.held_part() == "connector" and skipped == []
    backend.restore(start)  # grasp_in_order starts from the state it is given: open fingers again
    found = grasp_in_order(backend, [on_connector, on_cable], [0, 1], skipped, avoid_parts=("connector",))
    assert found[0] == 1 and backend.world.held_part() == "cable"
    assert skipped == ["connector"]


class _RefusingSource(CartesianSource):
    """Cartesian motions, but a planner's refusal of some: approaches to x beyond `max_x_m`, and spins."""

    def __init__(self, max_x_m: float):
        super().__init__(SimConfig())
        self.max_x_m = max_x_m

    def plan(self, motion, start):
        if (motion.kind == "approach" and motion.waypoints[-1].x_m > self.max_x_m) or motion.kind == "spin":
            raise Unreachable("arm", f"{motion.kind}: no IK solution")
        return super().plan(motion, start)

    def pick_problem(self, pick):
        if pick.grasp.x_m > self.max_x_m:
            return "approach: no IK solution"
        return "spin: no IK solution" if pick.action.has_spin else None


def test_grasps_and_actions_the_arm_cannot_plan_are_passed_over_and_said_so():
    # a planned trajectory source (trajectory_source = "nextage") can refuse a motion: the protocol passes over
    # that grasp, and an action with a refused motion is recorded as unreachable, not as a physics blow-up
    line = np.array([[0.40 + 0.04 * k, 0.065, R] for k in range(7)])
    backend = backend_with(HarnessLayout((line,), (), (), R), trajectory_source=_RefusingSource(max_x_m=0.55))
    far = GraspCandidate(0, 0, 0.0, 1.0, 0.60, 0.065, R, math.pi / 2)
    near = GraspCandidate(0, 0, 0.0, 0.5, 0.48, 0.065, R, math.pi / 2)
    skipped, start = [], backend.snapshot()
    rank, pose = grasp_in_order(backend, [far, near], [0, 1], skipped)
    assert rank == 1 and skipped == ["unreachable"] and backend.gripper.is_holding()
    dl, tfs = run_actions(backend, pose, ["dl", "tfs"], judge="settled")
    assert dl["outcome"] == "single" and dl["success"]
    assert tfs["outcome"] == "unreachable" and not tfs["success"] and "spin: no IK solution" in tfs["error"]
    # asked for actions that must all plan, it checks before anything moves
    backend.restore(start)
    home = backend.arm.tcp_pose()
    skipped = []
    assert grasp_in_order(backend, [far, near], [0, 1], skipped, actions=("dl", "tfs")) is None
    assert skipped == ["unreachable", "unreachable"] and backend.arm.tcp_pose() == home
    assert grasp_in_order(backend, [far, near], [0, 1], [], actions=("dl",))[0] == 1


def test_planning_time_counts_on_the_clock_but_does_not_move_the_world():
    # the cell charges its measured planning time; two runs that planned at different speeds must agree
    states, clocks = [], []
    for planning_s in (0.013, 0.871):
        backend = backend_with(*cables_along_x(0.0, 0.03))
        start_s = backend.clock.now()
        backend.clock.add_compute_time(planning_s)
        close_at(backend, TcpPose(0.52, 0.03, R, math.pi / 2))
        backend.clock.add_compute_time(planning_s)
        lift(backend)
        states.append(backend.world.data.qpos.copy())
        clocks.append(backend.clock.now() - start_s)
    assert np.array_equal(states[0], states[1])
    assert clocks[1] - clocks[0] == pytest.approx(2 * (0.871 - 0.013))


@pytest.mark.parametrize("off_grid_s", [0.0005, 0.001, 0.0015, 0.002, 0.003])
def test_a_close_that_starts_off_the_step_grid_has_grasped_when_the_fingers_stop(off_grid_s):
    # a planner-timed motion ends between physics steps, and the physics keeps within half a step of the
    # clock: the fingers must not read as stopped (on nothing) before the step that grasps has run
    backend = backend_with(*cables_along_x(0.065))
    close_at(backend, TcpPose(0.52, 0.065, R, math.pi / 2), before_close_s=off_grid_s)
    assert backend.gripper.is_holding()
    assert backend.world.held_ids() == (backend.world.harnesses[0].harness_id,)


def test_open_releases_and_the_harness_falls_back():
    backend = backend_with(*cables_along_x(0.065))
    close_at(backend, TcpPose(0.52, 0.065, R, math.pi / 2))
    lift(backend, 0.15)
    assert highest_z(backend, 0) > 0.1
    backend.gripper.open()
    assert backend.gripper.is_moving()
    backend.clock.sleep(1.5)
    assert not backend.gripper.is_holding() and backend.gripper.width_m() == HAND.opening_m
    assert highest_z(backend, 0) < 0.03
    assert backend.referee.last_attempt().disposition == "released"


# ---------------------------------------------------------------- wrist


def test_wrist_reads_zero_empty_and_the_weight_of_a_free_harness_lifted():
    backend = backend_with(*cables_along_x(0.065))
    backend.wrist.set_bias()
    assert backend.wrist.read(0.1).force_magnitude_n < 0.3
    close_at(backend, TcpPose(0.52, 0.065, R, math.pi / 2))
    lift(backend, 0.35)
    backend.clock.sleep(1.0)  # let it stop swinging
    weight = backend.world.harnesses[0].mass_kg * 9.81
    forces = []
    for _ in range(20):  # average out the sensor noise
        forces.append(backend.wrist.read(0.1).force_n)
        backend.clock.sleep(0.01)
    force = np.mean(forces, axis=0)
    assert force[2] == pytest.approx(-weight, abs=0.1)  # hangs below: pulls down (bias carries one noisy sample)
    assert np.linalg.norm(force[:2]) < 0.15
    assert backend.wrist.read(0.1).stamp_s <= backend.clock.now()


def test_a_pull_beyond_the_grip_limit_slips():
    backend = backend_with(*cables_along_x(0.065), grip_force_limit_n=0.15)  # less than the harness weighs
    close_at(backend, TcpPose(0.52, 0.065, R, math.pi / 2))
    lift(backend, 0.35)
    assert not backend.gripper.is_holding()
    assert backend.referee.last_attempt().disposition == "slipped"
    assert highest_z(backend, 0) < 0.05


# ---------------------------------------------------------------- arm


def test_arm_follows_waypoints_at_uniform_speed_and_stops():
    backend = build_sim_backend(SimConfig(trajectory_source="cartesian"), CAMERA, BIN, HAND, 0, 0)
    arm = backend.arm
    start = arm.tcp_pose()
    goal = TcpPose(start.x_m, start.y_m, start.z_m - 0.2, start.yaw_rad)
    arm.start_motion(Motion("lift", (goal,), 2.0))
    backend.clock.sleep(1.0)
    progress = arm.poll_motion()
    assert progress.state is MotionState.RUNNING and progress.fraction == pytest.approx(0.5, abs=0.01)
    assert arm.tcp_pose().z_m == pytest.approx(start.z_m - 0.1, abs=0.002)
    np.testing.assert_allclose(backend.world.data.mocap_pos[0], arm.tcp_pose().position)
    arm.stop()
    held = arm.tcp_pose()
    backend.clock.sleep(0.5)
    assert arm.poll_motion().state is MotionState.STOPPED and arm.tcp_pose() == held
    arm.start_motion(Motion("lift", (goal,)))  # no nominal duration: the configured per-kind one
    backend.clock.sleep(SimConfig().duration_lift_s + 0.01)
    assert arm.poll_motion().state is MotionState.DONE
    assert arm.tcp_pose().z_m == pytest.approx(goal.z_m)
    assert [kind for _, kind in arm.motion_log] == ["lift", "lift"]


def test_unreachable_waypoints_move_nothing():
    backend = build_sim_backend(SimConfig(), CAMERA, BIN, HAND, 0, 0)
    before = backend.arm.tcp_pose()
    with pytest.raises(Unreachable) as error:
        backend.arm.start_motion(Motion("waypoints", (TcpPose(0.5, 0.0, 0.3, 0.0), TcpPose(0.5, 0.0, 1.5, 0.0))))
    assert error.value.waypoint_index == 1
    backend.clock.sleep(0.5)
    assert backend.arm.tcp_pose() == before
    assert backend.arm.poll_motion().state is MotionState.IDLE


def test_injected_faults_raise_the_typed_errors():
    # the uniform-speed arm: the fault lands at a known share of the motion
    backend = build_sim_backend(SimConfig(trajectory_source="cartesian"), CAMERA, BIN, HAND, 0, 0)
    faults = backend.faults
    faults.inject("camera_timeout")
    with pytest.raises(DeviceTimeout):
        backend.camera.capture(2.0)
    faults.inject("nan_frame")
    assert np.isnan(backend.camera.capture(2.0).depth_m).all()
    faults.inject("ft_silence")
    with pytest.raises(DeviceTimeout):
        backend.wrist.read(0.1)
    faults.inject("motion_fault", during="lift")
    backend.arm.start_motion(Motion("lift", (TcpPose(0.5, 0.0, 0.3, 0.0),), 1.0))
    backend.clock.sleep(0.6)
    with pytest.raises(DeviceFault):
        backend.arm.poll_motion()
    assert backend.arm.poll_motion().fraction == pytest.approx(0.5)
    faults.inject("estop")
    with pytest.raises(SafetyStop):
        backend.arm.start_motion(Motion("home", (TcpPose(0.45, 0.0, 0.45, 0.0),)))


def test_empty_grasp_fault_closes_on_nothing():
    backend = backend_with(*cables_along_x(0.065))
    backend.faults.inject("empty_grasp")
    close_at(backend, TcpPose(0.52, 0.065, R, math.pi / 2))
    assert not backend.gripper.is_holding()


class _StubPlanner:
    """A stand-in for hal.nextage.planner: 'joints' are the TCP coordinates, timed at 0.1 m/s."""

    q_home = np.array([0.45, 0.0, 0.45, 0.0])

    class _Trajectory:
        def __init__(self, q0, q1):
            self.q_start, self.q_end = q0, q1
            self.duration_s = max(0.1, float(np.linalg.norm(q1[:3] - q0[:3])) / 0.1)

        def q_at(self, t_s):
            return self.q_start + (self.q_end - self.q_start) * min(1.0, t_s / self.duration_s)

    def plan(self, motion, q_start):
        wp = motion.waypoints[-1]
        return self._Trajectory(np.asarray(q_start, float), np.array([wp.x_m, wp.y_m, wp.z_m, wp.yaw_rad]))

    def tcp_pose(self, q):
        return TcpPose(*map(float, q))


def test_a_planner_can_drive_the_gripper_through_the_trajectory_hook():
    planner = _StubPlanner()
    backend = build_sim_backend(
        SimConfig(), CAMERA, BIN, HAND, 0, 0, trajectory_source=NextageSource(planner, planner.q_home)
    )
    backend.arm.start_motion(Motion("approach", (TcpPose(0.45, 0.0, 0.25, 0.0),), 0.5))  # planner's own timing
    backend.clock.sleep(1.0)
    assert backend.arm.poll_motion().state is MotionState.RUNNING  # 0.2 m at 0.1 m/s: 2 s
    assert backend.arm.tcp_pose().z_m == pytest.approx(0.35, abs=0.002)
    backend.clock.sleep(1.1)
    assert backend.arm.poll_motion().state is MotionState.DONE
    assert backend.arm.tcp_pose().z_m == pytest.approx(0.25)


def test_the_nextage_planner_drives_the_gripper_through_its_own_ik_and_timing():
    pytest.importorskip("pinocchio")
    pytest.importorskip("toppra")
    from core.actions import action_by_name
    from hal import primitives

    backend = build_sim_backend(SimConfig(trajectory_source="nextage"), CAMERA, BIN, HAND, 0, 0)
    backend.load_scene(as_placements(straight((0.45, 0.0, R), (0.70, 0.0, R))))
    planner = backend.arm.source.planner
    assert backend.arm.tcp_pose() == planner.tcp_pose(planner.q_home)  # starts at the robot's home
    grasp = TcpPose(0.58, 0.0, R, math.pi / 2)
    steps = primitives.PickSteps(
        grasp, action_by_name("h"), primitives.HelixParams(), primitives.PickGeometry(), (0.525, 0.065)
    )
    assert backend.arm.pick_problem(steps) is None  # the whole attempt plans from home
    far = dataclasses.replace(steps, grasp=TcpPose(1.5, 0.0, R, 0.0))
    assert "approach" in backend.arm.pick_problem(far)  # 1.5 m out: the planner's own words
    run(backend, primitives.approach(backend.arm.tcp_pose(), grasp, primitives.PickGeometry()))
    run(backend, primitives.descend(grasp))
    assert np.linalg.norm(backend.arm.tcp_pose().position - grasp.position) < 0.002
    backend.gripper.close()
    backend.clock.sleep(0.6)
    assert backend.gripper.is_holding()
    helix = primitives.HelixParams()
    run(backend, primitives.lift(grasp, helix))
    started = backend.clock.now()
    motion = primitives.helix_motion(backend.arm.tcp_pose(), helix, action_by_name("h"))
    run(backend, motion)
    assert backend.clock.now() - started > 1.0  # timed by the planner under the arm's limits
    end = motion.waypoints[-1]
    assert np.linalg.norm(backend.arm.tcp_pose().position - end.position) < 0.002
    assert highest_z(backend, 0) > 0.3  # the harness came along
