"""The paper's baselines on the fake cell, side by side: consecutive picking, several seeds.

    .venv/bin/python benchmarks/baselines.py [--objects 5 10 15] [--seeds 5] [--policies dl rand tfs]

Prints a markdown table in the layout of the paper's Table V (success rate %, PPH,
average action complexity), pooled over the seeds, then the paper's own rows. The whole
protocol (randomized picking, the learned policies, any backend, CSV and plot) is `cell bench`.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cell.bench import PAPER as TABLE_V
from cell.experiment import configure, pooled, run_task

# Table V, consecutive picking: (success %, PPH) at 5 / 10 / 15 objects
PAPER = {
    label.lower(): [TABLE_V[(label, f"consecutive-{n}")][:2] for n in (5, 10, 15)] for label in ("DL", "RAND", "TFS")
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--objects", type=int, nargs="+", default=[10])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--policies", nargs="+", default=["dl", "rand", "tfs"])
    parser.add_argument("--recovery", action="store_true")
    args = parser.parse_args()

    started = time.monotonic()
    header = "| policy | " + " | ".join(f"{n} obj: success % | PPH | avg A" for n in args.objects) + " |"
    print(header)
    print("|---|" + "---|---|---|" * len(args.objects))
    for policy in args.policies:
        cells = []
        for objects in args.objects:
            config = configure(policy=policy, objects=objects, recovery=args.recovery)
            summaries = [run_task(config, seed)[0].summary for seed in range(args.seeds)]
            p = pooled(summaries)
            avg = "-" if policy in ("dl", "tfs") else f"{p['avg_action_complexity']:.1f}"
            cells.append(f"{100 * p['success_rate']:.1f} ({p['successes']}/{p['attempts']}) | {p['pph']:.0f} | {avg}")
        print(f"| {policy}{'-r' if args.recovery else ''} | " + " | ".join(cells) + " |")
    print(
        f"\nfake backend, consecutive picking, seeds 0..{args.seeds - 1}, pooled; "
        f"{time.monotonic() - started:.1f} s wall"
    )
    print("paper (real robot, Table V, 5 / 10 / 15 objects):")
    for policy, rows in PAPER.items():
        print(f"  {policy}: " + ", ".join(f"{s:.0f} % / {pph} PPH" for s, pph in rows))


if __name__ == "__main__":
    main()
