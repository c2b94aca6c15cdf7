"""The paper's Table V on the fake cell: baselines and the learned policies, consecutive picking.

    .venv/bin/python benchmarks/policies.py --im RUN/im.pt --fm RUN/fm.pt [--sup PLAIN/model.pt]
        [--objects 10 15] [--seeds 5] [--p-thld 0.5 [0.8 ...]] [--threads 1] [--out table.md]

Rows DL, RAND, TFS (best FGE grasp; direct lift / random action / tfs), IM and FM (the initial
and final active-learning models), FM-R (FM with recovery) and, given --sup, SUP (a plainly
supervised model) with its recovery variant; learned rows once per --p-thld. Cells: success
rate % (single picks / placing attempts, with the counts), PPH, average action complexity,
pooled over seeds 0..N-1 (the data collection used other bins, seeds from 100000). Planning
time is measured and added to the fake cell's clock, so it counts against PPH.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cell.experiment import configure, pooled, run_task  # noqa: E402
from cell.factory import make_asp_policy  # noqa: E402

PAPER = {  # Table V, consecutive picking, 10 and 15 objects: (success %, PPH, avg A)
    "DL": {10: (60.0, 92, None), 15: (56.0, 108, None)},
    "RAND": {10: (92.0, 117, 2.5), 15: (76.0, 99, 2.8)},
    "TFS": {10: (92.0, 127, None), 15: (90.0, 124, None)},
    "IM": {10: (76.0, 117, 2.3), 15: (74.0, 111, 2.9)},
    "FM": {10: (88.0, 140, 2.8), 15: (86.0, 143, 2.3)},
    "FM-R": {10: (89.8, 142, 2.8), 15: (84.4, 123, 2.9)},
}


def rows_to_run(args) -> list[tuple[str, str, str | None, bool, float | None]]:
    """(label, policy name, model path, recovery, p_thld)"""
    rows = [("DL", "dl", None, False, None), ("RAND", "rand", None, False, None), ("TFS", "tfs", None, False, None)]
    for p in args.p_thld:
        suffix = "" if len(args.p_thld) == 1 else f" p{p:g}"
        if args.im:
            rows.append((f"IM{suffix}", "asp", args.im, False, p))
        if args.fm:
            rows += [(f"FM{suffix}", "asp", args.fm, False, p), (f"FM-R{suffix}", "asp", args.fm, True, p)]
        if args.sup:
            rows += [(f"SUP{suffix}", "asp", args.sup, False, p), (f"SUP-R{suffix}", "asp", args.sup, True, p)]
    return rows


def run_row(policy: str, model: str | None, recovery: bool, p_thld: float | None, objects: int, seeds: int) -> dict:
    config = configure(policy=policy, objects=objects, recovery=recovery)
    prebuilt = None
    if model:
        config = dataclasses.replace(config, policy=dataclasses.replace(config.policy, model_path=model,
                                                                        p_thld=p_thld, device="cpu")).validate()
        prebuilt = make_asp_policy(config)  # load once, reuse for every seed (it keeps no state)
    summaries = [run_task(config, seed, policy=prebuilt)[0].summary for seed in range(seeds)]
    return pooled(summaries)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--im", help="initial model checkpoint (im.pt)")
    parser.add_argument("--fm", help="final model checkpoint (fm.pt)")
    parser.add_argument("--sup", help="a plainly supervised checkpoint (model.pt), for comparison")
    parser.add_argument("--objects", type=int, nargs="+", default=[10, 15])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--p-thld", type=float, nargs="+", default=[0.5])
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads for planning")
    parser.add_argument("--out", help="also write the table (markdown) here")
    args = parser.parse_args()

    import torch
    torch.set_num_threads(args.threads)
    started = time.monotonic()
    lines = ["| method | " + " | ".join(f"{n} obj: success % | PPH | avg A" for n in args.objects) + " |",
             "|---|" + "---|---|---|" * len(args.objects)]
    print(lines[0])
    print(lines[1])
    for label, policy, model, recovery, p_thld in rows_to_run(args):
        cells = []
        for objects in args.objects:
            p = run_row(policy, model, recovery, p_thld, objects, args.seeds)
            avg = "-" if policy in ("dl", "tfs") or p["avg_action_complexity"] is None \
                else f"{p['avg_action_complexity']:.1f}"
            cells.append(f"{100 * p['success_rate']:.1f} ({p['successes']}/{p['attempts']}) | {p['pph']:.0f} | {avg}")
        line = f"| {label} | " + " | ".join(cells) + " |"
        lines.append(line)
        print(line, flush=True)
    footer = (f"\nfake backend, consecutive picking, seeds 0..{args.seeds - 1} pooled; "
              f"{time.monotonic() - started:.0f} s wall.\npaper (real robot, Table V):\n"
              + "\n".join(f"  {k}: " + ", ".join(f"{n} obj {s:.1f} % / {pph} PPH / A {a if a is not None else '-'}"
                                                  for n, (s, pph, a) in v.items()) for k, v in PAPER.items()))
    print(footer)
    if args.out:
        Path(args.out).write_text("\n".join(lines) + "\n" + footer + "\n")


if __name__ == "__main__":
    main()
