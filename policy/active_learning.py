"""The paper's Algorithm 1: train on a seed set, then move logical samples from the pool and fine-tune.

Logical (section IV.B.4), with a_p = ActionGraspInference(o, g, M, tau) on the sample's own
observation and grasp (Module III on its 7 scores) and a the labelled action; tau is `p_thld` when
given, else the current model's own threshold tuned on fully labelled validation scenes
(policy.threshold; at 0.5 a model of the simulated cell, where most lifts work, predicts dl everywhere, so
every success is logical and no failure is, and the rounds teach it that dl always works):
    success-logical   S = 1 and A(a_p) <= A(a)   (the label was enough, possibly redundant)
    failure-logical   S = 0 and A(a_p) >  A(a)   (the label was too simple)

Each round visits the pool in a random order and moves logical samples until
floor(r N) + 1 have moved (Algorithm 1's `while i <= r N`, N = pool size at the start of the
round) or the pool has been visited once; then the model is fine-tuned on the grown training
data. Active learning stops when the pool is empty, a round moves nothing, `max_rounds` is
reached, or the validation loss has not improved for `round_patience` rounds. IM = the model
trained on the seed set; FM = the fine-tuned round with the lowest validation loss.

Seed set, "approximately optimal" made computable. The paper picked it by hand. Here:
1. neighbourhood of a sample = its clutter: the object count before the attempt, in buckets
   1-3, 4-6, ..., 16-18, 19+ (a bin of 6, 10, 12 or 18 passes through several as it empties);
2. the neighbourhood's optimal action a*(n) = Module III on the neighbourhood's success rate
   per action ((successes + 1) / (attempts + 2)): the lowest complexity reaching p_thld (or
   `seed_p_thld` when set: a higher bar makes a*(n) and so the initial model more cautious),
   else tfs;
3. a sample is approximately optimal when its label agrees with a*(n) in the logical sense
   above: S = 1 with A(a) >= A(a*(n)), or S = 0 with A(a) < A(a*(n));
4. actions balanced and the seed kept small: each action keeps at most
   min(median candidate count over actions, seed_fraction x N / 7) of its candidates, drawn at
   random (seeded); seed_fraction = 0.4 is the paper's share (282 of 722 samples).
A fully labelled sample (`cell datagen`: every action tried on the same pile and grasp) needs no
neighbourhood: in 3 its own a*(o) takes a*(n)'s place, the cheapest action that succeeded, or one
beyond tfs when none did (then its every failure is consistent). On such data a clutter bucket's a*
is wrong for most of its observations: where most lifts work it is dl and the seed holds no
failure; with a higher seed_p_thld it is tfs and the seed holds no success below tfs (the initial
model then scores everything below 0.5 and always chooses tfs, as the models trained before this
rule did).
Why this and not "low-complexity successes + high-complexity failures": that selection keeps
exactly the evidence against Table I's premise (success grows with complexity) and trains an
initial model that prefers dl. The rule above gives the initial model the clutter-level step
"simpler than a*(n) fails, a*(n) and above succeed", which rounds then refine per observation.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import torch

from core.actions import ACTIONS
from policy.asp_model import resolve_device, save_checkpoint
from policy.asp_policy import DEFAULT_P_THLD, predicted_action_index
from policy.threshold import is_full_label
from policy.training import (
    FitState,
    Fitter,
    Progress,
    TrainConfig,
    judging_p_thld,
    load_splits,
    load_state,
    new_model,
    predicted_actions,
    round_metrics,
    save_state,
    score_all_actions,
    stderr_progress,
    threshold_summary,
    write_report,
)

OBJECT_BUCKET_EDGES = (3, 6, 9, 12, 15, 18)  # bucket k holds counts in (edges[k-1], edges[k]]


# ---------------------------------------------------------------------------- pure rules


def is_success_logical(success: bool, label_action: int, predicted_action: int) -> bool:
    return bool(success) and ACTIONS[predicted_action].complexity <= ACTIONS[label_action].complexity


def is_failure_logical(success: bool, label_action: int, predicted_action: int) -> bool:
    return (not success) and ACTIONS[predicted_action].complexity > ACTIONS[label_action].complexity


def is_logical(success: bool, label_action: int, predicted_action: int) -> bool:
    return is_success_logical(success, label_action, predicted_action) or is_failure_logical(
        success, label_action, predicted_action
    )


def transfer_quota(pool_size: int, ratio: float) -> int:
    """How many samples a round moves at most: Algorithm 1 moves while i <= r N, i.e. floor(r N) + 1."""
    return min(pool_size, int(math.floor(ratio * pool_size + 1e-9)) + 1) if pool_size else 0


def select_transfers(
    pool_rows: list[int], predicted: dict[int, int], label_actions, successes, ratio: float, rng: np.random.Generator
) -> list[int]:
    """Rows of the pool to move this round, in the order visited (one random pass over the pool)."""
    quota = transfer_quota(len(pool_rows), ratio)
    moved: list[int] = []
    for row in rng.permutation(np.asarray(pool_rows, dtype=int)).tolist():
        if len(moved) >= quota:
            break
        if is_logical(bool(successes[row]), int(label_actions[row]), predicted[row]):
            moved.append(row)
    return moved


def neighbourhoods(objects) -> np.ndarray:
    """Clutter bucket per sample; unknown counts (None) share one bucket of their own (-1)."""
    return np.array(
        [-1 if n is None else int(np.searchsorted(OBJECT_BUCKET_EDGES, n, side="left")) for n in objects], dtype=int
    )


def neighbourhood_optimal_actions(label_actions, successes, hoods, p_thld: float = DEFAULT_P_THLD) -> dict[int, int]:
    """a*(n) per neighbourhood: Module III on its smoothed per-action success rates."""
    label_actions, successes, hoods = np.asarray(label_actions), np.asarray(successes, bool), np.asarray(hoods)
    optimal = {}
    for hood in np.unique(hoods):
        rows = hoods == hood
        rates = [
            (successes[rows & (label_actions == a)].sum() + 1) / ((rows & (label_actions == a)).sum() + 2)
            for a in range(len(ACTIONS))
        ]
        optimal[int(hood)] = predicted_action_index(rates, p_thld)
    return optimal


SEED_FRACTION = 0.4  # the paper's initial training data: 282 of its 722 samples


NO_ACTION_WORKS = max(a.complexity for a in ACTIONS) + 1  # a*(o) of a grasp that no action got out alone


def observation_optimal_complexity(full_label: dict | None) -> int | None:
    """A(a*(o)) of a fully labelled sample: its cheapest action that succeeded (NO_ACTION_WORKS if none);
    None for a sample that tried one action."""
    if not is_full_label(full_label):
        return None
    won = [a.complexity for a in ACTIONS if full_label[a.name]]
    return min(won) if won else NO_ACTION_WORKS


def select_seed(
    label_actions,
    successes,
    objects,
    p_thld: float = DEFAULT_P_THLD,
    seed: int = 0,
    seed_fraction: float = SEED_FRACTION,
    full_labels=None,
) -> tuple[list[int], dict]:
    """Rows of the seed set (sorted) and how they were chosen (see the module docstring)."""
    label_actions = np.asarray(label_actions, dtype=int)
    successes = np.asarray(successes, dtype=bool)
    hoods = neighbourhoods(objects)
    optimal = neighbourhood_optimal_actions(label_actions, successes, hoods, p_thld)
    own = [observation_optimal_complexity(f) for f in (full_labels or [None] * len(label_actions))]
    target = np.array([ACTIONS[optimal[h]].complexity if o is None else o for h, o in zip(hoods, own)])
    complexity = np.array([ACTIONS[a].complexity for a in label_actions])
    candidate = np.where(successes, complexity >= target, complexity < target)
    counts = [int((candidate & (label_actions == a)).sum()) for a in range(len(ACTIONS))]
    quota = min(int(np.median(counts)), int(seed_fraction * len(label_actions) / len(ACTIONS)))
    rng = np.random.default_rng(seed)
    chosen: list[int] = []
    for a in range(len(ACTIONS)):
        rows = np.flatnonzero(candidate & (label_actions == a))
        if len(rows) > quota:
            rows = rng.choice(rows, size=quota, replace=False)
        chosen.extend(int(r) for r in rows)
    info = {
        "neighbourhood_optimal": {str(h): ACTIONS[a].name for h, a in optimal.items()},
        "observation_optimal_samples": sum(o is not None for o in own),
        "candidates_per_action": dict(zip([a.name for a in ACTIONS], counts)),
        "quota_per_action": quota,
    }
    return sorted(chosen), info


# ---------------------------------------------------------------------------- the training loop


def train_active_learning(
    data_dir: str | Path | list[str | Path],
    out_dir: str | Path,
    config: TrainConfig = TrainConfig(),
    resume: bool = False,
    progress: Progress = stderr_progress,
) -> list[dict]:
    """Algorithm 1; writes im.pt, round_K.pt, fm.pt, report.md, rounds.json, learning_curve.png."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    device = resolve_device(config.device)
    dataset, data, validation = load_splits(data_dir, config, progress)
    model = new_model(config, device)
    labels_action, labels_success = data.actions.numpy(), data.labels.numpy() >= 0.5

    if resume:
        s = load_state(out_dir, "active", config)
        model.load_state_dict(s["model"])
        index = {sample_id: i for i, sample_id in enumerate(data.ids)}
        try:
            train_rows = [index[i] for i in s["train_ids"]]
            pool_rows = [index[i] for i in s["pool_ids"]]
        except KeyError as missing:
            raise ValueError(f"--resume: sample {missing} of the saved state is not in {dataset.name}") from None
        history, rows, round_index = s["history"], s["rows"], s["round"]
        fit_state = None
        if s["fit"]:
            budget = config.epochs if round_index == 0 else config.fine_tune_epochs
            fit_state = FitState.from_state(s["fit"]).extended_to(budget, config.patience)
        best = s["best"]
        progress(f"resuming active learning in round {round_index} ({len(train_rows)} training, {len(pool_rows)} pool)")
    else:
        seed_p_thld = next(p for p in (config.seed_p_thld, config.p_thld, DEFAULT_P_THLD) if p is not None)
        train_rows, seed_info = select_seed(
            labels_action, labels_success, data.objects, seed_p_thld, config.seed, full_labels=data.full_labels
        )
        chosen = set(train_rows)
        pool_rows = [i for i in range(len(data)) if i not in chosen]
        progress(
            f"seed set: {len(train_rows)} samples (optimal action per clutter bucket "
            f"{seed_info['neighbourhood_optimal']}, per observation for "
            f"{seed_info['observation_optimal_samples']} fully labelled samples; "
            f"{seed_info['quota_per_action']} per action at most); pool {len(pool_rows)}"
        )
        history, rows, round_index = [], [], 0
        fit_state = FitState("IM", config.epochs, config.learning_rate)
        best = {"round": None, "val_loss": math.inf, "stale_rounds": 0}

    def persist(fs: FitState | None) -> None:
        save_state(
            out_dir,
            {
                "kind": "active",
                "config": config.as_dict(),
                "model": model.state_dict(),
                "train_ids": [data.ids[i] for i in train_rows],
                "pool_ids": [data.ids[i] for i in pool_rows],
                "history": history,
                "rows": rows,
                "round": round_index,
                "fit": fs.as_state() if fs else None,
                "best": best,
            },
        )

    fitter = Fitter(model, config, device, history, progress, persist)
    while True:
        if fit_state is None:  # start a new round: query the pool with the current model, move logical samples
            if not pool_rows:
                progress("active learning stops: the data pool is empty")
                break
            if round_index >= config.max_rounds:
                progress(f"active learning stops: {config.max_rounds} fine-tuning rounds done")
                break
            started = time.monotonic()
            pool = data.subset(pool_rows)
            # A(pred) at the threshold the current model is judged at (its tuned one unless p_thld is given)
            tau = judging_p_thld(config.p_thld, rows[-1])
            predicted = dict(zip(pool_rows, predicted_actions(score_all_actions(model, pool, device), tau)))
            rng = np.random.default_rng(config.seed * 7919 + round_index + 1)
            moved = select_transfers(pool_rows, predicted, labels_action, labels_success, config.transfer_ratio, rng)
            if not moved:
                progress("active learning stops: no logical sample left in the pool")
                break
            moved_set = set(moved)
            train_rows = train_rows + moved
            pool_rows = [r for r in pool_rows if r not in moved_set]
            round_index += 1
            n_success = int(sum(labels_success[r] for r in moved))
            progress(
                f"round {round_index}: moved {len(moved)} logical samples ({n_success} success-, "
                f"{len(moved) - n_success} failure-logical) of {len(pool_rows) + len(moved)} "
                f"(quota {transfer_quota(len(pool_rows) + len(moved), config.transfer_ratio)}) in "
                f"{time.monotonic() - started:.0f} s"
            )
            fit_state = FitState(f"round {round_index}", config.fine_tune_epochs, config.fine_tune_learning_rate)
            persist(fit_state)
        fit_state = fitter.fit(data.subset(train_rows), validation, fit_state, round_index)
        name = "IM" if round_index == 0 else f"round {round_index}"
        row = round_metrics(
            model, name, round_index, data.subset(train_rows), validation, data.subset(pool_rows), device, config.p_thld
        )
        rows.append(row)
        path = save_checkpoint(out_dir / f"round_{round_index}.pt", model, metrics=row, train_config=config.as_dict())
        if round_index == 0:
            save_checkpoint(out_dir / "im.pt", model, metrics=row, train_config=config.as_dict())
        else:
            if row["val_loss"] < best["val_loss"] - 1e-4:
                best = {"round": round_index, "val_loss": row["val_loss"], "stale_rounds": 0}
            else:
                best = {**best, "stale_rounds": best["stale_rounds"] + 1}
        progress(
            f"{name}: {len(train_rows)} training, {len(pool_rows)} pool, val acc {row['val_accuracy']:.1%}, "
            f"val loss {row['val_loss']:.4f}, logical S {row['validation_logical']['success_logical']:.1%} "
            f"F {row['validation_logical']['failure_logical']:.1%}{threshold_summary(row)}; wrote {path.name}"
        )
        fit_state = None
        persist(None)
        if round_index > 0 and best["stale_rounds"] >= config.round_patience:
            progress(f"active learning stops early: validation loss not better for {config.round_patience} rounds")
            break

    final_round = best["round"] if best["round"] is not None else 0
    final = torch.load(out_dir / f"round_{final_round}.pt", map_location="cpu", weights_only=True)
    (out_dir / "fm.pt").write_bytes((out_dir / f"round_{final_round}.pt").read_bytes())
    for row in rows:
        if row["round"] == final_round and final_round > 0:
            row["model"] = f"FM (round {final_round})"
    progress(f"FM = round {final_round} (val loss {final['metrics']['val_loss']:.4f}); wrote {out_dir / 'fm.pt'}")
    write_report(out_dir, rows, history, config, title="ASP, active learning (Algorithm 1)")
    return rows
