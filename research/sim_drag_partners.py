"""Which harnesses does a pick drag out with it, and were they wound around the held one before it? (sim only)

    .venv/bin/python -m research.sim_drag_partners --seed 10 --trials 12 --actions dl tfs --workers 2 --out F.jsonl

On the piles of `benchmarks/sim_actions.py` (the same seeds give the same piles and grasps), it measures every
other harness's relation to the held one once the fingers have closed (|Gauss linking| of the two, and of
their main lines alone; their contacts; `hal.sim.entanglement`), runs each action to the end of its place
(judge "place", so the referee parks what came out) from the same state, and records which harnesses came out
with the held one. It prints, per action, how well each relation marks the harnesses that came out along (ROC
AUC over harness pairs) and what share of them touched or wound around the held one: whether a failure is a
tangle the camera could look for, or a harness swept along that had no hold on the target.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
from pathlib import Path

import numpy as np

from benchmarks.force_check_sim import failure_auc
from benchmarks.sim_actions import pile_seed
from cell.sim_protocol import grasp_pile, ready_pile, run_action
from hal.errors import HalError
from hal.sim import SimConfig
from hal.sim.held_features import forward_copy, linking_with_others

RELATIONS = ("linking", "contacts")
WOUND = 1.0  # |linking| above this: wound about the held one as a ring threaded on it is (a crossing: about 0.47)


def partner_relations(world) -> dict[int, dict]:
    """Each other in-bin harness's |linking| with the held one (all their lines, and the two main lines alone) and its
    contacts with it, now."""
    held = world.held_indices()[0]
    d = forward_copy(world)
    partners = world.contact_partners(held, d).tolist()
    linking = linking_with_others(world, d, held)
    main_lines = linking_with_others(world, d, held, main_lines_only=True)
    return {
        k: {"linking": round(linking[k], 4), "linking_main": round(main_lines[k], 4), "contacts": partners.count(k)}
        for k in linking
    }


def run_pile(config: SimConfig, n: int, trial: int, seed: int, actions) -> dict:
    pile = {"objects": n, "trial": trial, "pile_seed": pile_seed(seed, n, trial)}
    try:
        backend = ready_pile(config, n, pile["pile_seed"])
    except HalError as error:
        return {**pile, "skipped": f"the pile did not settle ({error})"}
    grasp = grasp_pile(backend, [], (), tuple(actions))
    if grasp is None:
        return {**pile, "skipped": "no grasp held one harness"}
    world = backend.world
    held = world.held_indices()[0]
    pile["partners"] = {str(k): v for k, v in partner_relations(world).items()}
    saved = backend.snapshot()
    pile["actions"] = {}
    for name in actions:
        backend.restore(saved)
        try:
            record = run_action(backend, grasp, name, judge="place")
        except HalError as error:
            pile["actions"][name] = {"outcome": "unjudged", "error": str(error)}
            continue
        came_out = sorted(k for k in world.parked if k != held)
        pile["actions"][name] = {"outcome": record["outcome"], "success": record["success"], "came_out": came_out}
    return pile


def _task(args) -> dict:
    return run_pile(*args)


def pairs(piles: list[dict], action: str) -> tuple[list[dict], list[bool]]:
    """Every (pile, other harness) pair of the piles where `action` was judged, and whether it came out."""
    rows, out = [], []
    for pile in piles:
        result = pile.get("actions", {}).get(action)
        if not result or "came_out" not in result:
            continue
        for k, relation in pile["partners"].items():
            rows.append(relation)
            out.append(int(k) in result["came_out"])
    return rows, out


def report(piles: list[dict], actions) -> None:
    judged = [p for p in piles if "partners" in p]
    print(f"{len(judged)} piles with a grasp of one harness ({len(piles) - len(judged)} skipped)")
    for action in actions:
        rows, out = pairs(judged, action)
        came = [r for r, o in zip(rows, out) if o]
        failures = sum(1 for p in judged if not p["actions"].get(action, {}).get("success", True))
        if not came:
            print(f"{action}: {failures} failures, no harness came out along")
            continue
        aucs = "  ".join(f"{name} AUC {failure_auc([r[name] for r in rows], out):.3f}" for name in RELATIONS)
        touched = sum(r["contacts"] > 0 for r in came)
        wound = sum(r["linking"] > WOUND for r in came)
        rest = [r for r, o in zip(rows, out) if not o]
        print(f"{action}: {failures} failed picks, {len(came)} harnesses came out along, of {len(rows)} pairs; {aucs}")
        print(
            f"  of those that came out: {touched} touched the held one ({100 * touched / len(came):.0f} %), "
            f"{wound} wound about it by more than {WOUND:g} ({100 * wound / len(came):.0f} %); of those left in: "
            f"{100 * np.mean([r['contacts'] > 0 for r in rest]):.0f} % touched, "
            f"{100 * np.mean([r['linking'] > WOUND for r in rest]):.0f} % wound"
        )
    print_pile_aucs(judged, actions)


def print_pile_aucs(piles: list[dict], actions) -> None:
    """Per pile, how well the held harness's largest and summed |linking| with the others mark a failed pick; with
    dl and tfs both run, also dl's failures on the piles where tfs worked (which a policy would want to foresee)."""

    def pile_value(pile, how):
        values = [r["linking"] for r in pile["partners"].values()]
        return how(values) if values else 0.0

    def outcome(pile, action):
        return pile["actions"].get(action, {}).get("success")

    questions = [(a, [p for p in piles if outcome(p, a) is not None], a) for a in actions]
    if {"dl", "tfs"} <= set(actions):
        tfs_worked = [p for p in piles if outcome(p, "tfs") and outcome(p, "dl") is not None]
        questions.append(("dl where tfs worked", tfs_worked, "dl"))
    for label, chosen, action in questions:
        failed = [not outcome(p, action) for p in chosen]
        aucs = [failure_auc([pile_value(p, how) for p in chosen], failed) for how in (max, sum)]
        shown = "  ".join(f"{name} {'-' if auc is None else f'{auc:.3f}'}" for name, auc in zip(("max", "sum"), aucs))
        print(f"pile AUC of the held harness's linking, {label} ({sum(failed)} failed of {len(chosen)}): {shown}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, nargs="+", default=[6, 10, 12, 18])
    parser.add_argument("--trials", type=int, default=12)
    parser.add_argument("--seed", type=int, default=10)
    parser.add_argument("--actions", nargs="+", default=["dl", "tfs"])
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--out", type=Path, help="write every pile's record to this JSON-lines file")
    parser.add_argument("--read", type=Path, nargs="+", help="only report on earlier --out files, pooled")
    args = parser.parse_args(argv)
    if args.read:
        report([json.loads(line) for path in args.read for line in path.read_text().splitlines()], args.actions)
        return 0
    jobs = [(SimConfig(), n, t, args.seed, tuple(args.actions)) for n in args.objects for t in range(args.trials)]
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        piles = []
        for pile in pool.imap(_task, jobs):
            piles.append(pile)
            if args.out:
                with open(args.out, "a") as f:
                    f.write(json.dumps(pile) + "\n")
    report(piles, args.actions)
    return 0


if __name__ == "__main__":
    sys.exit(main())
