"""Is a sim action's outcome a property of the pile and the grasp, or chaos? The check a learnable label needs.

    .venv/bin/python -m research.sim_label_repeatability [--piles 24] [--objects 10] [--seed 700000]
        [--shift-mm 2] [--actions dl tfs] [--out piles.jsonl]

For every pile: settle, one capture, the best FGE grasp. From the same pre-grasp state, the gripper closes
at that grasp and at four grasps shifted by `--shift-mm` along +x, -x, +y and -y. A shift of 2 mm is about
2 px in the camera, below what an image model can resolve. Each of `--actions` then runs from each grasp
that held exactly one harness. The script prints, per action, how often a shifted grasp gave the nominal
grasp's outcome, beside the agreement that chance would give at the same success rate.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from cell.sim_protocol import capture_grasps, close_on, ready_pile, run_actions
from core.actions import ACTION_NAMES
from hal import primitives
from hal.errors import HalError
from hal.sim import SimConfig
from policy.plan import NoGraspFound


def shifts_m(shift_m: float) -> list[tuple[float, float]]:
    return [(0.0, 0.0), (shift_m, 0.0), (-shift_m, 0.0), (0.0, shift_m), (0.0, -shift_m)]


def settled_pile(seed: int, objects: int):
    """A fresh settled pile (connected, the wrist biased) and its FGE grasps, best first; raises NoGraspFound."""
    backend = ready_pile(SimConfig(), objects, seed)
    _, grasps = capture_grasps(backend)
    return backend, grasps


def run_and_keep(run_pile, seeds, out: Path | None) -> list[dict]:
    """`run_pile(seed)` for every seed, each pile printed and appended to `out` (JSON lines) as it ends."""
    piles = []
    for seed in seeds:
        pile = run_pile(seed)
        piles.append(pile)
        print(json.dumps(pile), flush=True)
        if out:
            with out.open("a") as f:
                f.write(json.dumps(pile) + "\n")
    return piles


def run_pile(seed: int, objects: int, shift_m: float, actions: list[str]) -> dict:
    """Outcomes per grasp (nominal first): a list of 0/1 per action, None where the grasp did not hold one
    harness, the error where the physics diverged."""
    try:
        backend, grasps = settled_pile(seed, objects)
    except NoGraspFound as error:
        return {"seed": seed, "objects": objects, "skipped": str(error)}
    start = backend.snapshot()
    outcomes = []
    for dx, dy in shifts_m(shift_m):
        grasp = dataclasses.replace(grasps[0], x_m=grasps[0].x_m + dx, y_m=grasps[0].y_m + dy)
        backend.restore(start)
        try:
            if close_on(backend, grasp) != 1:
                outcomes.append(None)
                continue
            records = run_actions(backend, primitives.pose_of(grasp), names=actions, judge="settled")
            outcomes.append([int(r["success"]) for r in records])
        except HalError as error:
            outcomes.append(str(error))
    return {"seed": seed, "objects": objects, "outcomes": outcomes}


def agreement(piles: list[dict], actions: list[str]) -> list[dict]:
    """Per action: agreeing / compared shifted grasps, and what chance gives at the same success rate."""
    rows = []
    for k, action in enumerate(actions):
        agree = compared = wins = tried = 0
        for pile in piles:
            runs = [o for o in pile.get("outcomes", []) if isinstance(o, list)]
            nominal = pile.get("outcomes", [None])[0]
            wins += sum(o[k] for o in runs)
            tried += len(runs)
            if not isinstance(nominal, list):
                continue
            for other in pile["outcomes"][1:]:
                if isinstance(other, list):
                    compared += 1
                    agree += other[k] == nominal[k]
        p = wins / tried if tried else 0.0
        rows.append(
            {
                "action": action,
                "agree": agree,
                "compared": compared,
                "success_rate": p,
                "chance_agreement": p * p + (1 - p) * (1 - p),
            }
        )
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--piles", type=int, default=24)
    parser.add_argument("--objects", type=int, default=10)
    parser.add_argument("--seed", type=int, default=700000, help="seed of the first pile (then +1 each)")
    parser.add_argument("--shift-mm", type=float, default=2.0)
    parser.add_argument("--actions", nargs="+", default=["dl", "tfs"], choices=ACTION_NAMES)
    parser.add_argument("--out", type=Path, help="keep every pile's outcomes here (JSON lines)")
    args = parser.parse_args(argv)
    if args.piles < 1 or args.objects < 1 or args.shift_mm <= 0:
        parser.error("--piles and --objects must be >= 1 and --shift-mm > 0")
    piles = run_and_keep(
        lambda seed: run_pile(seed, args.objects, args.shift_mm / 1000.0, args.actions),
        range(args.seed, args.seed + args.piles),
        args.out,
    )
    print(f"\n{args.piles} piles of {args.objects}, grasps shifted by {args.shift_mm:g} mm:")
    for row in agreement(piles, args.actions):
        share = row["agree"] / row["compared"] if row["compared"] else float("nan")
        print(
            f"  {row['action']:4s} same outcome as the nominal grasp {row['agree']}/{row['compared']} "
            f"({share:.0%}); chance at its success rate {row['success_rate']:.0%}: {row['chance_agreement']:.0%}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
