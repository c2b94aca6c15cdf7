"""NEXTAGE model (URDF, TCP frame, config) and the generic DLS IK, on NEXTAGE, UR5 and Panda."""

from __future__ import annotations

import dataclasses
import importlib.metadata
import math

import numpy as np
import pinocchio as pin
import pytest

from core.poses import TcpPose
from hal.errors import Unreachable
from hal.nextage.ik import DlsIkSolver, IkParams
from hal.nextage.model import (
    LARM_JOINT_NAMES,
    TCP_FRAME_NAME,
    URDF_PATH,
    WRIST_FRAME_NAME,
    NextageConfig,
    load_arm_model,
    reference_configuration,
    tcp_pose_of,
    tool_target,
    tool_tilt_rad,
)
from tests.test_nextage_trajectory import _polyline_distance

# The README's joint table: parent offset xyz, rpy, axis, limits.
README_TABLE = {
    "CHEST_JOINT0": ((0, 0, 0), (0, 0, 0), (0, 0, 1), (-2.84489, 2.84489)),
    "LARM_JOINT0": ((0, 0.145, 0.370296), (-0.261799, 0, 0), (0, 0, 1), (-1.53589, 1.53589)),
    "LARM_JOINT1": ((0, 0, 0), (0, 0, 0), (0, 1, 0), (-2.44346, 1.0472)),
    "LARM_JOINT2": ((0, 0.095, -0.25), (0, 0, 0), (0, 1, 0), (-2.75762, 0.0)),
    "LARM_JOINT3": ((-0.03, 0, 0), (0, 0, 0), (0, 0, 1), (-1.8326, 2.87979)),
    "LARM_JOINT4": ((0, 0, -0.235), (0, 0, 0), (0, 1, 0), (-1.74533, 1.74533)),
    "LARM_JOINT5": ((-0.047, 0, -0.09), (0, 0, 0), (1, 0, 0), (-2.84489, 2.84489)),
}
LEFT_CHAIN = ("CHEST_JOINT0",) + LARM_JOINT_NAMES


def _rot(axis, angle):
    return pin.AngleAxis(angle, np.asarray(axis, dtype=float)).matrix()


def _hand_fk(q_by_joint: dict[str, float], tcp_offset_m: float = 0.17) -> tuple[np.ndarray, np.ndarray]:
    """LARM_JOINT5_Link and TCP positions chained by hand from the README table (no pinocchio kinematics)."""
    R, p = np.eye(3), np.zeros(3)
    for name in LEFT_CHAIN:
        xyz, (roll, pitch, yaw), axis, _ = README_TABLE[name]
        p = p + R @ np.array(xyz, dtype=float)
        R = R @ _rot((0, 0, 1), yaw) @ _rot((0, 1, 0), pitch) @ _rot((1, 0, 0), roll)
        R = R @ _rot(axis, q_by_joint.get(name, 0.0))
    return p, p + R @ np.array([-tcp_offset_m, 0.0, 0.0])


@pytest.fixture(scope="module")
def nextage():
    model, tcp_id = load_arm_model(0.17)
    return model, tcp_id


def test_urdf_is_the_project_file_and_loads_with_the_readme_joints(nextage):
    model, tcp_id = nextage
    assert URDF_PATH.name == "nextage_open.urdf" and URDF_PATH.parent.name == "nextage"
    names = list(model.names)[1:]
    assert names[:1] == ["CHEST_JOINT0"]
    assert [n for n in names if n.startswith("LARM")] == list(LARM_JOINT_NAMES)
    for name, (xyz, rpy, _axis, (lower, upper)) in README_TABLE.items():
        jid = model.getJointId(name)
        idx = model.joints[jid].idx_q
        assert model.lowerPositionLimit[idx] == pytest.approx(lower, abs=1e-6), name
        assert model.upperPositionLimit[idx] == pytest.approx(upper, abs=1e-6), name
        placement = model.jointPlacements[jid]
        np.testing.assert_allclose(placement.translation, xyz, atol=1e-9, err_msg=name)
        np.testing.assert_allclose(pin.rpy.matrixToRpy(placement.rotation), rpy, atol=1e-6, err_msg=name)
    assert model.frames[tcp_id].name == TCP_FRAME_NAME
    assert model.frames[model.frames[tcp_id].parentFrame].name == WRIST_FRAME_NAME


def test_right_arm_mirrors_the_left(nextage):
    model, _ = nextage
    for i in range(6):
        left, right = model.getJointId(f"LARM_JOINT{i}"), model.getJointId(f"RARM_JOINT{i}")
        pl, pr = model.jointPlacements[left], model.jointPlacements[right]
        np.testing.assert_allclose(pr.translation * [1, -1, 1], pl.translation, atol=1e-9)
        roll_l, roll_r = pin.rpy.matrixToRpy(pl.rotation)[0], pin.rpy.matrixToRpy(pr.rotation)[0]
        assert roll_r == pytest.approx(-roll_l, abs=1e-9)
    jl, jr = (model.joints[model.getJointId(n)].idx_q for n in ("LARM_JOINT3", "RARM_JOINT3"))
    assert model.lowerPositionLimit[jr] == pytest.approx(-model.upperPositionLimit[jl])
    assert model.upperPositionLimit[jr] == pytest.approx(-model.lowerPositionLimit[jl])


@pytest.mark.parametrize(
    "q_deg",
    [
        {},  # zero pose: the arm hangs straight down
        {"LARM_JOINT1": -90.0},  # upper and forearm straight forward
        {"CHEST_JOINT0": 30.0, "LARM_JOINT0": 23, "LARM_JOINT1": -25.7, "LARM_JOINT2": -127.5, "LARM_JOINT3": -7.0},
        {"LARM_JOINT1": -40, "LARM_JOINT2": -90, "LARM_JOINT3": 60, "LARM_JOINT4": -70, "LARM_JOINT5": 120},
    ],
)
def test_forward_kinematics_matches_the_joint_table_by_hand(nextage, q_deg):
    model, tcp_id = nextage
    data = model.createData()
    q = pin.neutral(model)
    for name, deg in q_deg.items():
        q[model.joints[model.getJointId(name)].idx_q] = math.radians(deg)
    pin.framesForwardKinematics(model, data, q)
    wrist, tcp = _hand_fk({n: math.radians(d) for n, d in q_deg.items()})
    np.testing.assert_allclose(data.oMf[model.getFrameId(WRIST_FRAME_NAME)].translation, wrist, atol=1e-9)
    np.testing.assert_allclose(data.oMf[tcp_id].translation, tcp, atol=1e-9)


def test_zero_pose_numbers_worked_out_on_paper(nextage):
    # shoulder (0, 0.145, 0.370296), then (-0.077, 0.095, -0.575) turned by roll -15 deg; TCP 0.17 further along -x
    model, tcp_id = nextage
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    c, s = math.cos(math.radians(15)), math.sin(math.radians(15))
    wrist = (-0.077, 0.145 + 0.095 * c - 0.575 * s, 0.370296 - 0.095 * s - 0.575 * c)
    np.testing.assert_allclose(data.oMf[model.getFrameId(WRIST_FRAME_NAME)].translation, wrist, atol=1e-6)
    np.testing.assert_allclose(data.oMf[tcp_id].translation, (wrist[0] - 0.17, wrist[1], wrist[2]), atol=1e-6)


def test_tool_points_down_at_the_papers_wrist_orientation(nextage):
    # The lab grasped with the wrist at rpy (-180, -90, yaw) deg: fingers 0.17 m straight below, yaw = yaw
    model, tcp_id = nextage
    T_wrist_tool = model.frames[model.frames[tcp_id].parentFrame].placement.actInv(model.frames[tcp_id].placement)
    for yaw in (-2.0, 0.0, 0.7):
        T_base_wrist = pin.SE3(pin.rpy.rpyToMatrix(-math.pi, -math.pi / 2, yaw), np.array([0.4, 0.1, 0.3]))
        T_tool = T_base_wrist * T_wrist_tool
        np.testing.assert_allclose(T_tool.translation, (0.4, 0.1, 0.13), atol=1e-9)
        assert tool_tilt_rad(T_tool) < 1e-9
        assert tcp_pose_of(T_tool).yaw_rad == pytest.approx(yaw)


def test_tcp_pose_and_tool_target_round_trip():
    for pose in (TcpPose(0.5, 0.1, 0.02, 0.0), TcpPose(0.3, -0.2, 0.4, 3.0), TcpPose(0.0, 0.0, 0.0, -1.2)):
        T = tool_target(pose)
        np.testing.assert_allclose(T.rotation[:, 2], (0, 0, -1), atol=1e-12)
        back = tcp_pose_of(T)
        assert back.position == pytest.approx(pose.position) and back.yaw_rad == pytest.approx(pose.yaw_rad)


def test_config_defaults_valid_and_bad_values_name_their_field():
    config = NextageConfig()
    assert len(config.velocity_limits_rad_s) == 7 and config.control_period_s == 0.005
    assert NextageConfig(velocity_limits_rad_s=[1.0] * 7).velocity_limits_rad_s == (1.0,) * 7  # TOML lists
    for field, value in (
        ("velocity_limits_rad_s", (1.0,) * 6),
        ("velocity_limits_rad_s", (9.0,) * 7),
        ("acceleration_limits_rad_s2", (0.0,) * 7),
        ("tcp_offset_m", -0.1),
        ("sample_period_s", 0.001),
        ("ik_max_iterations", 1),
        ("limit_tolerance", 0.5),
        ("home_larm_rad", (0.0,) * 5),
        ("path_step_m", 0.0),
    ):
        with pytest.raises(ValueError, match=field):
            dataclasses.replace(config, **{field: value})


def test_chest_joint_switch_sets_the_active_joints():
    assert NextageConfig(use_chest_joint=False).active_joint_names == LARM_JOINT_NAMES
    on = NextageConfig(use_chest_joint=True)
    assert on.active_joint_names == ("CHEST_JOINT0",) + LARM_JOINT_NAMES
    velocity, acceleration = on.active_limits()
    assert len(velocity) == len(acceleration) == len(on.home_q()) == 7


# --- IK, generic over models ---------------------------------------------------------------------------


def _example_robot(relative: str) -> pin.Model:
    """A URDF from the example-robot-data package, located through its installed file list."""
    distribution = importlib.metadata.distribution("example-robot-data")
    for file in distribution.files or ():
        if str(file).endswith(relative):
            return pin.buildModelFromUrdf(str(distribution.locate_file(file)))
    pytest.skip(f"example-robot-data has no {relative}")


def _robots():
    nextage_model, tcp_id = load_arm_model(0.17)
    yield "nextage", nextage_model, tcp_id, LARM_JOINT_NAMES, reference_configuration(nextage_model)
    ur5 = _example_robot("robots/ur_description/urdf/ur5_robot.urdf")
    yield "ur5", ur5, ur5.getFrameId("tool0"), [n for n in list(ur5.names)[1:]], None
    panda = _example_robot("robots/panda_description/urdf/panda.urdf")
    yield (
        "panda",
        panda,
        panda.getFrameId("panda_hand_tcp"),
        [f"panda_joint{i}" for i in range(1, 8)],
        pin.neutral(panda),
    )


@pytest.mark.parametrize("robot", list(_robots()), ids=lambda r: r[0])
def test_ik_round_trip_from_random_configurations(robot):
    name, model, frame_id, joints, q_reference = robot
    ik = DlsIkSolver(model, frame_id, joints, q_reference, IkParams(restarts=10))
    rng = np.random.default_rng(7)
    for _ in range(20):
        q_true = rng.uniform(ik.lower, ik.upper)
        target = ik.forward(q_true)
        solution = ik.solve(target, rng.uniform(ik.lower, ik.upper))  # a cold, unrelated seed
        assert solution.converged, f"{name}: {solution}"
        assert ik.within_limits(solution.q)
        reached = ik.forward(solution.q)
        assert np.linalg.norm(reached.translation - target.translation) < 1e-4
        assert np.linalg.norm(pin.log3(reached.rotation.T @ target.rotation)) < 1e-3


@pytest.mark.parametrize("robot", list(_robots()), ids=lambda r: r[0])
def test_ik_warm_started_along_a_path_converges_in_a_few_iterations(robot):
    name, model, frame_id, joints, q_reference = robot
    ik = DlsIkSolver(model, frame_id, joints, q_reference)
    rng = np.random.default_rng(3)
    q_a = rng.uniform(ik.lower + 0.3, ik.upper - 0.3)
    q_b = np.clip(q_a + rng.uniform(-0.3, 0.3, len(q_a)), ik.lower, ik.upper)
    targets = [ik.forward(q_a + t * (q_b - q_a)) for t in np.linspace(0.05, 1.0, 20)]
    path = ik.solve_path(targets, q_a)
    assert path.shape == (20, len(joints))
    for target, q in zip(targets, path):
        assert np.linalg.norm(ik.forward(q).translation - target.translation) < 1e-4
    assert np.max(np.abs(np.diff(path, axis=0))) < 0.35
    iterations = [ik._iterate(t, q).iterations for t, q in zip(targets[1:], path[:-1])]
    assert np.median(iterations) <= 4


def test_ik_keeps_joint_limits_when_the_target_is_past_them():
    ur5 = _example_robot("robots/ur_description/urdf/ur5_robot.urdf")
    joints = list(ur5.names)[1:]
    lower, upper = np.full(6, -1.0), np.full(6, 1.0)
    ik = DlsIkSolver(ur5, ur5.getFrameId("tool0"), joints, params=IkParams(restarts=0), lower=lower, upper=upper)
    q_outside = np.array([1.8, -0.5, 0.5, 0.2, 0.3, 0.1])  # shoulder pan beyond the limit
    solution = ik.solve(ik.forward(q_outside), np.zeros(6))
    assert not solution.converged
    assert ik.within_limits(solution.q)


def test_unreachable_waypoint_raises_with_its_index():
    model, tcp_id = load_arm_model(0.17)
    ik = DlsIkSolver(model, tcp_id, LARM_JOINT_NAMES, reference_configuration(model))
    q0 = np.radians([0, -60, -60, 0, 30, 0])
    start = ik.forward(q0)
    near = [pin.SE3(start.rotation, start.translation + [0.0, 0.0, 0.01 * k]) for k in (1, 2)]
    far = pin.SE3(start.rotation, np.array([2.0, 0.0, 0.0]))
    with pytest.raises(Unreachable) as caught:
        ik.solve_path(near + [far] + near, q0)
    assert caught.value.waypoint_index == 2
    assert caught.value.device == "arm"
    assert "waypoint 2" in str(caught.value) and "2.000" in str(caught.value) and "mm" in str(caught.value)


def test_branch_jump_between_neighbours_is_an_error():
    ur5 = _example_robot("robots/ur_description/urdf/ur5_robot.urdf")
    ik = DlsIkSolver(ur5, ur5.getFrameId("tool0"), list(ur5.names)[1:], params=IkParams(max_iterations=200))
    q_a = np.array([0.0, -1.2, 1.2, -1.0, -1.5, 0.3])
    q_b = q_a + np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # reachable, but a whole radian of shoulder away
    with pytest.raises(Unreachable, match="jumps") as caught:
        ik.solve_path([ik.forward(q_a), ik.forward(q_b)], q_a)
    assert caught.value.waypoint_index == 1


def test_a_jump_halved_into_small_steps_passes_and_one_that_stays_a_jump_does_not():
    ur5 = _example_robot("robots/ur_description/urdf/ur5_robot.urdf")
    ik = DlsIkSolver(ur5, ur5.getFrameId("tool0"), list(ur5.names)[1:], params=IkParams(max_iterations=200))
    q_a = np.array([0.0, -1.2, 1.2, -1.0, -1.5, 0.3])
    q_b = q_a + np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # the straight line between the two is followable
    targets = [ik.forward(q_a), ik.forward(q_b)]
    poses, source, rows = ik.solve_refined_path(targets, q_a, max_halvings=3)
    assert len(poses) == len(source) == len(rows) > 2 and source[0] == 0 and set(source[1:]) == {1}
    assert poses[-1] is targets[-1]
    np.testing.assert_allclose(rows[-1], q_b, atol=1e-4)
    assert np.max(np.abs(np.diff(np.vstack((q_a, rows)), axis=0))) <= 0.35
    for pose, q in zip(poses, rows):  # the inserted poses lie on the line, and are reached
        reached = ik.forward(q).translation
        assert np.linalg.norm(reached - pose.translation) < 1e-4
        assert _polyline_distance(reached[None], np.array([t.translation for t in targets]))[0] < 1e-4
    with pytest.raises(Unreachable, match="jumps") as caught:  # one halving leaves steps of about 0.5 rad
        ik.solve_refined_path(targets, q_a, max_halvings=1)
    assert caught.value.waypoint_index == 1


def test_redundant_chain_weights_and_posture_keep_the_spare_joint_still():
    model, tcp_id = load_arm_model(0.17)
    joints = ("CHEST_JOINT0",) + LARM_JOINT_NAMES
    q0 = np.radians([0, 0, -90, -90, 0, 0, 0])

    def chest_travel(weights, gains):
        ik = DlsIkSolver(
            model,
            tcp_id,
            joints,
            reference_configuration(model),
            joint_weights=weights,
            posture_gains=gains,
            q_posture=np.zeros(7),
        )
        start = ik.forward(q0)
        targets = [
            pin.SE3(start.rotation, start.translation + [0.0, 0.1 * math.sin(k / 10), 0.05 * math.sin(k / 7)])
            for k in range(1, 80)
        ]
        path = ik.solve_path(targets, q0)
        for target, q in zip(targets, path):
            assert np.linalg.norm(ik.forward(q).translation - target.translation) < 1e-4
        return np.max(np.abs(path[:, 0]))

    free = chest_travel(None, None)
    held = chest_travel(np.r_[4.0, np.ones(6)], np.r_[0.2, np.zeros(6)])
    assert held < 0.5 * free and held < math.radians(1.5)
