"""The simulated bin: harness trees, determinism for a seed, bit-identical replays, config checks."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from core.observation import CameraModel
from core.poses import TcpPose
from hal.errors import DeviceFault
from hal.geometry import BinGeometry, GripperGeometry
from hal.sim import HARNESS_KINDS, SimConfig, build_sim_backend
from hal.sim.delivery import share_outside_bin
from hal.sim.harness import make_layout, segment_tree
from hal.sim.scene import STIRRER_PARKED_M
from hal.sim.shuffle import stir_path
from hal.types import Motion, MotionState

CAMERA = CameraModel.looking_down(400, 440, 909.0, (0.525, 0.065, 1.0))
BIN = BinGeometry(center_x_m=0.525, center_y_m=0.065)
HAND = GripperGeometry()


def make(n_objects=4, seed=0, **config):
    return build_sim_backend(SimConfig(**config), CAMERA, BIN, HAND, n_objects, seed)


def run(backend, motion, step_s=0.05):
    backend.arm.start_motion(motion)
    while backend.arm.poll_motion().state is MotionState.RUNNING:
        backend.clock.sleep(step_s)


# ---------------------------------------------------------------- harness shapes


@pytest.mark.parametrize("kind", sorted(HARNESS_KINDS))
def test_harness_kinds_have_their_length_branches_and_connectors(kind):
    config = SimConfig(harness_kind=kind)
    for seed in range(5):
        layout = make_layout(np.random.default_rng(seed), config)
        main = layout.lines[0]
        main_length = np.linalg.norm(np.diff(main, axis=0), axis=1).sum()
        assert main_length == pytest.approx(HARNESS_KINDS[kind].length_m, rel=0.03)
        assert HARNESS_KINDS[kind].branches_min <= len(layout.lines) - 1 <= HARNESS_KINDS[kind].branches_max
        assert len(layout.connectors) == len(layout.lines) + 1  # both main ends and every branch end
        assert 2 * config.cable_radius_min_m <= 2 * layout.radius_m <= 2 * config.cable_radius_max_m


def test_segment_tree_is_connected_parents_first_with_a_connector_on_every_end():
    config = SimConfig()
    layout = make_layout(np.random.default_rng(3), config)
    segments = segment_tree(layout)
    n_points = sum(len(line) for line in layout.lines) - len(layout.branch_starts)
    assert len(segments) == n_points - 1  # a tree over all the points
    for s in segments[1:]:
        parent = segments[s.parent]
        assert s.parent < s.index
        np.testing.assert_allclose(s.start, parent.end if s.at_parent_end else parent.start)
        np.testing.assert_allclose(s.frame[:, 0], (s.end - s.start) / s.length_m, atol=1e-9)
    assert sum(s.connector is not None for s in segments) == len(layout.connectors)
    assert all(0.5 < s.length_m / config.segment_length_m < 1.5 for s in segments)


def named(model, geoms, block_name):
    """The geoms among `geoms` of one kind of block (`hal.sim.harness.Block.name`), in order."""
    return [g for g in geoms if model.geom(g).name.endswith(block_name)]


def stacked_blocks(model, geoms, base_name, top_name, top_size, count):
    """The (base, top) geom pairs of parts built of two blocks: `count` > 0 of them, each top of `top_size` and
    on its base's segment."""
    bases, tops = named(model, geoms, base_name), named(model, geoms, top_name)
    assert len(bases) == len(tops) == count > 0
    for base, top in zip(bases, tops):
        np.testing.assert_allclose(2 * model.geom_size[top], top_size)
        assert model.geom_bodyid[base] == model.geom_bodyid[top]  # on the same segment
    return list(zip(bases, tops))


def test_clip_heads_sit_across_the_outer_end_of_their_tabs_and_count_as_clips():
    head = (0.016, 0.004, 0.008)
    backend = make(2, clip_head_size_m=head)
    model = backend.world.model
    for h in backend.world.harnesses:
        for tab, top in stacked_blocks(model, h.clip_geoms, "p", "q", head, len(h.layout.clips)):
            # in the segment's frame (x along it), the head's inner face is the tab's outer face: one T
            tab_out, head_out = abs(model.geom_pos[tab][1]), abs(model.geom_pos[top][1])
            assert head_out - head[1] / 2 == pytest.approx(tab_out + model.geom_size[tab][1], abs=1e-9)
            assert model.geom_pos[top][0] == pytest.approx(model.geom_pos[tab][0])
    plain = make(2).world
    assert all(named(plain.model, h.clip_geoms, "p") == list(h.clip_geoms) for h in plain.harnesses)


def test_connector_latches_sit_on_top_of_the_far_end_of_their_housings_and_count_as_connectors():
    latch = (0.015, 0.010, 0.006)
    backend = make(2, connector_latch_size_m=latch)
    model = backend.world.model
    for h in backend.world.harnesses:
        assert not named(model, h.clip_geoms, "l")
        for housing, top in stacked_blocks(model, h.connector_geoms, "k", "l", latch, len(h.layout.connectors)):
            (hx, _, hz), (lx, ly, lz) = model.geom_pos[housing], model.geom_pos[top]
            assert lz - latch[2] / 2 == pytest.approx(hz + model.geom_size[housing][2], abs=1e-9)  # on its top
            assert lx + latch[0] / 2 == pytest.approx(hx + model.geom_size[housing][0], abs=1e-9)  # flush, far end
            assert ly == 0.0
    plain = make(2).world
    assert all(named(plain.model, h.connector_geoms, "k") == list(h.connector_geoms) for h in plain.harnesses)
    with pytest.raises(ValueError, match="connector_latch_size_m"):
        SimConfig(connector_latch_size_m=(0.01, 0.0, 0.005))


def test_model_gives_each_harness_its_own_contact_bit():
    backend = make(3)
    model = backend.world.model
    for h in backend.world.harnesses:
        types = set(model.geom_contype[h.cable_geoms])
        assert len(types) == 1
        bit = types.pop()
        assert all(model.geom_conaffinity[h.cable_geoms] & bit == 0)  # not itself
        assert all(model.geom_conaffinity[h.cable_geoms] & 1)  # the bin
    bits = [model.geom_contype[h.cable_geoms[0]] for h in backend.world.harnesses]
    assert len(set(bits)) == len(bits)


# ---------------------------------------------------------------- determinism


def test_a_settled_bin_is_inside_the_walls_at_rest_and_deterministic_for_a_seed():
    a, b, c = make(5, seed=1), make(5, seed=1), make(5, seed=2)
    np.testing.assert_array_equal(a.world.data.qpos, b.world.data.qpos)
    assert not np.array_equal(a.world.data.qpos[:7], c.world.data.qpos[:7])
    depth_a, ids_a = a.camera.render_clean()
    depth_b, ids_b = b.camera.render_clean()
    np.testing.assert_array_equal(depth_a, depth_b)
    np.testing.assert_array_equal(ids_a, ids_b)
    np.testing.assert_array_equal(a.camera.capture(3.0).depth_m, b.camera.capture(3.0).depth_m)
    world = a.world
    assert world.max_speed_m_s() < SimConfig().settle_speed_m_s
    for i in range(len(world.harnesses)):
        starts, ends = world.segment_ends(i)
        points = np.vstack([starts, ends])
        assert share_outside_bin(world, i) == 0.0
        assert points[:, 2].min() > -0.002  # nothing sank through the floor


def test_a_filled_bin_rests_until_every_harness_sleeps_before_the_cell_looks_at_it():
    """Settling cut short leaves a pile that still moves; the rest under the motions' options stops it, so a
    grasp planned on the capture still finds its part."""

    def midpoints_moved_m(world, seconds):
        before = [np.add(*world.segment_ends(i)) / 2 for i in world.in_bin_indices()]
        world.advance_to(world.data.time + seconds)
        after = [np.add(*world.segment_ends(i)) / 2 for i in world.in_bin_indices()]
        return max(np.linalg.norm(b - a, axis=1).max() for a, b in zip(before, after))

    unrested = make(5, seed=6, shuffle_turns=0, settle_time_max_s=0.1, rest_time_max_s=0.0).world
    assert not unrested.bin_is_asleep()
    assert midpoints_moved_m(unrested, 1.0) > 0.005
    rested = make(5, seed=6, shuffle_turns=0, settle_time_max_s=0.1).world
    assert rested.bin_is_asleep()
    assert 0.1 < rested.settle_time_s <= 0.1 + SimConfig().rest_time_max_s + 0.05
    assert rested.data.time == 0.0  # filling is the operator's time, not the cell's
    assert midpoints_moved_m(rested, 1.0) == 0.0


def test_a_plastic_set_moves_the_cable_springs_towards_the_shape_the_bin_left_them_in():
    """With `rest_shape_set` 1 the springs hold each cable as it lies once the bin is filled (no spring torque);
    at 0 they pull towards the made rings; the filling itself is the same."""

    def spring_torque(world):
        world.model.opt.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)  # a sleeping tree keeps stale forces
        mujoco.mj_forward(world.model, world.data)
        return np.abs(world.data.qfrc_spring).sum()

    made = make(4, seed=5, rest_time_max_s=0.0).world
    setting = make(4, seed=5, rest_time_max_s=0.0, rest_shape_set=1.0).world
    np.testing.assert_array_equal(made.data.qpos, setting.data.qpos)  # the same fill, before any rest
    assert spring_torque(made) > 1e-3
    assert spring_torque(setting) < 1e-9 * spring_torque(made) + 1e-12
    half = make(4, seed=5, rest_time_max_s=0.0, rest_shape_set=0.5).world
    assert 0.3 * spring_torque(made) < spring_torque(half) < 0.7 * spring_torque(made)
    with pytest.raises(ValueError, match="rest_shape_set"):
        SimConfig(rest_shape_set=1.5)


@pytest.mark.parametrize("rest_before_capture", [True, False])
def test_a_pile_still_moving_comes_to_rest_before_a_capture_of_a_run(rest_before_capture):
    """A pile a pick disturbed creeps on under soft contacts; the camera lets it rest first, off the cell's
    clock, so that the fingers meet the pile the frame shows."""
    backend = make(
        5, seed=6, shuffle_turns=0, settle_time_max_s=0.1, rest_time_max_s=0.0, rest_before_capture=rest_before_capture
    )
    world = backend.world
    world.config = dataclasses.replace(world.config, rest_time_max_s=8.0)  # as a pile in the middle of a run
    assert not world.bin_is_asleep()
    started_s = backend.clock.now()
    backend.camera.capture(3.0)
    assert backend.clock.now() - started_s == pytest.approx(SimConfig().capture_time_s)
    assert world.bin_is_asleep() is rest_before_capture


def test_the_bin_settles_at_its_own_solver_tolerance_impratio_and_friction():
    """A looser tolerance or firmer friction for motions leaves the settled pile as it was; settling under
    them changes it."""
    default = make(4, seed=3)
    loose_motions = make(4, seed=3, solver_tolerance=1e-3)
    loose_settle = make(4, seed=3, solver_tolerance=1e-3, settle_solver_tolerance=1e-3)
    np.testing.assert_array_equal(default.world.data.qpos, loose_motions.world.data.qpos)
    assert not np.array_equal(default.world.data.qpos, loose_settle.world.data.qpos)
    assert loose_motions.world.model.opt.tolerance == 1e-3  # ... and the motions then run at theirs
    firm_motions = make(4, seed=3, friction_impratio=5.0)
    firm_settle = make(4, seed=3, friction_impratio=5.0, settle_friction_impratio=5.0)
    np.testing.assert_array_equal(default.world.data.qpos, firm_motions.world.data.qpos)
    assert not np.array_equal(default.world.data.qpos, firm_settle.world.data.qpos)
    assert firm_motions.world.model.opt.impratio == 5.0
    rough = SimConfig().friction + 0.3
    rough_motions = make(4, seed=3, friction=rough)
    rough_settle = make(4, seed=3, friction=rough, settle_friction=rough)
    np.testing.assert_array_equal(default.world.data.qpos, rough_motions.world.data.qpos)
    assert not np.array_equal(default.world.data.qpos, rough_settle.world.data.qpos)
    assert np.all(rough_motions.world.model.geom_friction[default.world.scene.geom_harness >= 0, 0] == rough)


def _contact_frictions(world) -> dict[str, set[float]]:
    """Sliding friction of the current contacts: {'cable-cable' | 'cable-bin': {values}}."""
    m, d = world.model, world.data
    mujoco.mj_forward(m, d)
    found: dict[str, set[float]] = {}
    for contact in d.contact[: d.ncon]:
        cables = sum(world.scene.geom_harness[g] >= 0 for g in (contact.geom1, contact.geom2))
        found.setdefault("cable-cable" if cables == 2 else "cable-bin", set()).add(round(float(contact.friction[0]), 6))
    return found


def test_cables_slide_on_the_bin_at_its_own_friction_when_one_is_set():
    """`bin_friction` sets what cables meet on the bin floor, walls and table (0: `friction`, as before);
    between cables `friction` still holds. Sleep off, so that the resting pile's contacts are computed."""
    as_before = _contact_frictions(make(4, seed=3, sleep=False).world)
    slippery = _contact_frictions(make(4, seed=3, sleep=False, bin_friction=0.4).world)
    assert as_before == {"cable-cable": {SimConfig().friction}, "cable-bin": {SimConfig().friction}}
    assert slippery == {"cable-cable": {SimConfig().friction}, "cable-bin": {0.4}}


def filled_alike(**motion_only):
    """The same pile with and without options of the motions only, as filled (the rest before a capture runs
    under the motions' options: none here); they must lie exactly alike."""
    as_filled = {"sleep": False, "rest_time_max_s": 0.0}
    default, changed = make(4, seed=3, **as_filled), make(4, seed=3, **motion_only, **as_filled)
    np.testing.assert_array_equal(default.world.data.qpos, changed.world.data.qpos)
    return default, changed


def test_contacts_take_the_motion_impedance_while_the_bin_is_filled_at_its_own():
    """`contact_impedance` hardens the contacts of motions only: the pile is filled at `settle_contact_impedance`,
    so it lies exactly as at the default, and its live contacts then carry the harder impedance."""
    hard = (0.99, 0.99, 0.002)
    default, harder = filled_alike(contact_impedance=hard)
    for backend, expected in ((default, SimConfig().contact_impedance), (harder, hard)):
        m, d = backend.world.model, backend.world.data
        mujoco.mj_forward(m, d)
        assert d.ncon > 0
        np.testing.assert_allclose(d.contact.solimp[: d.ncon, :3], np.tile(expected, (d.ncon, 1)))


def test_noslip_is_off_while_a_bin_is_filled_so_the_pile_is_filled_as_at_the_default():
    default, noslip = filled_alike(noslip_iterations=10)
    assert (default.world.model.opt.noslip_iterations, noslip.world.model.opt.noslip_iterations) == (0, 10)
    with pytest.raises(ValueError, match="noslip_iterations: must be >= 0"):
        SimConfig(noslip_iterations=-1)


def test_a_bad_contact_impedance_is_refused_with_what_it_must_be():
    with pytest.raises(ValueError, match=r"contact_impedance: must be \(dmin, dmax, width\)"):
        SimConfig(contact_impedance=(0.9, 1.0, 0.001))
    with pytest.raises(ValueError, match="settle_contact_impedance: must have 3 values"):
        SimConfig(settle_contact_impedance=(0.9, 0.95))


def test_the_shuffle_rod_stirs_near_the_floor_inside_the_walls_at_its_speed():
    config = SimConfig(shuffle_turns=2)
    path = stir_path(config, BIN)
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    assert steps.max() <= config.shuffle_speed_m_s * config.timestep_s + 1e-12
    rim_z = BIN.floor_z_m + BIN.wall_height_m
    assert path[0, 2] > rim_z and path[-1, 2] > rim_z  # enters and leaves from above the walls
    assert path[:, 2].min() == pytest.approx(BIN.floor_z_m + config.shuffle_tip_height_m)
    x_min, x_max, y_min, y_max = BIN.interior_xy(config.shuffle_rod_radius_m)
    assert x_min < path[:, 0].min() and path[:, 0].max() < x_max
    assert y_min < path[:, 1].min() and path[:, 1].max() < y_max
    around = np.unwrap(np.arctan2(path[:, 1] - BIN.center_y_m, path[:, 0] - BIN.center_x_m))
    assert around[-1] - around[0] == pytest.approx(2 * 2 * np.pi, abs=1e-6)


def test_a_shuffled_bin_is_stirred_deterministically_and_left_at_rest_inside_the_walls():
    plain, a, b = make(5, seed=4, shuffle_turns=0), make(5, seed=4, shuffle_turns=1), make(5, seed=4, shuffle_turns=1)
    np.testing.assert_array_equal(a.world.data.qpos, b.world.data.qpos)
    assert not np.allclose(plain.world.data.qpos, a.world.data.qpos, atol=0.01)  # the rod moved the pile
    world = a.world
    assert world.settle_time_s > plain.world.settle_time_s
    assert world.max_speed_m_s() < SimConfig().settle_speed_m_s
    assert tuple(world.data.mocap_pos[world.scene.stirrer_mocap]) == STIRRER_PARKED_M  # out of the way again
    for i in range(len(world.harnesses)):
        assert share_outside_bin(world, i) == 0.0


def test_snapshot_replays_are_bit_identical():
    backend = make(4, seed=5)
    world = backend.world
    top = max(range(len(world.harnesses)), key=lambda i: world.segment_ends(i)[0][:, 2].max())
    starts, _ = world.segment_ends(top)
    p = starts[int(np.argmax(starts[:, 2]))]
    saved = backend.snapshot()

    def lift():
        run(backend, Motion("approach", (TcpPose(p[0], p[1], p[2], 0.3),), 1.0))
        run(backend, Motion("lift", (TcpPose(p[0], p[1], 0.2, 0.3),), 1.0))
        return world.data.qpos.copy(), backend.wrist.read(0.1).force_n, backend.clock.now()

    first = lift()
    backend.restore(saved)
    second = lift()
    np.testing.assert_array_equal(first[0], second[0])
    np.testing.assert_array_equal(first[1], second[1])
    assert first[2] == second[2]


def test_physics_clock_is_physics_time_and_splits_like_one_sleep():
    a, b = make(2, seed=4), make(2, seed=4)
    for backend in (a, b):
        backend.arm.start_motion(Motion("approach", (TcpPose(0.5, 0.1, 0.2, 0.0),), 1.0))
    a.clock.sleep(0.6)
    for _ in range(12):
        b.clock.sleep(0.05)
    assert a.clock.now() == pytest.approx(b.clock.now())
    assert abs(a.world.data.time - a.clock.now()) <= a.world.model.opt.timestep / 2 + 1e-12
    np.testing.assert_array_equal(a.world.data.mocap_pos, b.world.data.mocap_pos)


def test_a_diverged_physics_state_is_a_device_fault_not_a_silent_reset():
    backend = make(2, seed=4)
    backend.world.data.qvel[0] = np.nan
    with pytest.raises(DeviceFault, match="diverged"):
        backend.clock.sleep(0.1)


# ---------------------------------------------------------------- config


def test_config_names_a_bad_value():
    with pytest.raises(ValueError, match="backend.sim.harness_kind"):
        SimConfig(harness_kind="huge")
    with pytest.raises(ValueError, match="contact_timeconst_s"):
        SimConfig(timestep_s=0.01, contact_timeconst_s=0.008)
    with pytest.raises(ValueError, match="trajectory_source"):
        SimConfig(trajectory_source="teleport")
    with pytest.raises(ValueError, match="shuffle_circle_share.*along the wall"):
        SimConfig(shuffle_circle_share=0.6)  # the rod's circle would leave the bin
    with pytest.raises(ValueError, match="clip_head_size_m.*all 0"):
        SimConfig(clip_head_size_m=(0.01, 0.0, 0.008))
    with pytest.raises(ValueError, match="rest_time_max_s.*>= 0"):
        SimConfig(rest_time_max_s=-1.0)
    config = SimConfig(reach_min_m=[0.0, -0.5, 0.0])  # TOML arrays arrive as lists
    assert config.reach_min_m == (0.0, -0.5, 0.0)
    assert dataclasses.replace(config, harness_kind="long").kind.length_m == 1.15


def test_solver_settings_are_the_ones_that_hold_up_in_big_piles():
    model = make(1).world.model
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_DISCRETE
    assert model.opt.solver == mujoco.mjtSolver.mjSOL_CG
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert model.opt.enableflags & mujoco.mjtEnableBit.mjENBL_SLEEP
    assert model.opt.timestep == pytest.approx(0.004)
