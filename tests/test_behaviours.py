"""Each behaviour on its own against the fake devices, ticked by hand."""

import dataclasses

import py_trees
import pytest
from py_trees.common import Status

from behaviors import blackboard as keys
from behaviors.base import FaultRaised
from behaviors.disentangle import Helix, Lift, Spin
from behaviors.finish import ShouldRecover
from behaviors.force_check import ForceCheck
from behaviors.grasp import Approach, CloseGripper
from behaviors.perception import Capture, PlanPick
from cell.factory import make_backend, make_policy
from core.actions import action_by_name
from hal.types import MotionState


@pytest.fixture(autouse=True)
def fresh_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


def make_cell(config, seed=11):
    backend = make_backend(config, seed=seed)
    backend.connect()
    backend.wrist.set_bias()
    board = py_trees.blackboard.Client(name="test", namespace=keys.NAMESPACE)
    for key in keys.ATTEMPT_KEYS:
        board.register_key(key=key, access=py_trees.common.Access.WRITE)
    keys.reset_attempt(board)
    return config, backend, board


@pytest.fixture
def cell(small_config):
    return make_cell(small_config(objects=5, policy="dl"))


def tick_until_done(behaviour, backend, max_ticks=2000):
    for _ in range(max_ticks):
        behaviour.tick_once()
        if behaviour.status is not Status.RUNNING:
            return behaviour.status
        backend.clock.sleep(0.05)
    raise AssertionError(f"{behaviour.name} still running after {max_ticks} ticks")


def capture_and_plan(config, backend, board, action=None):
    assert tick_until_done(Capture(backend.camera, 1.0), backend) is Status.SUCCESS
    assert tick_until_done(PlanPick(make_policy(config, 0), backend.clock, 5.0), backend) is Status.SUCCESS
    if action:
        board.plan = dataclasses.replace(board.plan, action=action_by_name(action))
    return board.plan


def grasp(config, backend, board):
    from behaviors.grasp import Descend

    for behaviour in (Approach(backend.arm, config.pick), Descend(backend.arm), CloseGripper(backend.gripper)):
        assert tick_until_done(behaviour, backend) is Status.SUCCESS, behaviour.feedback_message


def test_capture_writes_a_valid_frame(cell):
    config, backend, board = cell
    assert tick_until_done(Capture(backend.camera, 1.0), backend) is Status.SUCCESS
    board.frame.validate()
    assert board.fault is None


def test_capture_of_a_nan_frame_fails_with_a_fault(cell):
    config, backend, board = cell
    backend.faults.inject("nan_frame")
    with pytest.raises(FaultRaised, match="NaN"):  # a fault aborts the tick: nothing after it runs
        tick_until_done(Capture(backend.camera, 1.0), backend)
    assert board.fault.kind == "BadObservation" and "NaN" in board.fault.message


def test_plan_refuses_a_stale_frame(cell):
    config, backend, board = cell
    tick_until_done(Capture(backend.camera, 1.0), backend)
    backend.clock.sleep(10.0)
    with pytest.raises(FaultRaised):
        tick_until_done(PlanPick(make_policy(config, 0), backend.clock, max_frame_age_s=5.0), backend)
    assert board.fault.kind == "StaleFrame" and board.plan is None


def test_plan_refuses_a_frame_taken_before_the_last_motion_ended(cell):
    config, backend, board = cell
    tick_until_done(Capture(backend.camera, 1.0), backend)
    backend.clock.sleep(0.5)
    moved_at = backend.clock.now()  # the arm finished a motion after the frame was taken
    plan = PlanPick(make_policy(config, 0), backend.clock, max_frame_age_s=5.0, last_motion_end_s=lambda: moved_at)
    with pytest.raises(FaultRaised, match="before the last motion ended"):
        tick_until_done(plan, backend)
    assert board.fault.kind == "StaleFrame"


def test_approach_is_stopped_when_preempted(cell):
    config, backend, board = cell
    capture_and_plan(config, backend, board)
    approach = Approach(backend.arm, config.pick)
    approach.tick_once()
    backend.clock.sleep(0.2)
    approach.tick_once()
    assert approach.status is Status.RUNNING
    assert backend.arm.poll_motion().state is MotionState.RUNNING
    approach.stop(Status.INVALID)  # pre-empted by a higher-priority branch
    assert backend.arm.poll_motion().state is MotionState.STOPPED


def test_close_on_nothing_fails_without_a_fault(cell):
    config, backend, board = cell
    capture_and_plan(config, backend, board)
    backend.faults.inject("empty_grasp")
    from behaviors.grasp import Descend

    for behaviour in (Approach(backend.arm, config.pick), Descend(backend.arm)):
        tick_until_done(behaviour, backend)
    assert tick_until_done(CloseGripper(backend.gripper), backend) is Status.FAILURE
    assert board.holding is False and board.fault is None


@pytest.mark.parametrize(
    "action, expect_helix, expect_spin",
    [("dl", False, False), ("h", True, False), ("hs", True, True), ("tfs", True, True)],
)
def test_helix_and_spin_run_only_when_the_action_has_them(cell, action, expect_helix, expect_spin):
    config, backend, board = cell
    capture_and_plan(config, backend, board, action=action)
    grasp(config, backend, board)
    before = len(backend.arm.motion_log)
    for behaviour in (
        Lift(backend.arm, backend.wrist, config.helix, 0.2),
        Helix(backend.arm, backend.wrist, config.helix, 0.2),
        Spin(backend.arm, backend.wrist, config.helix, 0.2),
    ):
        assert tick_until_done(behaviour, backend) is Status.SUCCESS
    kinds = [k for _, k in backend.arm.motion_log[before:]]
    assert kinds == ["lift"] + ["helix"] * expect_helix + ["spin"] * expect_spin
    assert len(board.force_trace) > 3  # the wrist was sampled while pulling


@pytest.mark.parametrize("seed", range(6))
def test_force_check_verdict_matches_the_hidden_truth(seed, small_config):
    config, backend, board = make_cell(small_config(objects=10, policy="dl"), seed=seed)
    capture_and_plan(config, backend, board, action="tfs")
    grasp(config, backend, board)
    for behaviour in (
        Lift(backend.arm, backend.wrist, config.helix, 0.2),
        Helix(backend.arm, backend.wrist, config.helix, 0.2),
    ):
        tick_until_done(behaviour, backend)
    check = ForceCheck(backend.wrist, backend.gripper, backend.clock, config.force_check)
    started = backend.clock.now()
    assert tick_until_done(check, backend) is Status.SUCCESS
    assert backend.clock.now() - started >= config.force_check.hold_window_s
    truth = backend.referee.last_attempt()
    if truth.slipped_s is not None:
        assert board.force_verdict == "dropped"
    else:  # the wrist load tells a harness that came free from one still dragging others
        assert board.force_verdict == ("free" if truth.is_free else "entangled"), board.force_verdict


@pytest.mark.parametrize(
    "recovery, verdict, expected",
    [(True, "entangled", Status.SUCCESS), (False, "entangled", Status.FAILURE), (True, "free", Status.FAILURE)],
)
def test_should_recover_only_when_enabled_and_entangled(cell, recovery, verdict, expected):
    _, backend, board = cell
    board.force_verdict = verdict
    assert tick_until_done(ShouldRecover(recovery), backend) is expected


@pytest.mark.parametrize("kind", ["place", "recover"])
def test_place_delivers_and_recover_puts_back(cell, kind):
    from behaviors.finish import CarryTo
    from behaviors.grasp import OpenGripper

    config, backend, board = cell
    capture_and_plan(config, backend, board, action="tfs")
    grasp(config, backend, board)
    tick_until_done(Lift(backend.arm, backend.wrist, config.helix, 0.2), backend)
    before = backend.referee.objects_in_bin()
    carry = CarryTo(backend.arm, kind, config.pick, (config.bin.center_x_m, config.bin.center_y_m), name=kind)
    assert tick_until_done(carry, backend) is Status.SUCCESS
    assert tick_until_done(OpenGripper(backend.gripper), backend) is Status.SUCCESS
    assert board.result == ("placed" if kind == "place" else "recovered")
    assert backend.arm.motion_log[-1][1] == kind
    if kind == "place":
        assert backend.referee.last_placed_count() >= 1
        assert backend.referee.objects_in_bin() == before - backend.referee.last_placed_count()
    else:
        assert backend.referee.objects_in_bin() == before == config.task.objects  # back in the bin
        assert not backend.gripper.is_holding()


def test_a_harness_lost_on_the_way_leaves_the_arm_out_of_the_bin(cell):
    from behaviors.finish import place_or_recover

    config, backend, board = cell
    capture_and_plan(config, backend, board, action="dl")
    grasp(config, backend, board)
    tick_until_done(Lift(backend.arm, backend.wrist, config.helix, 0.2), backend)
    board.force_verdict = "dropped"
    finish = place_or_recover(
        backend.arm, backend.gripper, config.pick, (config.bin.center_x_m, config.bin.center_y_m), recovery_enabled=True
    )
    assert tick_until_done(finish, backend) is Status.SUCCESS
    assert board.result == "dropped"
    # the verdict is the wrist's: what the fingers still held was let go over the bin, not carried out
    assert not backend.gripper.is_holding()
    assert backend.referee.objects_in_bin() == config.task.objects
    assert backend.arm.motion_log[-1][1] == "home"  # not captured next with the arm over the bin
    tcp = backend.arm.tcp_pose()
    assert (tcp.x_m, tcp.y_m, tcp.z_m) == pytest.approx(
        (config.pick.place_x_m, config.pick.place_y_m, config.pick.place_z_m)
    )  # where a place ends
