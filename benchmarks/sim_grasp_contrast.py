"""Within one pile, do the FGE grasps differ in outcome, and does the grasp's height tell which succeed?

    .venv/bin/python benchmarks/sim_grasp_contrast.py [--piles 12] [--objects 10] [--seed 910000]
        [--grasps 6] [--actions dl tfs] [--out piles.jsonl]

`cell datagen` labels one grasp per pile (the best FGE grasp that holds one harness), so its data only
contrasts piles. This asks whether grasps contrast within a pile. For every pile: settle, one capture,
then from the same pre-grasp state the gripper closes on each of the top `--grasps` FGE candidates, and
`--actions` run from every grasp that holds exactly one harness. Printed per action: the success rate,
how many piles have both outcomes among their grasps, and, over the pairs of grasps of one pile with
different outcomes, how often the higher grasp (tip height z) is the success (half would be no signal).

Measured on mujoco 4.2.0 with the defaults (`benchmarks/results/grasp_contrast_weld.jsonl`): dl succeeded
in 45 of 64 grasps, 11 of 12 piles had both outcomes, and the higher grasp was the success in 37 of 58 pairs
(64 %); tfs in 58 of 64 grasps, 4 piles with both, the higher grasp in 12 of 22 pairs (55 %).
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sim_label_repeatability import run_and_keep, settled_pile

from cell.sim_protocol import close_on, run_actions
from core.actions import ACTION_NAMES
from hal import primitives
from hal.errors import HalError
from policy.plan import NoGraspFound


def run_pile(seed: int, objects: int, n_grasps: int, actions: list[str]) -> dict:
    """One row per tried grasp (FGE order): its rank k, harnesses held, and for a single-harness grasp its
    height z_m, FGE score and 0/1 per action (or the error where the physics diverged)."""
    try:
        backend, grasps = settled_pile(seed, objects)
    except NoGraspFound as error:
        return {"seed": seed, "objects": objects, "skipped": str(error)}
    start = backend.snapshot()
    rows = []
    for k, grasp in enumerate(grasps[:n_grasps]):
        backend.restore(start)
        row = {"k": k}
        try:
            row["held"] = close_on(backend, grasp)
            if row["held"] == 1:
                records = run_actions(backend, primitives.pose_of(grasp), names=actions, judge="settled")
                row.update(z_m=grasp.z_m, score=grasp.score, outcomes=[int(r["success"]) for r in records])
        except HalError as error:
            row["error"] = str(error)
        rows.append(row)
    return {"seed": seed, "objects": objects, "rows": rows}


def contrast(piles: list[dict], actions: list[str]) -> list[dict]:
    """Per action: successes / grasps, piles with both outcomes / piles with two or more grasps, and the
    within-pile pairs of different outcome (and different height) in which the higher grasp succeeded."""
    summary = []
    for a, action in enumerate(actions):
        wins = tried = mixed = compared_piles = pairs = higher_wins = 0
        for pile in piles:
            rows = [r for r in pile.get("rows", []) if "outcomes" in r]
            wins += sum(r["outcomes"][a] for r in rows)
            tried += len(rows)
            if len(rows) < 2:
                continue
            compared_piles += 1
            mixed += len({r["outcomes"][a] for r in rows}) > 1
            for one, other in itertools.combinations(rows, 2):
                if one["outcomes"][a] != other["outcomes"][a] and one["z_m"] != other["z_m"]:
                    pairs += 1
                    higher = one if one["z_m"] > other["z_m"] else other
                    higher_wins += higher["outcomes"][a]
        summary.append(
            {
                "action": action,
                "wins": wins,
                "tried": tried,
                "mixed": mixed,
                "piles": compared_piles,
                "pairs": pairs,
                "higher_wins": higher_wins,
            }
        )
    return summary


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--piles", type=int, default=12)
    parser.add_argument("--objects", type=int, default=10)
    parser.add_argument("--seed", type=int, default=910000, help="seed of the first pile (then +1 each)")
    parser.add_argument("--grasps", type=int, default=6, help="FGE candidates tried per pile, best first")
    parser.add_argument("--actions", nargs="+", default=["dl", "tfs"], choices=ACTION_NAMES)
    parser.add_argument("--out", type=Path, help="keep every pile's rows here (JSON lines)")
    args = parser.parse_args(argv)
    if args.piles < 1 or args.objects < 1 or args.grasps < 2:
        parser.error("--piles and --objects must be >= 1 and --grasps >= 2")
    piles = run_and_keep(
        lambda seed: run_pile(seed, args.objects, args.grasps, args.actions),
        range(args.seed, args.seed + args.piles),
        args.out,
    )
    print(f"\n{args.piles} piles of {args.objects}, top {args.grasps} FGE grasps each:")
    for row in contrast(piles, args.actions):
        share = row["higher_wins"] / row["pairs"] if row["pairs"] else float("nan")
        print(
            f"  {row['action']:4s} {row['wins']}/{row['tried']} grasps succeeded; {row['mixed']}/{row['piles']} "
            f"piles had both outcomes; the higher grasp succeeded in {row['higher_wins']}/{row['pairs']} "
            f"pairs of different outcome ({share:.0%}; 50 % is no signal)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
