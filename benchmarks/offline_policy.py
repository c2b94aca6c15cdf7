"""Module III offline on fully labelled sim scenes: what each model would choose, and whether it would have worked.

    .venv/bin/python benchmarks/offline_policy.py --data DATA [--model NAME=PATH ...] [--p-thld 0.5 ...]
        [--validation-fraction 0.2]

Every `cell datagen` scene tried all seven actions on one grasp from one saved physics state, so the outcome
of any action a policy picks for that grasp is known. The scenes scored are the validation side of
`split_by_scene` (the split `cell train` uses: the fit never trained on them, though it stopped on their loss).
Each model scores the scene's grasp for all seven actions and Module III picks the cheapest action whose score
passes p_thld (tfs if none does). Beside the models: always dl, always tfs, and the oracle (the cheapest action
that succeeds). Prints success rate and mean action complexity A per row.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from policy.actions import ACTION_NAMES, MOST_COMPLEX, action_by_name  # noqa: E402
from policy.asp_policy import AspScorer, predicted_action_index  # noqa: E402
from policy.dataset import Dataset, split_by_scene  # noqa: E402


def labelled_scenes(data: Dataset, validation_fraction: float) -> list:
    """One (record, {action: success}) per held-out scene that tried every action."""
    _, held_out = split_by_scene(data.records, validation_fraction)
    scenes = {}
    for record in held_out:
        successes = record.extra.get("successes")
        if successes and set(successes) == set(ACTION_NAMES):
            scenes.setdefault(record.scene_id, (record, {a: bool(s) for a, s in successes.items()}))
    return [scenes[k] for k in sorted(scenes)]


def row(name: str, chosen: list[str], labels: list[dict]) -> str:
    wins = sum(label[a] for a, label in zip(chosen, labels))
    complexity = np.mean([action_by_name(a).complexity for a in chosen])
    counts = ", ".join(f"{a} {chosen.count(a)}" for a in ACTION_NAMES if chosen.count(a))
    return f"{name:<22} {100 * wins / len(labels):5.1f} % ({wins}/{len(labels)})  A {complexity:.2f}  chose: {counts}"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, help="a `cell datagen` data set folder")
    parser.add_argument("--model", nargs="*", default=[], metavar="NAME=PATH", help="checkpoints to compare")
    parser.add_argument("--p-thld", type=float, nargs="+", default=[0.5])
    parser.add_argument("--validation-fraction", type=float, default=0.2)
    args = parser.parse_args(argv)
    data = Dataset(args.data)
    scenes = labelled_scenes(data, args.validation_fraction)
    if not scenes:
        raise SystemExit(f"{args.data}: no held-out scene has all seven actions' outcomes (a `cell datagen` set?)")
    labels = [label for _, label in scenes]
    print(f"{len(scenes)} held-out fully labelled scenes of {len(data.scenes())} in {args.data}")
    print(row("always dl", ["dl"] * len(scenes), labels))
    print(row("always tfs", [MOST_COMPLEX.name] * len(scenes), labels))
    oracle = [next((a for a in ACTION_NAMES if label[a]), MOST_COMPLEX.name) for label in labels]
    print(row("oracle (cheapest win)", oracle, labels))
    for spec in args.model:
        name, _, path = spec.partition("=")
        if not path:
            raise SystemExit(f"--model {spec}: give NAME=PATH")
        scorer = AspScorer.from_checkpoint(path, device="cpu")
        scores = np.array([scorer.score_pairs(data.frame(r), r.workspace_xy_m, [(r.grasp.u_px, r.grasp.v_px)])[0]
                           for r, _ in scenes])
        for p_thld in args.p_thld:
            chosen = [ACTION_NAMES[predicted_action_index(s, p_thld)] for s in scores]
            print(row(f"{name} p_thld {p_thld:g}", chosen, labels))


if __name__ == "__main__":
    main()
