"""Offline: among the labelled grasps of one held-out pile, does a model pick one whose action works?

    .venv/bin/python -m research.offline_grasp_choice --data DATA [--model NAME=PATH ...] [--action dl]
        [--validation-fraction 0.2]

`cell datagen --contrast-grasps K` tries an action (default dl) from several grasps of the same settled pile,
each from the same saved state, so the outcome at every one of them is known. On the validation side of
`split_by_scene` (piles `cell train` never fitted), for every pile with two or more such grasps, each chooser
takes one grasp and scores the action's outcome there:

- fge: the best FGE score (what the DL baseline grasps);
- highest: the grasp pixel that lies highest in the depth image (median of a 5x5 window);
- mean: the expected success of a grasp drawn at random among the labelled ones;
- oracle: success wherever any labelled grasp succeeded;
- each model: the grasp its score for the action ranks first.

Printed also, per model, the ROC AUC of its score for the action over all held-out grasps (0.5: no skill)
and within piles (the share of a pile's (success, failure) grasp pairs it orders right).
"""

from __future__ import annotations

import argparse

import numpy as np

from core.actions import ACTION_NAMES
from policy.dataset import Dataset, split_by_scene

WINDOW_PX = 2  # the highest chooser's median window: (2 * 2 + 1) px square


def labelled_piles(data: Dataset, action: str, validation_fraction: float) -> dict[str, list]:
    """Held-out scene id -> its records of `action` at distinct grasps, for piles with two or more of them."""
    _, held_out = split_by_scene(data.records, validation_fraction)
    piles: dict[str, dict] = {}
    for record in held_out:
        if record.action == action:
            piles.setdefault(record.scene_id, {})[(record.grasp.u_px, record.grasp.v_px)] = record
    return {scene: list(rows.values()) for scene, rows in sorted(piles.items()) if len(rows) >= 2}


def grasp_height_m(heights, record) -> float:
    """Median height (cell frame) of the window around the record's grasp pixel in a `heights_cell()` map."""
    u, v = int(round(record.grasp.u_px)), int(round(record.grasp.v_px))
    window = heights[max(0, v - WINDOW_PX) : v + WINDOW_PX + 1, max(0, u - WINDOW_PX) : u + WINDOW_PX + 1]
    return float(np.nanmedian(window)) if np.isfinite(window).any() else float("-inf")


def roc_auc(scores, labels) -> float:
    """P(score of a success > score of a failure), ties half; NaN without both classes: all grasps as one pile."""
    return within_pile_pairs([scores], [labels])[0]


def within_pile_pairs(piles_scores, piles_labels) -> tuple[float, int]:
    """(share of within-pile (success, failure) pairs ordered right, ties half; number of such pairs)."""
    right = pairs = 0.0
    for scores, labels in zip(piles_scores, piles_labels):
        scores, labels = np.asarray(scores, float), np.asarray(labels, bool)
        diff = scores[labels][:, None] - scores[~labels][None, :]
        right += (diff > 0).sum() + 0.5 * (diff == 0).sum()
        pairs += diff.size
    return (right / pairs if pairs else float("nan")), int(pairs)


def chosen_success(piles_scores, piles_labels) -> float:
    """Success rate when each pile's grasp with the highest score is taken (the first of equal maxima)."""
    return float(np.mean([labels[int(np.argmax(scores))] for scores, labels in zip(piles_scores, piles_labels)]))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, help="a `cell datagen --contrast-grasps K` data set folder")
    parser.add_argument("--model", nargs="*", default=[], metavar="NAME=PATH", help="checkpoints to compare")
    parser.add_argument("--action", default="dl", choices=list(ACTION_NAMES))
    parser.add_argument("--validation-fraction", type=float, default=0.2)
    args = parser.parse_args(argv)
    data = Dataset(args.data)
    piles = labelled_piles(data, args.action, args.validation_fraction)
    if not piles:
        raise SystemExit(
            f"{args.data}: no held-out pile has {args.action} at two or more grasps "
            "(made with `cell datagen --contrast-grasps K`?)"
        )
    labels = [[bool(r.success) for r in rows] for rows in piles.values()]
    grasps = sum(len(x) for x in labels)
    print(
        f"{len(piles)} held-out piles with {args.action} at 2+ grasps ({grasps} grasps, "
        f"{sum(map(sum, labels))} successes) in {args.data}"
    )
    frames = {scene: data.frame(rows[0]) for scene, rows in piles.items()}
    choosers = {
        "fge": [[r.grasp.fge_score for r in rows] for rows in piles.values()],
        "highest": [
            [grasp_height_m(heights, r) for r in rows]
            for heights, rows in ((frames[s].heights_cell(), rows) for s, rows in piles.items())
        ],
    }
    for spec in args.model:
        name, _, path = spec.partition("=")
        if not path:
            raise SystemExit(f"--model {spec}: give NAME=PATH")
        from policy.asp_policy import AspScorer

        scorer = AspScorer.from_checkpoint(path, device="cpu")
        column = ACTION_NAMES.index(args.action)
        choosers[name] = [
            list(
                scorer.score_pairs(frames[s], rows[0].workspace_xy_m, [(r.grasp.u_px, r.grasp.v_px) for r in rows])[
                    :, column
                ]
            )
            for s, rows in piles.items()
        ]
    print(f"{'chooser':<16} {args.action + ' success':>12} {'AUC':>6} {'within-pile':>12}")
    print(f"{'mean':<16} {100 * np.mean([np.mean(x) for x in labels]):11.1f} %")
    print(f"{'oracle':<16} {100 * np.mean([any(x) for x in labels]):11.1f} %")
    for name, scores in choosers.items():
        flat_s, flat_l = sum(scores, []), sum(labels, [])
        share, pairs = within_pile_pairs(scores, labels)
        print(
            f"{name:<16} {100 * chosen_success(scores, labels):11.1f} % {roc_auc(flat_s, flat_l):6.2f} "
            f"{share:6.2f} of {pairs}"
        )


if __name__ == "__main__":
    main()
