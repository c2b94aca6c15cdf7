"""Module III, action-grasp inference, and the learned policy that uses it ("asp": IM, FM, FM-R).

The decision rule (`choose_pair`) is plain numpy, testable without torch: score every
(grasp, action) pair; if all are below p_thld take `tfs`; otherwise the lowest action complexity
among the pairs at or above p_thld. The grasp: the one with the highest FGE score (the paper's rule),
or with `tie_break="asp"` the one where the model predicts that action's success highest.
`choose_pair` is the first of `ranked_pairs`. torch is imported only when a model is loaded.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.actions import ACTIONS, MOST_COMPLEX
from core.observation import DepthFrame
from policy.baselines import detect_grasps_in
from policy.fge import FgeParams
from policy.plan import GraspCandidate, Plan, Policy, ReachCheck, first_reachable

DEFAULT_P_THLD = 0.5  # the paper's
P_THLD_FROM_MODEL = "model"  # policy.p_thld: the threshold `cell train` recorded in the checkpoint
COMPLEXITIES = np.array([a.complexity for a in ACTIONS])
FALLBACK_INDEX = ACTIONS.index(MOST_COMPLEX)
# policy.tie_break: which grasp Module III takes among those that qualify for the chosen action
TIE_BREAKS = ("fge", "asp")
TIE_BREAK_WORDS = {"fge": "ties to the highest FGE", "asp": "ties to the highest p"}


def recorded_p_thld(metrics: dict | None) -> float | None:
    """The threshold `cell train` tuned for a model, from its metrics row (a checkpoint's `metrics`), if any."""
    threshold = (metrics or {}).get("threshold") or {}
    return threshold.get("p_thld")


@dataclass(frozen=True)
class PairChoice:
    grasp_index: int  # into the grasp list (best FGE first)
    action_index: int  # into ACTIONS
    fallback: bool  # True: no pair reached p_thld, so the most complex action at the preferred grasp
    reason: str


def check_tie_break(tie_break: str) -> None:
    if tie_break not in TIE_BREAKS:
        raise ValueError(f"tie_break must be one of {', '.join(TIE_BREAKS)}, got {tie_break!r}")


def _preference(scores, fge, tie_break: str):
    """Sort key of a grasp for an action, smaller first: `fge`, the paper's (the highest FGE score); `asp`,
    the highest predicted success of that action there (then the highest FGE score)."""
    if tie_break == "asp":
        return lambda g, a: (-scores[g, a], -fge[g], g)
    return lambda g, a: (-fge[g], g)


def _checked(pair_scores, fge_scores, p_thld: float, tie_break: str) -> tuple[np.ndarray, np.ndarray]:
    scores = np.asarray(pair_scores, dtype=float)
    fge = np.asarray(fge_scores, dtype=float)
    if scores.ndim != 2 or scores.shape[1] != len(ACTIONS) or scores.shape[0] == 0:
        raise ValueError(f"pair scores must be (n_grasps >= 1, {len(ACTIONS)}), got {scores.shape}")
    if fge.shape != (scores.shape[0],):
        raise ValueError(f"need one FGE score per grasp: {fge.shape} for {scores.shape[0]} grasps")
    if not (np.isfinite(scores).all() and np.isfinite(fge).all()):
        raise ValueError("pair scores and FGE scores must be finite")
    if not 0.0 <= p_thld <= 1.0:
        raise ValueError(f"p_thld must be in [0, 1], got {p_thld}")
    check_tie_break(tie_break)
    return scores, fge


def choose_pair(pair_scores, fge_scores, p_thld: float = DEFAULT_P_THLD, tie_break: str = "fge") -> PairChoice:
    """The paper's Module III on a (n_grasps, n_actions) score table and the grasps' FGE scores.

    Ties (`tie_break`): among the grasps whose pair of the lowest passing complexity reaches p_thld, and for
    the fallback, `fge` (the paper's) takes the highest FGE score, `asp` the highest score of that action;
    then the highest FGE score, then the grasp listed first.
    """
    grasp, action = ranked_pairs(pair_scores, fge_scores, p_thld, tie_break)[0]
    scores, fge = np.asarray(pair_scores, dtype=float), np.asarray(fge_scores, dtype=float)
    passing = scores >= p_thld
    if not passing.any():
        return PairChoice(
            grasp,
            action,
            True,
            f"ASP: all {scores.size} pairs < {p_thld:.2f} (best {scores.max():.2f}): "
            f"{MOST_COMPLEX.name} at grasp #{grasp + 1} ({TIE_BREAK_WORDS[tie_break]})",
        )
    return PairChoice(
        grasp,
        action,
        False,
        f"ASP: lowest complexity with p >= {p_thld:.2f}: {ACTIONS[action].name} "
        f"(A={COMPLEXITIES[action]}) p={scores[grasp, action]:.2f} at grasp #{grasp + 1} "
        f"(FGE {fge[grasp]:.2f}; {TIE_BREAK_WORDS[tie_break]}); "
        f"{int(passing.sum())} of {scores.size} pairs pass",
    )


def ranked_pairs(
    pair_scores, fge_scores, p_thld: float = DEFAULT_P_THLD, tie_break: str = "fge"
) -> list[tuple[int, int]]:
    """Every (grasp index, action index) in Module III's order of preference; `choose_pair` is the first.

    The pairs that reach p_thld, lowest complexity first (then as `choose_pair` breaks ties); after them
    the fallback, the most complex action at each grasp in the same order of grasps.
    A cell whose arm cannot plan the first pair takes the next one.
    """
    scores, fge = _checked(pair_scores, fge_scores, p_thld, tie_break)
    key = _preference(scores, fge, tie_break)
    passing = sorted(zip(*np.nonzero(scores >= p_thld)), key=lambda ga: (COMPLEXITIES[ga[1]], key(*ga)))
    fallback = [(g, FALLBACK_INDEX) for g in sorted(range(len(fge)), key=lambda g: key(g, FALLBACK_INDEX))]
    seen = set()
    return [(int(g), int(a)) for g, a in passing + fallback if (g, a) not in seen and not seen.add((g, a))]


def predicted_action_index(action_scores, p_thld: float = DEFAULT_P_THLD) -> int:
    """ActionGraspInference(o, g, M, tau) for one grasp: the action the rule picks from its 7 scores."""
    row = np.asarray(action_scores, dtype=float).reshape(1, -1)
    return choose_pair(row, np.zeros(1), p_thld).action_index


# ---------------------------------------------------------------------------- scoring with a model


class AspScorer:
    """A loaded ASP model: one depth frame + grasps -> (n_grasps, 7) success probabilities."""

    def __init__(self, model, device, info: dict | None = None, channels_last: bool | None = None):
        import torch

        self.model = model
        self.device = device
        self.info = info or {}
        # NHWC convolutions: a little faster for ResNet-50 on this CPU (benchmarks/plan.py --channels-last),
        # no gain for the compact net
        self.channels_last = model.backbone == "resnet50" if channels_last is None else channels_last
        if self.channels_last:
            self.model.to(memory_format=torch.channels_last)

    @staticmethod
    def from_checkpoint(path: str | Path, device: str = "auto", expect_backbone: str = "auto") -> AspScorer:
        from policy.asp_model import CheckpointError, load_model, resolve_device

        torch_device = resolve_device(device)
        model, info = load_model(path, torch_device)
        if expect_backbone not in ("auto", model.backbone):
            raise CheckpointError(
                f"{path} holds a {model.backbone} model but the config asks for "
                f"{expect_backbone}: set policy.backbone = 'auto' or '{model.backbone}'"
            )
        return AspScorer(model, torch_device, info)

    @property
    def backbone(self) -> str:
        return self.model.backbone

    @property
    def tuned_p_thld(self) -> float | None:
        """The threshold `cell train` chose for this model on fully labelled scenes (policy.threshold), if any."""
        return recorded_p_thld(self.info.get("metrics"))

    def p_thld_for(self, setting: float | str) -> float:
        """policy.p_thld resolved: a number as given; P_THLD_FROM_MODEL: the tuned one, else the paper's."""
        if setting != P_THLD_FROM_MODEL:
            return float(setting)
        return DEFAULT_P_THLD if self.tuned_p_thld is None else float(self.tuned_p_thld)

    def model_input(self, image):
        """(224, 224) tensor -> the (1, 3, 224, 224) batch the encoder takes, in this scorer's memory layout."""
        import torch

        x = image.to(self.device).reshape(1, 1, *image.shape).expand(1, 3, -1, -1)
        return x.contiguous(memory_format=torch.channels_last if self.channels_last else torch.contiguous_format)

    def score_pairs(self, frame: DepthFrame, workspace_xy_m, grasps_uv_px) -> np.ndarray:
        import torch

        from policy.asp_model import grasp_features, observation_image

        image, crop = observation_image(frame, workspace_xy_m)
        with torch.inference_mode():
            logits = self.model.pair_logits(
                self.model_input(torch.from_numpy(image)),
                torch.from_numpy(grasp_features(crop, grasps_uv_px)).to(self.device),
            )
            return torch.sigmoid(logits).float().cpu().numpy()


class AspPolicy(Policy):
    """FGE candidates -> ASP score of every (grasp, action) pair -> Module III."""

    name = "asp"

    def __init__(
        self,
        scorer: AspScorer,
        fge: FgeParams,
        workspace_xy_m=None,
        p_thld: float = DEFAULT_P_THLD,
        tie_break: str = "fge",
    ):
        if not 0.0 <= p_thld <= 1.0:
            raise ValueError(f"p_thld must be in [0, 1], got {p_thld}")
        check_tie_break(tie_break)
        self.tie_break = tie_break
        self.scorer = scorer
        self.fge = fge
        self.workspace_xy_m = workspace_xy_m
        self.p_thld = p_thld

    def plan(self, frame: DepthFrame, reach: ReachCheck | None = None) -> Plan:
        grasps: tuple[GraspCandidate, ...] = tuple(detect_grasps_in(frame, self.fge, self.workspace_xy_m))
        scores = self.scorer.score_pairs(frame, self.workspace_xy_m, [(g.u_px, g.v_px) for g in grasps])
        fge = [g.score for g in grasps]
        choice = choose_pair(scores, fge, self.p_thld, self.tie_break)
        preference = ranked_pairs(scores, fge, self.p_thld, self.tie_break)  # its first pair is `choice`
        index, action, unreachable = first_reachable(((g, ACTIONS[a]) for g, a in preference), grasps, reach)
        reason = choice.reason
        if unreachable:
            reason = (
                f"ASP: {len(unreachable)} preferred pair(s) out of the arm's reach; next in Module III's "
                f"order: {action.name} at grasp #{index + 1} "
                f"(p={scores[index, ACTIONS.index(action)]:.2f}, FGE {fge[index]:.2f})"
            )
        return Plan(
            self.name, grasps, grasps[index], action, pair_scores=scores, reason=reason, unreachable=unreachable
        )
