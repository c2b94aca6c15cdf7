"""policy/threshold.py: Module III's figures on fully labelled scenes and the choice of p_thld."""

from __future__ import annotations

import numpy as np
import pytest

from core.actions import ACTION_NAMES
from policy.threshold import figures, full_label_matrix, reference_figures, threshold_figures, tune_p_thld

DL, TFS = 0, len(ACTION_NAMES) - 1


def outcomes_of(*rows: str) -> np.ndarray:
    """Scenes as strings of seven 0/1, dl first."""
    return np.array([[c == "1" for c in row] for row in rows], dtype=bool)


def test_figures_count_the_wins_of_the_chosen_actions_and_their_complexity():
    f = figures("x", np.array([TFS, DL]), outcomes_of("0000001", "1111111"))
    assert f.success_rate == 1.0 and f.mean_complexity == 3.0 and f.picks == {"dl": 1, "tfs": 1}
    assert figures("y", np.array([DL, DL]), outcomes_of("0000001", "1111111")).success_rate == 0.5


def test_references_are_always_dl_always_tfs_and_the_cheapest_win():
    dl, tfs, oracle = reference_figures(outcomes_of("0010000", "1000000", "0000000"))
    assert (dl.success_rate, tfs.success_rate) == (1 / 3, 0.0)
    assert oracle.success_rate == 2 / 3 and oracle.picks == {"dl": 1, "hs": 1, "tfs": 1}  # tfs where none won


def test_full_labels_must_name_every_action():
    assert full_label_matrix([dict.fromkeys(ACTION_NAMES, 1)]).shape == (1, 7)
    with pytest.raises(ValueError, match="not for all"):
        full_label_matrix([{"dl": 1}])


def test_the_lowest_cost_threshold_within_the_tolerance_of_the_best_success_is_chosen():
    # scene 0: only tfs works and the model is unsure of dl; scenes 1-3: dl works and the model is sure of it
    outcomes = outcomes_of("0000001", "1111111", "1111111", "1111111")
    scores = np.full((4, 7), 0.95)
    scores[0, :TFS] = 0.7
    p, table = tune_p_thld(scores, outcomes, grid=(0.5, 0.8, 0.99), tolerance=0.0)
    rates = [f.success_rate for f in table]
    assert rates == [0.75, 1.0, 1.0]  # 0.5: dl everywhere; 0.8: tfs only where needed; 0.99: tfs everywhere
    assert p == 0.8  # as good as 0.99, at a quarter of its mean complexity
    # a tolerance of a quarter of the scenes buys the cheapest rule, dl everywhere
    assert tune_p_thld(scores, outcomes, grid=(0.5, 0.8, 0.99), tolerance=0.25)[0] == 0.5


def test_threshold_figures_check_the_shapes():
    with pytest.raises(ValueError, match="scores"):
        threshold_figures(np.zeros((2, 7)), outcomes_of("1111111"))
    with pytest.raises(ValueError, match="tolerance"):
        tune_p_thld(np.zeros((1, 7)), outcomes_of("1111111"), tolerance=1.0)
