"""Module III offline on fully labelled sim scenes: what each model would choose, and whether it would have worked.

    .venv/bin/python benchmarks/offline_policy.py --data DATA [--model NAME=PATH ...] [--p-thld 0.5 ...]
        [--validation-fraction 0.2]

Every `cell datagen` scene tried all seven actions on one grasp from one saved physics state, so the outcome
of any action a policy picks for that grasp is known. The scenes scored are the validation side of
`split_by_scene` (the split `cell train` uses: the fit never trained on them, though it stopped on their loss).
Each model scores the scene's grasp for all seven actions and Module III picks the cheapest action whose score
passes p_thld (tfs if none does). Beside the models: always dl, always tfs, and the oracle (the cheapest action
that succeeds). Prints success rate and mean action complexity A per row, for every threshold of the grid.

A checkpoint's tuned threshold (`cell train`, policy/threshold.py) was chosen on the scenes `cell train` held out;
on those its row is the best case, and fresh bins (`cell bench`) are the test. For each model the threshold the same
rule picks on the scenes scored here is printed too; `--save-retuned PATH` (one model) writes a copy of the checkpoint
that records that pick as its threshold, for scenes the model never saw that outnumber the ones it was tuned on.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from policy.asp_model import save_with_threshold
from policy.asp_policy import AspScorer
from policy.dataset import Dataset, split_by_scene
from policy.threshold import (
    THRESHOLD_GRID,
    format_figures,
    full_label_matrix,
    is_full_label,
    reference_figures,
    threshold_figures,
    threshold_record,
)


def labelled_scenes(data: Dataset, validation_fraction: float) -> tuple[list, np.ndarray]:
    """(one record per held-out scene that tried every action, those scenes' outcomes (S, 7))."""
    _, held_out = split_by_scene(data.records, validation_fraction)
    scenes = {}
    for record in held_out:
        if is_full_label(record.extra.get("successes")):
            scenes.setdefault(record.scene_id, record)
    records = [scenes[k] for k in sorted(scenes)]
    return records, full_label_matrix([r.extra["successes"] for r in records])


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--data",
        required=True,
        nargs="+",
        metavar="DIR",
        help="`cell datagen` data set folder(s); several are scored as one",
    )
    parser.add_argument("--model", nargs="*", default=[], metavar="NAME=PATH", help="checkpoints to compare")
    parser.add_argument(
        "--p-thld",
        type=float,
        nargs="+",
        help="thresholds to try (default: policy.threshold's "
        "grid); each model's own tuned threshold, if it records one, is marked",
    )
    parser.add_argument("--validation-fraction", type=float, default=0.2)
    parser.add_argument(
        "--save-retuned",
        metavar="PATH",
        help="with one --model: write a copy of it whose recorded "
        "p_thld is the one the rule picks on the scenes scored here",
    )
    args = parser.parse_args(argv)
    if args.save_retuned and len(args.model) != 1:
        raise SystemExit(f"--save-retuned needs exactly one --model, got {len(args.model)}")
    data = Dataset.merged(args.data)
    records, outcomes = labelled_scenes(data, args.validation_fraction)
    if not records:
        raise SystemExit(f"{data.name}: no held-out scene has all seven actions' outcomes (a `cell datagen` set?)")
    print(f"{len(records)} held-out fully labelled scenes of {len(data.scenes())} in {data.name}")
    for reference in reference_figures(outcomes):
        print(format_figures(reference))
    for spec in args.model:
        name, _, path = spec.partition("=")
        if not path:
            raise SystemExit(f"--model {spec}: give NAME=PATH")
        scorer = AspScorer.from_checkpoint(path, device="cpu")
        scores = np.array(
            [scorer.score_pairs(data.frame(r), r.workspace_xy_m, [(r.grasp.u_px, r.grasp.v_px)])[0] for r in records]
        )
        grid = args.p_thld or THRESHOLD_GRID
        for p_thld, row in zip(grid, threshold_figures(scores, outcomes, grid)):
            mark = "  <- its tuned p_thld" if scorer.tuned_p_thld == p_thld else ""
            print(format_figures(dataclasses.replace(row, name=f"{name} p_thld {p_thld:g}")) + mark)
        if scorer.tuned_p_thld is not None and scorer.tuned_p_thld not in grid:
            chosen = threshold_figures(scores, outcomes, [scorer.tuned_p_thld])[0]
            print(format_figures(dataclasses.replace(chosen, name=f"{name} tuned {scorer.tuned_p_thld:g}")))
        record = threshold_record(scores, outcomes, data=data.name, validation_fraction=args.validation_fraction)
        print(
            f"{name}: the rule (policy.threshold) picks p_thld {record['p_thld']:g} on these {len(records)} scenes "
            f"(recorded: {scorer.tuned_p_thld})"
        )
        if args.save_retuned:
            print(f"wrote {save_with_threshold(path, args.save_retuned, record)}")


if __name__ == "__main__":
    main()
