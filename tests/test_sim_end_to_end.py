"""The whole pick tree, unchanged, on the physics-simulated cell (the backend built here and passed in)."""

from __future__ import annotations

import pytest

import cell.experiment
from cell.experiment import configure, run_task
from cell.factory import camera_model
from hal.sim import SimBackend, SimConfig, build_sim_backend


def sim_backends(monkeypatch, sim_config: SimConfig) -> list[SimBackend]:
    """Make run_task build the sim backend for its config (the config's own backend name is left alone)."""
    built = []

    def make_sim_backend(config, seed):
        backend = build_sim_backend(
            sim_config, camera_model(config), config.bin, config.hand.geometry(), config.task.objects, seed
        )
        built.append(backend)
        return backend

    monkeypatch.setattr(cell.experiment, "make_backend", make_sim_backend)
    return built


@pytest.fixture
def on_sim(monkeypatch):
    return sim_backends(monkeypatch, SimConfig())


def test_the_tree_picks_from_a_simulated_bin(on_sim):
    config = configure(policy="tfs", objects=3, max_attempts=2)
    result, backend = run_task(config, seed=1)
    assert isinstance(backend, SimBackend) and backend is on_sim[0]
    summary = result.summary
    assert result.fault is None, summary
    assert summary["backend"] == "sim"
    assert 1 <= summary["attempts"] <= 2
    outcomes = [r["outcome"] for r in result.records]
    assert set(outcomes) <= {"single", "multiple", "dropped", "empty_grasp", "recovered"}
    delivered = sum(r["placed_count"] or 0 for r in result.records)
    assert summary["objects_left"] == backend.referee.objects_in_bin()
    # a harness that slipped out of the fingers on the way is neither placed nor, if it fell outside, in the bin
    assert 3 - delivered - outcomes.count("dropped") <= summary["objects_left"] <= 3 - delivered
    motions = [kind for _, kind in backend.arm.motion_log]
    assert motions[:6] == ["approach", "descend", "lift", "helix", "spin", "place"]
    assert summary["sim_time_s"] > 15.0  # capture, approach, an 8.7 s tfs, place: simulated time


def test_a_device_fault_stops_the_sim_cell_with_its_typed_error(on_sim):
    config = configure(policy="dl", objects=2, max_attempts=3)
    result, _ = run_task(config, seed=2, prepare=lambda backend: backend.faults.inject("camera_timeout"))
    assert result.fault is not None and result.fault.kind == "DeviceTimeout"
    assert result.summary["attempts"] == 0


def test_the_arm_driven_by_the_nextage_planner_grasps_what_its_fingers_close_on(monkeypatch):
    # planner-timed motions end between physics steps: each close must still be judged before the tree reads it
    built = sim_backends(monkeypatch, SimConfig(trajectory_source="nextage"))
    config = configure(policy="dl", objects=4, max_attempts=4)
    result, backend = run_task(config, seed=3)
    assert backend is built[0] and result.fault is None, result.summary
    assert [r["outcome"] for r in result.records].count("empty_grasp") == 0
    assert len(backend.world.attempts) == len(result.records)  # one grasp per attempt, none judged late
