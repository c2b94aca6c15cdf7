import numpy as np

from behaviors.force_check import DROPPED, ENTANGLED, FREE, ForceCheckParams, judge_force

P = ForceCheckParams(harness_weight_n=0.8)


def trace(forces_n, dt_s=0.05):
    """(t, |F|) samples one tick apart."""
    return np.column_stack([np.arange(len(forces_n)) * dt_s, forces_n])


def test_single_harness_weight_is_free():
    verdict, why = judge_force(np.full(20, 0.82), trace(np.linspace(0.8, 0.85, 50)), P, holding=True)
    assert verdict == FREE and "0.82" in why


def test_heavy_hold_is_entangled():
    assert judge_force(np.full(20, 2.4), trace(np.linspace(0.8, 2.4, 50)), P, holding=True)[0] == ENTANGLED


def test_pull_still_up_at_the_end_of_the_action_is_entangled_even_if_hold_is_light():
    forces = np.concatenate([np.full(40, 0.8), np.linspace(0.8, 3.0, 10)])
    assert judge_force(np.full(20, 1.1), trace(forces), P, holding=True)[0] == ENTANGLED


def test_pull_that_fell_back_before_the_end_tore_free():
    # a high pull until 0.35 s before the end: later than the last quarter, earlier than the rise window
    forces = np.concatenate([np.full(40, 0.8), np.full(6, 7.5), np.full(7, 0.8)])
    assert judge_force(np.full(20, 0.8), trace(forces), P, holding=True)[0] == FREE


def test_no_load_or_open_gripper_is_dropped():
    assert judge_force(np.full(20, 0.05), trace(np.zeros(10)), P, holding=True)[0] == DROPPED
    assert judge_force(np.full(20, 0.8), trace(np.zeros(10)), P, holding=False)[0] == DROPPED


def test_no_trace_falls_back_to_the_hold_load():
    assert judge_force(np.full(20, 0.8), [], P, holding=True)[0] == FREE
