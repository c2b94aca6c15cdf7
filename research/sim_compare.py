"""Two `sim_actions.py --out` files compared on the piles they share (same pile seed, objects, trial).

    .venv/bin/python -m research.sim_compare FIRST.jsonl SECOND.jsonl

Piles of one seed are the same physical piles in both runs when the second run changes nothing the bin is filled
under (a `--set` of a motion-time field, `--avoid-grasps-on`). Per action it prints both success rates over
the shared piles and how many piles only the first, or only the second, run won: outcomes of one pile move
together across actions, so these discordant counts tell two settings apart where 24 unpaired piles cannot.
"""

from __future__ import annotations

import json
from pathlib import Path

from cell.sim_protocol import UNJUDGED_OUTCOMES
from core.actions import ACTION_NAMES
from research.common import two_runs


def load_outcomes(path: Path) -> dict[tuple[int, int, int], dict[str, bool]]:
    """(pile seed, objects, trial) -> action -> success, for the piles that had a grasp; an action that was
    not judged (the physics diverged, the arm could not plan it) is left out of its pile."""
    piles = {}
    for line in path.read_text().splitlines():
        pile = json.loads(line)
        if "skipped" not in pile:
            key = (pile["pile_seed"], pile["objects"], pile["trial"])
            piles[key] = {
                r["action"]: bool(r["success"]) for r in pile["records"] if r.get("outcome") not in UNJUDGED_OUTCOMES
            }
    return piles


def compare(first: dict, second: dict) -> str:
    shared = sorted(set(first) & set(second))
    if not shared:
        raise SystemExit("the two runs share no pile (same --seed, objects and trial): nothing to compare")
    lines = [
        f"{len(shared)} piles in both runs",
        f"{'action':>6} {'first':>6} {'second':>6} {'first only':>11} {'second only':>12}",
    ]
    for a in ACTION_NAMES:
        judged = [k for k in shared if a in first[k] and a in second[k]]
        if not judged:
            continue
        wins = [sum(run[k][a] for k in judged) for run in (first, second)]
        only_first = sum(first[k][a] and not second[k][a] for k in judged)
        only_second = sum(second[k][a] and not first[k][a] for k in judged)
        fewer = f"  (on {len(judged)} piles: not judged in one run on the others)" if len(judged) < len(shared) else ""
        lines.append(
            f"{a:>6} {100 * wins[0] / len(judged):5.0f}% {100 * wins[1] / len(judged):5.0f}% "
            f"{only_first:>11} {only_second:>12}{fewer}"
        )
    return "\n".join(lines)


def main(argv=None) -> None:
    first, second = two_runs(__doc__, argv, "a `benchmarks/sim_actions.py --out` file")
    print(compare(load_outcomes(first), load_outcomes(second)))


if __name__ == "__main__":
    main()
