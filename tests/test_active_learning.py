"""Algorithm 1's rules on hand-made cases: which samples are logical, how many move, the seed set."""

import numpy as np
import pytest

from core.actions import ACTION_NAMES
from policy.active_learning import (
    is_failure_logical,
    is_logical,
    is_success_logical,
    neighbourhood_optimal_actions,
    neighbourhoods,
    select_seed,
    select_transfers,
    transfer_quota,
)

A = {name: i for i, name in enumerate(ACTION_NAMES)}


@pytest.mark.parametrize(
    "success, label, predicted, s_logical, f_logical",
    [
        (True, "tfs", "hs", True, False),  # redundant label: a simpler action would do
        (True, "hs", "hs", True, False),  # equal complexity is success-logical
        (True, "dl", "f", False, False),  # succeeded with less than the model thinks it needs: not logical
        (False, "h", "f", False, True),  # failed with too simple an action
        (False, "f", "f", False, False),  # the model says f suffices, yet it failed: not logical
        (False, "tfs", "hs", False, False),
    ],
)
def test_logical_definitions(success, label, predicted, s_logical, f_logical):
    assert is_success_logical(success, A[label], A[predicted]) is s_logical
    assert is_failure_logical(success, A[label], A[predicted]) is f_logical
    assert is_logical(success, A[label], A[predicted]) is (s_logical or f_logical)


def test_transfer_quota_follows_algorithm_1():
    # while i <= r N: floor(r N) + 1 moves, never more than the pool
    assert [transfer_quota(n, 0.4) for n in (0, 1, 2, 5, 10, 92, 428)] == [0, 1, 1, 3, 5, 37, 172]


class _FixedOrder:
    """An rng whose permutation is the given order (to know which sample is visited when)."""

    def __init__(self, order):
        self.order = order

    def permutation(self, rows):
        assert sorted(self.order) == sorted(rows.tolist())
        return np.array(self.order)


def test_transfers_move_exactly_the_logical_samples_in_visiting_order_up_to_the_quota():
    # row: (label action, success, predicted action)
    pool = {
        0: ("tfs", True, "hs"),  # success-logical
        1: ("dl", True, "f"),  # not logical
        2: ("h", False, "f"),  # failure-logical
        3: ("f", False, "f"),  # not logical
        4: ("tf", True, "tf"),  # success-logical
        5: ("dl", False, "h"),  # failure-logical
        6: ("hs", True, "tfs"),  # not logical
        7: ("fs", True, "dl"),  # success-logical
        8: ("fs", False, "dl"),  # not logical
        9: ("h", False, "tfs"),  # failure-logical
    }
    labels = np.array([A[pool[r][0]] for r in range(10)])
    success = np.array([pool[r][1] for r in range(10)])
    predicted = {r: A[pool[r][2]] for r in range(10)}
    order = [6, 3, 9, 1, 0, 8, 4, 2, 5, 7]
    # quota floor(0.4 * 10) + 1 = 5: the first five logical samples met: 9, 0, 4, 2, 5
    moved = select_transfers(list(range(10)), predicted, labels, success, 0.4, _FixedOrder(order))
    assert moved == [9, 0, 4, 2, 5]
    # a larger ratio: every logical sample, and none of the others
    moved = select_transfers(list(range(10)), predicted, labels, success, 1.0, _FixedOrder(order))
    assert sorted(moved) == [0, 2, 4, 5, 7, 9]
    # a pool with nothing logical moves nothing
    assert select_transfers([1, 3], predicted, labels, success, 0.4, _FixedOrder([3, 1])) == []


def test_neighbourhoods_bucket_the_object_count():
    assert neighbourhoods([1, 3, 4, 6, 7, 12, 13, 18, 19, 40, None]).tolist() == [0, 0, 1, 1, 2, 3, 4, 5, 6, 6, -1]


def _table(spec):
    """spec: {(objects, action): (successes, attempts)} -> arrays of one row per attempt."""
    actions, successes, objects = [], [], []
    for (n, action), (s, k) in spec.items():
        actions += [A[action]] * k
        successes += [True] * s + [False] * (k - s)
        objects += [n] * k
    return np.array(actions), np.array(successes), objects


def test_neighbourhood_optimal_action_is_module_iii_on_smoothed_success_rates():
    spec = {}
    for action in ACTION_NAMES:  # two objects: everything works
        spec[(2, action)] = (8, 10)
    rates_18 = {"dl": 1, "h": 2, "hs": 3, "f": 4, "fs": 6, "tf": 7, "tfs": 8}  # 18 objects: fs is the first >= 0.5
    for action, s in rates_18.items():
        spec[(18, action)] = (s, 10)
    actions, successes, objects = _table(spec)
    optimal = neighbourhood_optimal_actions(actions, successes, neighbourhoods(objects), 0.5)
    assert {h: ACTION_NAMES[a] for h, a in optimal.items()} == {0: "dl", 5: "fs"}


def test_seed_keeps_samples_consistent_with_the_neighbourhood_optimum_balanced_over_actions():
    spec = {(2, a): (8, 10) for a in ACTION_NAMES}
    spec.update({(18, a): (s, 10) for a, s in {"dl": 1, "h": 2, "hs": 3, "f": 4, "fs": 6, "tf": 7, "tfs": 8}.items()})
    actions, successes, objects = _table(spec)
    rows, info = select_seed(actions, successes, objects, p_thld=0.5, seed=0, seed_fraction=1.0)
    assert info["neighbourhood_optimal"] == {"0": "dl", "5": "fs"}
    objects = np.array(objects)

    def consistent(r):
        if objects[r] == 2:  # optimum dl: every success is consistent, no failure is
            return bool(successes[r])
        return bool(successes[r]) == (actions[r] >= A["fs"])  # optimum fs: successes from fs, failures below

    assert all(consistent(r) for r in rows)
    # candidates per action: dl 8 + 9 = 17, h 8 + 8, hs 8 + 7, f 8 + 6, fs 8 + 6, tf 8 + 7, tfs 8 + 8
    assert info["candidates_per_action"] == {"dl": 17, "h": 16, "hs": 15, "f": 14, "fs": 14, "tf": 15, "tfs": 16}
    assert info["quota_per_action"] == 15
    counts = np.bincount(actions[rows], minlength=7)
    assert counts.tolist() == [15, 15, 15, 14, 14, 15, 15]
    assert rows == sorted(rows) and select_seed(actions, successes, objects, 0.5, 0, 1.0)[0] == rows
    # the paper's seed share: at most 0.4 x 140 / 7 = 8 per action
    small, info = select_seed(actions, successes, objects, p_thld=0.5, seed=0)
    assert info["quota_per_action"] == 8 and np.bincount(actions[small], minlength=7).tolist() == [8] * 7
    assert all(consistent(r) for r in small)


def test_seed_judges_a_fully_labelled_sample_by_its_own_cheapest_success():
    # three scenes of 10 objects, every action tried on each: one where only f and above work, one where
    # nothing works, and one where dl works but h does not (a sample that contradicts Table I's premise)
    scenes = {
        "from_f": dict(zip(ACTION_NAMES, [0, 0, 0, 1, 1, 1, 1])),
        "none": dict.fromkeys(ACTION_NAMES, 0),
        "dl_not_h": dict(zip(ACTION_NAMES, [1, 0, 1, 1, 1, 1, 1])),
    }
    actions, successes, full_labels, names = [], [], [], []
    for name, outcome in scenes.items():
        for action in ACTION_NAMES:
            actions.append(A[action])
            successes.append(bool(outcome[action]))
            full_labels.append(outcome)
            names.append(name)
    rows, info = select_seed(
        actions, successes, [10] * len(actions), p_thld=0.5, seed=0, seed_fraction=1.0, full_labels=full_labels
    )
    assert info["observation_optimal_samples"] == 21
    chosen = {(names[r], ACTION_NAMES[actions[r]]) for r in rows}
    # every action's candidates: from_f 1 each, none: 1 each, dl_not_h: all but h -> median 3, quota 3
    assert chosen == (
        {("from_f", a) for a in ACTION_NAMES}
        | {("none", a) for a in ACTION_NAMES}
        | {("dl_not_h", a) for a in ACTION_NAMES if a != "h"}
    )
    # without the full labels the bucket's optimum (f: dl won 1 of 3) decides for all three scenes
    rows, info = select_seed(actions, successes, [10] * len(actions), p_thld=0.5, seed=0, seed_fraction=1.0)
    assert info["observation_optimal_samples"] == 0 and info["neighbourhood_optimal"] == {"3": "f"}
    chosen = {(names[r], ACTION_NAMES[actions[r]]) for r in rows}
    assert ("dl_not_h", "dl") not in chosen and not {("none", a) for a in ("f", "fs", "tf", "tfs")} & chosen
