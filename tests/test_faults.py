"""Every injected fault ends in a stop whose message names it, with no motion started after it."""

import dataclasses

import pytest

from core.poses import TcpPose
from hal.errors import SafetyStop
from hal.primitives import descend

MOTION_KINDS_OF_A_PICK = ("approach", "descend", "lift", "helix", "spin", "place")


def spy_stops(backend):
    """Count arm.stop() calls, to check the cell stopped the arm on the way out."""
    calls = []
    original = backend.arm.stop
    backend.arm.stop = lambda: (calls.append(len(backend.arm.motion_log)), original())[1]
    return calls


@pytest.fixture
def run_with(run_cell, small_config):
    """`run_with(fault, during=None, times=1, policy="tfs", config=None)`: a run with `fault` armed, its result,
    backend and the arm's stop calls."""

    def run(fault, during=None, times=1, policy="tfs", config=None):
        stops = []

        def prepare(backend):
            stops.append(spy_stops(backend))
            backend.faults.inject(fault, during=during, times=times)

        result, backend = run_cell(config or small_config(objects=5, policy=policy), seed=5, prepare=prepare)
        return result, backend, stops[0]

    return run


def motion_kinds(backend):
    return [kind for _, kind in backend.arm.motion_log]


def assert_stopped(result, kind, *words):
    assert result.fault is not None, result.summary["stop_reason"]
    assert result.fault.kind == kind
    for word in words:
        assert word in result.summary["stop_reason"]
    assert result.summary["fault"]["kind"] == kind


@pytest.mark.parametrize(
    "fault, kind, word",
    [
        ("camera_timeout", "DeviceTimeout", "camera"),
        ("nan_frame", "BadObservation", "NaN"),
    ],
)
def test_camera_faults_stop_before_any_motion(fault, kind, word, run_with):
    result, backend, stops = run_with(fault)
    assert_stopped(result, kind, word, "capture")
    assert motion_kinds(backend) == []
    assert result.summary["attempts"] == 0


def test_force_torque_silence_stops_before_the_first_motion(run_with):
    # the safety supervisor reads the wrist before it lets a motion start: no force limit, no motion
    result, backend, stops = run_with("ft_silence", times=None)
    assert_stopped(result, "DeviceTimeout", "wrist", "approach")
    assert motion_kinds(backend) == []
    assert stops, "the arm was not stopped"


def test_repeated_empty_grasps_stop_the_cell(run_with):
    result, backend, _ = run_with("empty_grasp", times=None)
    assert_stopped(result, "EmptyGrasp", "closed on nothing 3 times")
    assert result.summary["outcomes"]["empty_grasp"] == 3
    kinds = motion_kinds(backend)
    assert kinds.count("descend") == 3
    # after every empty grasp the arm leaves the bin before the next frame is taken
    assert [kinds[i + 1] for i, kind in enumerate(kinds) if kind == "descend"] == ["home"] * 3


def test_a_single_empty_grasp_is_retried(run_with):
    result, backend, _ = run_with("empty_grasp", times=1)
    assert result.fault is None
    assert result.records[0]["outcome"] == "empty_grasp"
    assert result.summary["stop_reason"].startswith("bin empty")


def test_a_motion_fault_on_the_way_out_after_an_empty_grasp_stops_the_cell_there(run_cell, small_config):
    def prepare(backend):
        backend.faults.inject("empty_grasp", times=1)
        backend.faults.inject("motion_fault", during="home", times=1)

    result, backend = run_cell(small_config(objects=5, policy="tfs"), seed=5, prepare=prepare)
    assert_stopped(result, "DeviceFault", "injected fault motion_fault", "leave bin")
    assert motion_kinds(backend)[-2:] == ["descend", "home"]


@pytest.mark.parametrize("during", MOTION_KINDS_OF_A_PICK)
def test_motion_fault_in_every_phase_stops_there(during, run_with):
    result, backend, stops = run_with("motion_fault", during=during)
    assert_stopped(result, "DeviceFault", "injected fault motion_fault", during)
    assert motion_kinds(backend)[-1] == during
    assert stops


@pytest.mark.parametrize("during", ("approach", "helix", "spin", "place"))
def test_estop_stops_and_latches(during, run_with):
    result, backend, _ = run_with("estop", during=during)
    assert_stopped(result, "SafetyStop", "emergency stop", during)
    assert motion_kinds(backend)[-1] == during
    with pytest.raises(SafetyStop):  # latched: nothing moves until an operator resets it
        backend.arm.start_motion(descend(TcpPose(0.5, 0.05, 0.1, 0.0)))


def test_the_run_log_says_why_the_cell_stopped(tmp_path, run_cell, small_config):
    from cell.run_log import read_log

    result, _ = run_cell(
        small_config(objects=5),
        seed=5,
        tmp_path=tmp_path,
        prepare=lambda backend: backend.faults.inject("motion_fault", during="helix"),
    )
    last = read_log(tmp_path / "run")[-1]
    assert last["event"] == "stop" and last["fault"]["kind"] == "DeviceFault"
    assert "injected fault motion_fault" in last["stop_reason"]


def test_unreachable_place_stops_before_moving_there(run_cell, small_config):
    config = small_config(objects=5, policy="dl")
    fake = dataclasses.replace(config.backend.fake, reach_max_m=(0.9, 0.35, 0.6))  # output bin at y=0.45 is out
    config = dataclasses.replace(config, backend=dataclasses.replace(config.backend, fake=fake))
    result, backend = run_cell(config, seed=5)
    assert_stopped(result, "Unreachable", "place waypoint")
    assert "place" not in motion_kinds(backend)


def test_a_device_error_while_the_clock_advances_names_the_running_step(run_cell, small_config):
    # on the sim the physics steps inside clock.sleep (a diverged state raises there): the fault belongs to
    # the behaviour that was running, and the arm is stopped, as for any other fault
    from hal.errors import DeviceFault

    stops = []

    def prepare(backend):
        original, calls = backend.clock.sleep, []

        def sleep(duration_s):
            calls.append(duration_s)
            if len(calls) == 40:
                raise DeviceFault("sim", "physics diverged at t = 1.000 s")
            original(duration_s)

        backend.clock.sleep = sleep
        stops.append(spy_stops(backend))

    result, backend = run_cell(small_config(objects=5), seed=5, prepare=prepare)
    assert_stopped(result, "DeviceFault", "physics diverged")
    assert result.fault.phase != "setup" and result.fault.phase in result.summary["stop_reason"]
    assert stops[0], "the arm was not stopped"
