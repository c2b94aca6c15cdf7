"""The fake cell: determinism, rendering, grasping, outcome statistics, forces, place/recover, faults."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest

from core.actions import action_by_name
from core.poses import TcpPose
from hal.errors import DeviceFault, DeviceTimeout, SafetyStop, Unreachable
from hal.fake import FakeConfig, build_fake_backend
from hal.fake.calibrate import (
    PLACE_POSE,
    default_camera,
    disentangle,
    grasp,
    lift_motion,
    measure_table,
    run_attempt,
    run_motion,
)
from hal.geometry import BinGeometry, GripperGeometry
from hal.types import Motion, MotionState

CAMERA = default_camera()
CAMERA_Z_M = 1.0


def make(n_objects=10, seed=0, **config):
    return build_fake_backend(FakeConfig(**config), CAMERA, BinGeometry(), GripperGeometry(), n_objects, seed)


def cable_grasp(backend, harness_id=None, end_clearance_m=0.2) -> TcpPose:
    """Fingers across a harness's main line at a point far from its ends, tips at the cable centre."""
    world = backend.world
    harness = world.harnesses[harness_id if harness_id is not None else next(iter(world.harnesses))]
    line, ends = harness.lines[0], harness.shape.end_distance_m[0]
    i = int(np.argmax(ends))
    assert ends[i] >= end_clearance_m
    tangent = line[i + 1, :2] - line[i - 1, :2]
    return TcpPose(
        float(line[i, 0]), float(line[i, 1]), float(line[i, 2]), math.atan2(tangent[1], tangent[0]) + math.pi / 2
    )


def free_floor_point(backend) -> TcpPose:
    """A floor point inside the bin at least 5 cm from every cable and connector."""
    world, b = backend.world, backend.world.bin_geometry
    points = np.concatenate(
        [
            np.concatenate([h.points()[:, :2]] + [c.center_xy[None] for c in h.connectors])
            for h in world.harnesses.values()
        ]
    )
    for x in np.linspace(b.center_x_m - 0.17, b.center_x_m + 0.17, 18):
        for y in np.linspace(b.center_y_m - 0.19, b.center_y_m + 0.19, 20):
            if np.min(np.linalg.norm(points - (x, y), axis=1)) > 0.05:
                return TcpPose(float(x), float(y), 0.002, 0.0)
    raise AssertionError("no free floor in this bin")


def heights(depth_m):
    return CAMERA.points_cell(depth_m)[..., 2]


# ---------------------------------------------------------------- determinism


def attempt_trace(seed):
    backend = make(12, seed)
    frame = backend.camera.capture(1.0)
    pose = backend.world.top_grasp_pose(np.random.default_rng(seed))
    record = run_attempt(backend, pose, action_by_name("f"))
    after = backend.camera.capture(1.0)
    return frame.depth_m, after.depth_m, record.as_dict(), backend.wrist.read(0.1).force_n


def test_same_seed_gives_identical_frames_and_outcomes():
    a, b = attempt_trace(3), attempt_trace(3)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert a[2] == b[2]
    np.testing.assert_array_equal(a[3], b[3])
    c = attempt_trace(4)
    assert not np.array_equal(a[0], c[0], equal_nan=True)
    assert a[2] != c[2]


# ---------------------------------------------------------------- rendering


def test_floor_and_cable_heights_in_the_render():
    backend = make(1, seed=5, edge_dropout=False)
    clean, ids = backend.camera.render_clean()
    inside = np.zeros_like(ids, bool)
    inside[60:380, 40:360] = True  # well inside the bin walls
    floor = inside & (ids < 0)
    np.testing.assert_allclose(clean[floor], CAMERA_Z_M, atol=1e-4)  # floor_z = 0, camera 1 m above it
    height = heights(clean)
    harness = next(iter(backend.world.harnesses.values()))
    line = harness.lines[0][5:-5]  # away from the connectors
    u, v, _ = backend.camera.renderer.project(line).T
    on_centre = height[np.round(v).astype(int), np.round(u).astype(int)]
    # one layer: the cable's top is its diameter (8-10 mm) above the floor, across the whole cable
    assert np.median(np.abs(on_centre - 2 * harness.radius_m)) < 0.0005
    assert 0.008 - 0.0005 <= 2 * harness.radius_m <= 0.010 + 0.0005
    assert np.percentile(height[ids >= 0], 99) <= 0.02  # connector blocks a little higher


def test_stacked_harnesses_rise_layer_by_layer():
    backend = make(12, seed=2)
    clean, ids = backend.camera.render_clean()
    top = heights(clean)[ids >= 0]
    assert np.percentile(top, 5) < 0.012  # some cable lies on the floor
    assert np.percentile(top, 95) > 0.025  # and some on two or more others
    for harness in backend.world.harnesses.values():
        # stacking never sinks a cable into the floor
        assert harness.points()[:, 2].min() >= harness.radius_m - 1e-6


def test_sensor_noise_and_dropout_as_configured():
    backend = make(10, seed=1, edge_dropout=False, dropout_fraction=0.015)
    frame = backend.camera.capture(1.0)
    frame.validate()
    clean, _ = backend.camera.render_clean()
    nan = np.isnan(frame.depth_m)
    assert 0.008 <= nan.mean() <= 0.02
    noise = (frame.depth_m - clean)[~nan]
    assert 0.0007 <= noise.std() <= 0.0013
    with_edges = make(10, seed=1).camera.capture(1.0)
    assert np.isnan(with_edges.depth_m).mean() <= 0.015 + 0.03


def test_render_is_fast_enough():
    backend = make(18, seed=0)
    renderer, harnesses = backend.camera.renderer, backend.world.visible_harnesses()
    rng = np.random.default_rng(0)
    best = math.inf
    for _ in range(3):
        started = time.perf_counter()
        renderer.add_sensor_effects(renderer.render_clean(harnesses)[0], rng)
        best = min(best, time.perf_counter() - started)
    assert best < 0.1  # about 15-20 ms on a laptop core; loose for busy CI machines


# ---------------------------------------------------------------- grasping


def test_grasp_across_an_isolated_cable_holds_it():
    backend = make(1, seed=0)
    harness_id = next(iter(backend.world.harnesses))
    grasp(backend, cable_grasp(backend))
    assert backend.gripper.is_holding()
    assert backend.world.held_ids == (harness_id,)
    assert backend.gripper.width_m() == pytest.approx(2 * backend.world.harnesses[harness_id].radius_m)


def test_grasp_above_the_cable_or_on_the_floor_holds_nothing():
    backend = make(1, seed=0)
    pose = cable_grasp(backend)
    grasp(backend, dataclasses.replace(pose, z_m=pose.z_m + 0.004 + backend.world.config.grasp_centre_tolerance_m))
    assert not backend.gripper.is_holding()
    backend = make(6, seed=0)
    grasp(backend, free_floor_point(backend))
    assert not backend.gripper.is_holding()
    assert backend.gripper.width_m() == pytest.approx(0.0)
    assert backend.referee.last_attempt().outcome == "empty"


def test_two_cables_between_the_fingers_are_both_held():
    backend = make(12, seed=0)
    world = backend.world
    # find a top grasp whose 40 mm opening also spans a neighbour at the same height: widen the search
    for seed in range(40):
        backend = make(12, seed=seed)
        world = backend.world
        for harness in world.visible_harnesses():
            p = world.dense_points(harness)
            for i in range(0, len(p), 25):
                pose = TcpPose(float(p[i, 0]), float(p[i, 1]), float(p[i, 2]), 0.0)
                for yaw in np.linspace(0, np.pi, 8, endpoint=False):
                    pose = dataclasses.replace(pose, yaw_rad=float(yaw))
                    if len(world.caught_between_fingers(pose)) == 2:
                        grasp(backend, pose)
                        assert len(world.held_ids) == 2
                        assert backend.referee.last_attempt().outcome == "multiple"
                        return
    pytest.fail("no double grasp found")


# ---------------------------------------------------------------- arm


def test_unreachable_waypoint_is_named_and_nothing_moves():
    backend = make(3, seed=0)
    start = backend.arm.tcp_pose()
    motion = Motion("approach", (TcpPose(0.4, 0.0, 0.3, 0.0), TcpPose(2.0, 0.0, 0.3, 0.0), TcpPose(0.4, 0, 0.2, 0)))
    with pytest.raises(Unreachable) as caught:
        backend.arm.start_motion(motion)
    assert caught.value.waypoint_index == 1 and "waypoint 1" in str(caught.value)
    backend.clock.sleep(5.0)
    assert backend.arm.tcp_pose() == start
    assert backend.arm.motion_log == []
    assert backend.arm.poll_motion().state is MotionState.IDLE


def test_motions_run_on_simulated_time_without_polling():
    backend = make(3, seed=0)
    target = TcpPose(0.5, 0.1, 0.3, 0.2)
    backend.arm.start_motion(Motion("approach", (target,), nominal_duration_s=2.0))
    with pytest.raises(DeviceFault):
        backend.arm.start_motion(Motion("home", (target,)))
    backend.clock.sleep(1.0)
    progress = backend.arm.poll_motion()
    assert progress.state is MotionState.RUNNING and progress.fraction == pytest.approx(0.5)
    backend.clock.sleep(10.0)  # one long sleep: the motion ends on its own at t = 2 s
    assert backend.arm.poll_motion().state is MotionState.DONE
    assert backend.arm.tcp_pose() == target
    backend.arm.start_motion(Motion("home", (TcpPose(0.45, 0.0, 0.45, 0.0),)))
    backend.clock.sleep(0.5)
    backend.arm.stop()
    held = backend.arm.tcp_pose()
    backend.clock.sleep(5.0)
    assert backend.arm.poll_motion().state is MotionState.STOPPED and backend.arm.tcp_pose() == held


# ---------------------------------------------------------------- outcome statistics


def test_success_grows_with_action_complexity_and_falls_with_clutter():
    actions = tuple(action_by_name(n) for n in ("dl", "f", "tfs"))
    table = measure_table(FakeConfig(), (6, 18), n_bins=45, seed=1, actions=actions)
    sim = {n: row["sim"] / row["n"] for n, row in table.items()}
    overall = (sim[6] + sim[18]) / 2
    dl, f, tfs = overall
    # same grasp and latent for every action of a bin, so the comparison is paired
    assert f - dl >= 0.2, overall
    assert tfs - f >= 0.03, overall
    assert 0.25 <= dl <= 0.6 and tfs >= 0.8, overall
    assert sim[6].mean() - sim[18].mean() >= 0.1, sim
    p = {n: row["p"] / row["n"] for n, row in table.items()}
    assert np.all(np.diff(p[6]) > 0) and np.all(np.diff(p[18]) > 0) and np.all(p[6] > p[18])


def test_a_freed_harness_stays_free_and_earlier_actions_imply_later_ones():
    backend = make(12, seed=9)
    pose = backend.world.top_grasp_pose(np.random.default_rng(0))
    record = run_attempt(backend, pose, action_by_name("tfs"))
    if record.is_free:
        assert record.outcome == "single" and record.placed_count == 1
        assert backend.world.model.p_success(record.features, record.difficulty, record.freed_at) > record.latent
    else:
        assert record.outcome in ("multiple", "dropped")


# ---------------------------------------------------------------- forces, place, recover


def lifted(backend, action="dl"):
    """Grasp (an isolated harness across its cable, else a top cable) and run the action's motions."""
    if backend.referee.objects_in_bin() == 1:
        pose = cable_grasp(backend)
    else:
        pose = backend.world.top_grasp_pose(np.random.default_rng(0))
    grasp(backend, pose)
    disentangle(backend, pose, action_by_name(action))
    return backend.referee.last_attempt()


def test_empty_gripper_reads_zero_after_bias():
    backend = make(3, seed=0)
    backend.wrist.set_bias()
    backend.clock.sleep(0.5)
    assert backend.wrist.read(0.1).force_magnitude_n < 0.25


def test_a_free_harness_weighs_its_own_weight_and_place_delivers_it():
    backend = make(1, seed=0, base_logit=12.0)  # nothing to disentangle
    backend.wrist.set_bias()
    record = lifted(backend)
    assert record.is_free
    mass = backend.world.harnesses[record.target_id].shape.mass_kg(backend.world.config)
    force = backend.wrist.read(0.1)
    assert 0.5 <= force.force_magnitude_n <= 1.05
    assert force.force_magnitude_n == pytest.approx(mass * 9.81, abs=0.2)
    assert np.linalg.norm(force.torque_nm) < 0.1
    run_motion(backend, Motion("place", (PLACE_POSE,)))
    backend.gripper.open()
    assert backend.referee.objects_in_bin() == 0
    assert backend.referee.last_placed_count() == 1
    assert record.outcome == "single" and record.disposition == "placed"


def test_an_entangled_harness_pulls_and_drags_others_out():
    backend = make(8, seed=0, base_logit=-30.0, grip_force_limit_n=50.0)  # never comes free, never slips
    backend.wrist.set_bias()
    record = lifted(backend)
    assert not record.is_free
    assert backend.wrist.read(0.1).force_magnitude_n > 1.5
    mass = backend.world.harnesses[record.target_id].shape.mass_kg(backend.world.config)
    backend.arm.start_motion(Motion("place", (PLACE_POSE,)))
    backend.clock.sleep(1.0)
    assert backend.wrist.read(0.1).force_magnitude_n >= 1.8 * mass * 9.81  # more than one harness hangs there
    backend.clock.sleep(10.0)
    assert backend.referee.last_placed_count() in (2, 3)
    assert backend.referee.objects_in_bin() == 8 - backend.referee.last_placed_count()
    assert record.outcome == "multiple"


def test_recover_puts_the_harness_back():
    backend = make(8, seed=0, base_logit=-30.0, grip_force_limit_n=50.0)
    record = lifted(backend, "h")
    before = backend.world.harnesses[record.target_id].pose_xy_yaw
    run_motion(backend, Motion("recover", (TcpPose(0.45, 0.0, 0.3, 0.0), TcpPose(0.45, 0.0, 0.12, 0.0))))
    backend.gripper.open()
    assert backend.referee.objects_in_bin() == 8
    assert not backend.gripper.is_holding()
    assert record.disposition == "recovered"
    assert backend.world.harnesses[record.target_id].pose_xy_yaw != before
    assert backend.world.airborne == set()


def test_a_harness_pulling_harder_than_the_grip_slips_out():
    backend = make(8, seed=0, base_logit=-30.0, drag_force_min_n=10.0, grip_force_limit_n=8.0)
    record = lifted(backend)
    assert record.outcome == "dropped" and record.slipped_s is not None
    assert not backend.gripper.is_holding() and backend.gripper.width_m() == 0.0
    run_motion(backend, Motion("place", (PLACE_POSE,)))
    assert backend.referee.last_placed_count() == 0 and backend.referee.objects_in_bin() == 8


def test_reload_bin_draws_a_fresh_layout():
    backend = make(6, seed=0)
    first = backend.camera.render_clean()[0].copy()
    backend.referee.reload_bin(9)
    assert backend.referee.objects_in_bin() == 9
    assert not np.array_equal(first, backend.camera.render_clean()[0])


# ---------------------------------------------------------------- faults


def test_camera_faults():
    backend = make(3, seed=0)
    backend.faults.inject("camera_timeout")
    t0 = backend.clock.now()
    with pytest.raises(DeviceTimeout, match="camera_timeout"):
        backend.camera.capture(0.7)
    assert backend.clock.now() - t0 == pytest.approx(0.7)
    backend.faults.inject("nan_frame")
    assert np.isnan(backend.camera.capture(1.0).depth_m).all()
    assert np.isfinite(backend.camera.capture(1.0).depth_m).any()  # times=1: the next frame is fine


def test_force_sensor_silence_is_persistent_until_cleared():
    backend = make(3, seed=0)
    backend.faults.inject("ft_silence", times=None)
    for _ in range(3):
        with pytest.raises(DeviceTimeout, match="ft_silence"):
            backend.wrist.read(0.05)
    backend.faults.clear()
    backend.wrist.read(0.05)


def test_empty_grasp_fault_closes_on_nothing():
    backend = make(1, seed=0)
    backend.faults.inject("empty_grasp")
    grasp(backend, cable_grasp(backend))
    assert not backend.gripper.is_holding()


def test_motion_fault_strikes_midway_during_the_named_kind():
    backend = make(3, seed=0)
    backend.faults.inject("motion_fault", during="lift")
    run_motion(backend, Motion("approach", (TcpPose(0.45, 0.0, 0.3, 0.0),)))  # not a lift: unaffected
    backend.arm.start_motion(lift_motion(TcpPose(0.45, 0.0, 0.05, 0.0)))
    backend.clock.sleep(10.0)
    with pytest.raises(DeviceFault, match="motion_fault") as caught:
        backend.arm.poll_motion()
    assert caught.value.device == "arm"
    progress = backend.arm.poll_motion()
    assert progress.state is MotionState.STOPPED and progress.fraction == pytest.approx(0.5)


def test_estop_during_a_motion_latches_until_reset():
    backend = make(3, seed=0)
    backend.faults.inject("estop", during="helix")
    backend.arm.start_motion(Motion("helix", (TcpPose(0.5, 0.1, 0.35, 0.0), TcpPose(0.6, 0.0, 0.4, 0.0))))
    backend.clock.sleep(20.0)
    with pytest.raises(SafetyStop, match="estop"):
        backend.arm.poll_motion()
    n_started = len(backend.arm.motion_log)
    with pytest.raises(SafetyStop):
        backend.arm.start_motion(Motion("home", (TcpPose(0.45, 0.0, 0.45, 0.0),)))
    assert len(backend.arm.motion_log) == n_started  # nothing started after the fault
    backend.faults.reset_estop()
    run_motion(backend, Motion("home", (TcpPose(0.45, 0.0, 0.45, 0.0),)))
    assert backend.arm.poll_motion().state is MotionState.DONE


def test_estop_now_stops_the_running_motion():
    backend = make(3, seed=0)
    backend.arm.start_motion(Motion("approach", (TcpPose(0.5, 0.1, 0.3, 0.0),), nominal_duration_s=4.0))
    backend.clock.sleep(1.0)
    backend.faults.inject("estop")
    held = backend.arm.tcp_pose()
    backend.clock.sleep(5.0)
    assert backend.arm.tcp_pose() == held
    with pytest.raises(SafetyStop):
        backend.arm.poll_motion()
    with pytest.raises(SafetyStop):
        backend.arm.start_motion(Motion("home", (TcpPose(0.45, 0.0, 0.45, 0.0),)))


def test_unknown_fault_is_refused():
    backend = make(1, seed=0)
    with pytest.raises(ValueError, match="camera_timeout"):
        backend.faults.inject("gremlins")
    with pytest.raises(ValueError):
        backend.faults.inject("nan_frame", during="lift")


# ---------------------------------------------------------------- config


def test_config_accepts_toml_lists_and_names_bad_fields():
    config = FakeConfig(reach_min_m=[0.0, -0.5, 0.0], helix_logit=[0.0, 1.0, 2.0, 3.0])
    assert config.reach_min_m == (0.0, -0.5, 0.0) and isinstance(config.helix_logit, tuple)
    with pytest.raises(ValueError, match="cable_radius_min_m"):
        FakeConfig(cable_radius_min_m=0.01, cable_radius_max_m=0.005)
    with pytest.raises(ValueError, match="duration_helix_s"):
        FakeConfig(duration_helix_s=0.0)
