"""The sim-only features of a grasped harness: what touches it and what lies on it, without changing the state."""

from __future__ import annotations

import mujoco
import numpy as np

from hal.sim import SimConfig
from hal.sim.handmade import straight
from hal.sim.held_features import held_harness_features
from tests.test_sim_referee import R, grasp_near, scene

UNDER = straight((0.40, 0.065, R), (0.65, 0.065, R))
ACROSS = straight((0.60, -0.05, 3 * R), (0.60, 0.18, 3 * R))  # crosses UNDER near its +x end, on top of it
ASIDE = straight((0.40, 0.16, R), (0.65, 0.16, R))


def grasped(*layouts, at=(0.45, 0.065)):
    backend = scene(*layouts, config=SimConfig())
    backend.clock.sleep(0.5)  # ACROSS comes to rest on UNDER
    grasp_near(backend, 0, at)
    return backend


def test_a_harness_with_another_lying_across_it_is_touched_and_covered():
    features = held_harness_features(grasped(UNDER, ACROSS).world)
    assert features["touching_harnesses"] == 1 and features["contacts"] >= 1
    # ACROSS is one 9 mm cable over a 25 cm one: a few of its test points lie under it
    assert 0.0 < features["covered_share"] < 0.3
    assert 0.3 < features["linking_max"] == features["linking_sum"] < 0.6  # one crossing: about half a turn


def test_a_harness_lying_alone_is_neither_touched_nor_covered():
    features = held_harness_features(grasped(UNDER, ASIDE).world)
    assert {k: features[k] for k in ("contacts", "touching_harnesses", "covered_share")} == {
        "contacts": 0,
        "touching_harnesses": 0,
        "covered_share": 0.0,
    }
    assert features["linking_max"] < 0.05  # parallel cables 10 cm apart barely wind about each other


def test_measuring_leaves_the_world_state_as_it_was():
    world = grasped(UNDER, ACROSS).world
    before = mujoco.MjData(world.model)
    mujoco.mj_copyData(before, world.model, world.data)
    flags = world.model.opt.enableflags
    held_harness_features(world)
    assert world.model.opt.enableflags == flags and world.data.ncon == before.ncon
    for field in ("qpos", "qvel", "qacc_warmstart", "tree_asleep"):
        assert np.array_equal(getattr(world.data, field), getattr(before, field)), field


def test_nothing_held_gives_no_features():
    backend = scene(UNDER, config=SimConfig())
    assert held_harness_features(backend.world) is None
