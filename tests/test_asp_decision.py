"""Module III (action-grasp inference) on hand-made score tables: no torch needed."""

import subprocess
import sys

import numpy as np
import pytest

from cell.experiment import configure
from cell.factory import bin_workspace, make_backend
from core.actions import ACTION_NAMES, ACTIONS
from policy.asp_policy import AspPolicy, choose_pair, predicted_action_index, ranked_pairs
from policy.plan import Plan

TFS = ACTION_NAMES.index("tfs")


@pytest.fixture(scope="module")
def fake_frame():
    config = configure(objects=8)
    return make_backend(config, seed=3).camera.capture(3.0), config.fge_params(), bin_workspace(config)


def test_all_pairs_below_threshold_fall_back_to_best_fge_grasp_with_tfs():
    scores = np.full((3, 7), 0.49)
    choice = choose_pair(scores, [0.2, 0.9, 0.5])
    assert choice.fallback and choice.grasp_index == 1 and choice.action_index == TFS
    assert "tfs" in choice.reason and "0.50" in choice.reason


def test_lowest_complexity_wins_over_a_higher_score_and_a_better_grasp():
    scores = np.zeros((2, 7))
    scores[0, 5] = 0.99  # best grasp, only tf passes
    scores[1, 2] = 0.51  # worse grasp, hs passes
    choice = choose_pair(scores, [0.9, 0.1])
    assert not choice.fallback
    assert (choice.grasp_index, ACTIONS[choice.action_index].name) == (1, "hs")


def test_tie_in_complexity_goes_to_the_highest_fge_score_not_the_highest_probability():
    scores = np.zeros((3, 7))
    scores[0, 1], scores[1, 1], scores[2, 1] = 0.95, 0.6, 0.7
    choice = choose_pair(scores, [0.3, 0.8, 0.5])  # grasp 1 has the best FGE score
    assert (choice.grasp_index, choice.action_index) == (1, 1)


def test_asp_tie_break_takes_the_highest_probability_of_the_chosen_action():
    scores = np.zeros((3, 7))
    scores[0, 1], scores[1, 1], scores[2, 1] = 0.95, 0.6, 0.7
    scores[1, 6] = 0.99  # a more complex action scoring higher elsewhere does not count
    choice = choose_pair(scores, [0.3, 0.8, 0.5], tie_break="asp")
    assert (choice.grasp_index, choice.action_index) == (0, 1)
    assert "highest p" in choice.reason


def test_asp_tie_break_ranks_the_fallback_by_the_fallback_action_and_equal_scores_by_fge():
    scores = np.full((3, 7), 0.1)
    scores[:, -1] = [0.2, 0.4, 0.3]
    choice = choose_pair(scores, [0.9, 0.1, 0.5], p_thld=0.5, tie_break="asp")
    assert choice.fallback and choice.grasp_index == 1
    scores[:, 2] = 0.7  # equal probabilities: the best FGE grasp, then the one listed first
    assert choose_pair(scores, [0.2, 0.9, 0.9], tie_break="asp").grasp_index == 1


def test_ranked_pairs_follow_the_tie_break():
    scores = np.zeros((3, 7))
    scores[:, 0] = [0.6, 0.9, 0.7]
    fge = [0.9, 0.1, 0.5]
    assert ranked_pairs(scores, fge, tie_break="fge")[:3] == [(0, 0), (2, 0), (1, 0)]
    assert ranked_pairs(scores, fge, tie_break="asp")[:3] == [(1, 0), (2, 0), (0, 0)]
    with pytest.raises(ValueError, match="tie_break"):
        choose_pair(scores, fge, tie_break="height")


def test_equal_fge_scores_go_to_the_grasp_listed_first():
    scores = np.zeros((3, 7))
    scores[1, 3] = scores[2, 3] = 0.8
    assert choose_pair(scores, [0.5, 0.5, 0.5]).grasp_index == 1
    # and for the fallback too
    assert choose_pair(np.zeros((3, 7)), [0.5, 0.7, 0.7]).grasp_index == 1


def test_threshold_is_inclusive_and_configurable():
    scores = np.zeros((1, 7))
    scores[0, 0] = 0.5
    assert choose_pair(scores, [1.0]).action_index == 0
    assert choose_pair(scores, [1.0], p_thld=0.6).fallback
    scores[0, 4] = 0.6
    assert ACTIONS[choose_pair(scores, [1.0], p_thld=0.6).action_index].name == "fs"


def test_predicted_action_of_one_grasp():
    assert predicted_action_index([0.1, 0.2, 0.6, 0.7, 0.8, 0.9, 0.95]) == 2
    assert predicted_action_index([0.1] * 7) == TFS
    assert predicted_action_index([0.9] * 7) == 0


@pytest.mark.parametrize(
    "scores, fge, p",
    [
        (np.zeros((2, 6)), [0, 0], 0.5),  # wrong number of actions
        (np.zeros((0, 7)), [], 0.5),  # no grasp
        (np.zeros((2, 7)), [0], 0.5),  # one FGE score for two grasps
        (np.full((1, 7), np.nan), [0], 0.5),
        (np.zeros((1, 7)), [0], 1.5),
    ],
)
def test_bad_tables_are_clear_errors(scores, fge, p):
    with pytest.raises(ValueError):
        choose_pair(scores, fge, p)


def test_the_decision_module_does_not_import_torch():
    code = "import sys, policy.asp_policy; sys.exit('torch' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


class _TableScorer:
    """Stands in for a model: a fixed table per call."""

    def __init__(self, scores):
        self.scores = scores
        self.calls = []

    def score_pairs(self, frame, workspace, grasps_uv):
        self.calls.append(list(grasps_uv))
        return self.scores[: len(grasps_uv)]


def test_policy_plans_the_chosen_pair_with_every_pair_score(fake_frame):
    frame, fge, workspace = fake_frame
    scores = np.zeros((10, 7))
    scores[:, 6] = 0.9
    scores[3, 1] = 0.7  # the fourth candidate: h
    scorer = _TableScorer(scores)
    plan = AspPolicy(scorer, fge, workspace).plan(frame)
    assert isinstance(plan, Plan) and plan.policy == "asp"
    n = len(plan.grasps)
    assert plan.pair_scores.shape == (n, 7) and len(scorer.calls) == 1  # scored once, all pairs
    if n > 3:
        assert plan.grasp == plan.grasps[3] and plan.action.name == "h"
    assert plan.reason.startswith("ASP")
