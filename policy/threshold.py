"""Module III's threshold p_thld chosen on fully labelled held-out scenes, and the figures it is chosen by.

A fully labelled scene (`cell datagen`) tried every action on one grasp, so for any threshold the action
Module III would pick there, and whether it worked, are known. The paper's p_thld = 0.5 suits a model whose
probabilities straddle 0.5; trained on the simulated cell, where a direct lift works about two times in three,
every (grasp, action) pair scores above 0.5 and Module III always picks `dl`. The threshold that suits a model
is part of the model: `cell train` records the one chosen here in the checkpoint, and the cell uses it unless
`policy.p_thld` names a number.

The rule: success first, then cost. Among the thresholds of the grid, take those whose success rate is within
`tolerance` of the best one's, and of these the one with the lowest mean action complexity (ties: the higher
success, then the lower threshold).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from core.actions import ACTION_NAMES, ACTIONS, MOST_COMPLEX
from policy.asp_policy import COMPLEXITIES, FALLBACK_INDEX, predicted_action_index

THRESHOLD_GRID = tuple(round(0.5 + 0.05 * i, 2) for i in range(10))  # 0.50 ... 0.95
DEFAULT_TOLERANCE = 0.03


@dataclass(frozen=True)
class ChoiceFigures:
    """How a way of choosing actions did on the scenes: success rate, mean complexity A, picks per action."""

    name: str
    success_rate: float
    mean_complexity: float
    scenes: int
    picks: dict[str, int]

    def as_dict(self) -> dict:
        return asdict(self)


def is_full_label(successes: dict | None) -> bool:
    """True when a sample's {action name: 0/1} holds every action's outcome (a `cell datagen` scene)."""
    return bool(successes) and set(successes) == set(ACTION_NAMES)


def full_label_matrix(successes: list[dict]) -> np.ndarray:
    """(S, 7) bool: every scene's outcome of every action, from each scene's {action name: 0/1}."""
    for i, s in enumerate(successes):
        if not is_full_label(s):
            raise ValueError(f"scene {i} has outcomes for {sorted(s)}, not for all of {', '.join(ACTION_NAMES)}")
    return np.array([[bool(s[a]) for a in ACTION_NAMES] for s in successes], dtype=bool).reshape(-1, len(ACTIONS))


def figures(name: str, chosen: np.ndarray, outcomes: np.ndarray) -> ChoiceFigures:
    """Figures of the action indices `chosen` (one per scene) against the scenes' outcomes (S, 7)."""
    chosen = np.asarray(chosen, dtype=int)
    if len(chosen) == 0:
        raise ValueError("no scenes to score")
    won = outcomes[np.arange(len(chosen)), chosen]
    picks = {a: int((chosen == i).sum()) for i, a in enumerate(ACTION_NAMES) if (chosen == i).any()}
    return ChoiceFigures(name, float(won.mean()), float(COMPLEXITIES[chosen].mean()), len(chosen), picks)


def reference_figures(outcomes: np.ndarray) -> list[ChoiceFigures]:
    """Always dl, always tfs, and the oracle (the cheapest action that worked; tfs where none did)."""
    n = len(outcomes)
    cheapest = np.where(outcomes.any(axis=1), outcomes.argmax(axis=1), FALLBACK_INDEX)
    return [
        figures("always dl", np.zeros(n, int), outcomes),
        figures(f"always {MOST_COMPLEX.name}", np.full(n, FALLBACK_INDEX), outcomes),
        figures("oracle (cheapest win)", cheapest, outcomes),
    ]


def threshold_figures(scores: np.ndarray, outcomes: np.ndarray, grid=THRESHOLD_GRID) -> list[ChoiceFigures]:
    """Module III on each scene's (1, 7) scores at every threshold of the grid."""
    scores = np.asarray(scores, dtype=float)
    if scores.shape != outcomes.shape:
        raise ValueError(f"scores {scores.shape} and outcomes {outcomes.shape} must both be (scenes, 7)")
    return [
        figures(f"p_thld {p:g}", np.array([predicted_action_index(row, p) for row in scores]), outcomes) for p in grid
    ]


def tune_p_thld(
    scores: np.ndarray, outcomes: np.ndarray, grid=THRESHOLD_GRID, tolerance: float = DEFAULT_TOLERANCE
) -> tuple[float, list[ChoiceFigures]]:
    """(the chosen threshold, the figures at every threshold of the grid): see the module's rule."""
    if not 0.0 <= tolerance < 1.0:
        raise ValueError(f"tolerance must be in [0, 1), got {tolerance}")
    table = threshold_figures(scores, outcomes, grid)
    best = max(f.success_rate for f in table)
    candidates = [
        (f.mean_complexity, -f.success_rate, p)
        for p, f in zip(grid, table)
        if f.success_rate >= best - tolerance - 1e-12
    ]
    return min(candidates)[2], table


def threshold_record(scores: np.ndarray, outcomes: np.ndarray, **provenance) -> dict:
    """What a checkpoint records of its threshold (metrics["threshold"]): the rule's pick on these scenes, the
    figures at every threshold of the grid and of the references; `provenance` says where the scenes came from."""
    p_thld, table = tune_p_thld(scores, outcomes)
    return {
        "p_thld": p_thld,
        "tolerance": DEFAULT_TOLERANCE,
        "scenes": len(outcomes),
        "chosen": table[THRESHOLD_GRID.index(p_thld)].as_dict(),
        "figures": [f.as_dict() for f in table],
        "references": [f.as_dict() for f in reference_figures(outcomes)],
        **provenance,
    }


def format_figures(f: ChoiceFigures) -> str:
    wins = round(f.success_rate * f.scenes)
    picks = ", ".join(f"{a} {n}" for a, n in f.picks.items())
    return f"{f.name:<24} {100 * f.success_rate:5.1f} % ({wins}/{f.scenes})  A {f.mean_complexity:.2f}  chose: {picks}"
