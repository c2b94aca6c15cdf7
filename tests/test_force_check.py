import numpy as np

from behaviors.force_check import DROPPED, ENTANGLED, FREE, ForceCheckParams, judge_force

P = ForceCheckParams(harness_weight_n=0.8)


def test_single_harness_weight_is_free():
    verdict, why = judge_force(np.full(20, 0.82), np.linspace(0.8, 0.85, 50), P, holding=True)
    assert verdict == FREE and "0.82" in why


def test_heavy_hold_is_entangled():
    assert judge_force(np.full(20, 2.4), np.linspace(0.8, 2.4, 50), P, holding=True)[0] == ENTANGLED


def test_rise_at_end_of_action_is_entangled_even_if_hold_is_light():
    trace = np.concatenate([np.full(40, 0.8), np.linspace(0.8, 3.0, 10)])
    assert judge_force(np.full(20, 1.1), trace, P, holding=True)[0] == ENTANGLED


def test_early_rise_that_tore_free_is_free():
    trace = np.concatenate([np.linspace(0.8, 3.0, 10), np.full(40, 0.8)])
    assert judge_force(np.full(20, 0.8), trace, P, holding=True)[0] == FREE


def test_no_load_or_open_gripper_is_dropped():
    assert judge_force(np.full(20, 0.05), np.zeros(10), P, holding=True)[0] == DROPPED
    assert judge_force(np.full(20, 0.8), np.zeros(10), P, holding=False)[0] == DROPPED
