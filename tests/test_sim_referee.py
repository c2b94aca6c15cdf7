"""The referee judges from the physics: a harness hooked through another drags it out, a free one comes alone."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.observation import CameraModel
from core.poses import TcpPose
from hal import primitives
from hal.errors import DeviceFault
from hal.geometry import BinGeometry, GripperGeometry
from hal.sim import SimConfig, build_sim_backend, delivery
from hal.sim.delivery import share_outside_bin
from hal.sim.handmade import as_placements, polyline_layout, ring, straight
from hal.types import Motion, MotionState

CAMERA = CameraModel.looking_down(400, 440, 909.0, (0.525, 0.065, 1.0))
BIN = BinGeometry(center_x_m=0.525, center_y_m=0.065)
HAND = GripperGeometry()
PICK = primitives.PickGeometry()
HELIX = primitives.HelixParams()
R = 0.0045
STIFF = SimConfig(bending_stiffness_nm2=0.02)  # rings that keep their shape when lifted, so a link holds


def rings(linked: bool):
    """Ring A flat on the floor, arching over B where they cross; B standing through A (linked) or aside."""
    a = ring((0.45, 0.065, R), 0.08, turns=1.06, start_rad=math.pi / 2, arch_m=2 * R + 0.005, arch_at_rad=0.0)
    if linked:
        b = ring((0.53, 0.065, R + 0.071), 0.07, turns=1.06, plane="xz")
    else:
        b = ring((0.63, 0.16, R), 0.07, turns=0.9)
    return a, b


def scene(*layouts, config=STIFF):
    backend = build_sim_backend(config, CAMERA, BIN, HAND, 0, 0)
    backend.load_scene(as_placements(*layouts))
    backend.connect()
    backend.wrist.set_bias()
    return backend


def run(backend, motion, step_s=0.05):
    backend.arm.start_motion(motion)
    while backend.arm.poll_motion().state is MotionState.RUNNING:
        backend.clock.sleep(step_s)


def grasp_near(backend, index, xy):
    """Close across harness `index` at its segment nearest `xy`, tips on its centre line."""
    starts, ends = backend.world.segment_ends(index)
    k = int(np.argmin(np.linalg.norm((starts + ends)[:, :2] / 2 - xy, axis=1)))
    p, axis = (starts[k] + ends[k]) / 2, ends[k] - starts[k]
    pose = TcpPose(float(p[0]), float(p[1]), float(p[2]), math.atan2(axis[1], axis[0]) + math.pi / 2)
    run(backend, primitives.approach(backend.arm.tcp_pose(), pose, PICK))
    run(backend, primitives.descend(pose))
    backend.gripper.close()
    while backend.gripper.is_moving():
        backend.clock.sleep(0.05)
    return pose


def lift_and_place(backend, grasp):
    run(backend, primitives.lift(grasp, HELIX, 1.2))
    run(backend, primitives.place(backend.arm.tcp_pose(), PICK))
    backend.gripper.open()
    backend.clock.sleep(0.5)


@pytest.mark.parametrize("linked, placed", [(True, 2), (False, 1)])
def test_a_direct_lift_drags_out_a_linked_ring_and_not_a_free_one(linked, placed):
    backend = scene(*rings(linked))
    grasp = grasp_near(backend, 0, (0.37, 0.065))
    assert backend.world.held_ids() == (backend.world.harnesses[0].harness_id,)
    lift_and_place(backend, grasp)
    assert backend.referee.last_placed_count() == placed
    assert backend.referee.objects_in_bin() == 2 - placed
    record = backend.referee.last_attempt()
    assert record.outcome == ("multiple" if linked else "single")
    assert record.peak_pull_n > (1.5 if linked else 0.0) * backend.world.harnesses[0].mass_kg * 9.81
    # delivered harnesses are parked out of the camera's view
    _, ids = backend.camera.render_clean()
    assert (ids >= 0).any() != (placed == 2)


def test_recover_puts_the_harness_back_into_the_bin():
    backend = scene(straight((0.40, 0.065, R), (0.65, 0.065, R)), config=SimConfig())
    grasp = grasp_near(backend, 0, (0.52, 0.065))
    run(backend, primitives.lift(grasp, HELIX, 1.2))
    run(backend, primitives.recover(backend.arm.tcp_pose(), (BIN.center_x_m, BIN.center_y_m), PICK))
    backend.gripper.open()
    backend.clock.sleep(1.5)
    assert backend.referee.objects_in_bin() == 1
    assert share_outside_bin(backend.world, 0) == 0.0
    starts, _ = backend.world.segment_ends(0)
    assert starts[:, 2].max() < 0.03  # lying in the bin again
    assert backend.referee.last_attempt().disposition == "released"


def test_place_counts_what_the_physics_delivered_and_reload_refills():
    backend = build_sim_backend(SimConfig(), CAMERA, BIN, HAND, 3, 2)
    backend.connect()
    assert backend.referee.objects_in_bin() == 3
    world = backend.world
    top = max(range(3), key=lambda i: world.segment_ends(i)[0][:, 2].max())
    starts, _ = world.segment_ends(top)
    grasp = grasp_near(backend, top, starts[int(np.argmax(starts[:, 2])), :2])
    assert backend.gripper.is_holding()
    lift_and_place(backend, grasp)
    placed = backend.referee.last_placed_count()
    assert placed >= 1 and backend.referee.objects_in_bin() == 3 - placed
    assert not backend.gripper.is_holding()
    backend.referee.reload_bin(4)
    assert backend.referee.objects_in_bin() == 4
    assert backend.arm.poll_motion().state is MotionState.IDLE
    run(backend, Motion("home", (TcpPose(0.45, 0.0, 0.45, 0.0),), 0.5))  # the devices work on the new bin


def draped_over_the_wall():
    """A cable lying on the floor, up the +x wall, over the rim and a little way down outside: about a
    quarter of it out of the bin, the rest inside."""
    wall_x = BIN.center_x_m + BIN.size_x_m / 2
    rim_z = BIN.floor_z_m + BIN.wall_height_m + 0.01 + R
    return polyline_layout(
        np.array(
            [
                (0.55, -0.06, R),
                (wall_x - 0.01, -0.06, R),
                (wall_x - 0.005, -0.06, rim_z),
                (wall_x + 0.03, -0.06, rim_z),
                (wall_x + 0.035, -0.06, rim_z - 0.08),
            ]
        )
    )


@pytest.mark.parametrize("dragged_share, placed", [(0.5, 1), (0.1, 2)])
def test_a_harness_draped_over_the_rim_is_dragged_out_only_beyond_the_configured_share(dragged_share, placed):
    free = ring((0.45, 0.15, R), 0.07, turns=0.9)
    backend = scene(free, draped_over_the_wall(), config=SimConfig(dragged_share=dragged_share))
    backend.clock.sleep(0.5)  # the draped cable comes to rest on the rim
    assert 0.1 < share_outside_bin(backend.world, 1) < 0.5
    lift_and_place(backend, grasp_near(backend, 0, (0.38, 0.15)))
    assert backend.referee.last_placed_count() == placed
    assert backend.referee.objects_in_bin() == 2 - placed


def test_a_carry_that_blows_up_is_replayed_from_its_start_at_a_finer_timestep(monkeypatch):
    backend = scene(*rings(linked=False))
    world = backend.world
    run(backend, primitives.lift(grasp_near(backend, 0, (0.37, 0.065)), HELIX, 1.2))
    before = world.snapshot()
    real_carry, timesteps = delivery._carry, []

    def blows_up_at(coarsest_fine_s):
        def carry(w, timestep_s):
            timesteps.append(timestep_s)
            real_carry(w, timestep_s)
            if timestep_s > coarsest_fine_s:  # as a diverged carry ends: a state that is not finite
                w.data.qvel[0] = math.nan
                w.check_finite()

        return carry

    monkeypatch.setattr(delivery, "_carry", blows_up_at(0.002))
    delivery._carry_out(world)
    assert timesteps == [0.004, 0.002]
    assert world.model.opt.timestep == 0.004 and world.data.time == before.data.time
    retried = world.data.qpos.copy()
    # the same as carrying at 2 ms from the start: nothing of the blown-up try is left in the state
    world.restore(before)
    real_carry(world, 0.002)
    assert np.array_equal(world.data.qpos, retried)

    world.restore(before)
    timesteps.clear()
    monkeypatch.setattr(delivery, "_carry", blows_up_at(0.0))
    with pytest.raises(DeviceFault, match="carry to the output bin, at every timestep down to 1 ms"):
        delivery._carry_out(world)
    assert timesteps == [0.004, 0.002, 0.001] and world.model.opt.timestep == 0.004
