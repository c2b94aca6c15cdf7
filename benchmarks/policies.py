"""The paper's Table V on the fake cell: baselines and the learned policies, consecutive picking.

    .venv/bin/python benchmarks/policies.py --im RUN/im.pt --fm RUN/fm.pt [--sup PLAIN/model.pt]
        [--objects 10 15] [--seeds 5] [--p-thld 0.5 ...] [--tune 0.5 0.6 0.7 0.8 0.9]
        [--tune-seeds 10] [--threads 1] [--out table.md]

Rows DL, RAND, TFS (best FGE grasp; direct lift / random action / tfs), IM and FM (the initial
and final active-learning models), FM-R (FM with recovery) and, given --sup, SUP and SUP-R (a
plainly supervised model), once per --p-thld. Cells: success rate % (single picks / placing
attempts, with the counts), PPH, average action complexity, pooled over seeds 0..N-1 (the
data collection used other bins, seeds from 100000). Planning time is measured and added to
the fake cell's clock, so it counts against PPH. The whole protocol at one threshold (randomized
picking too, any backend, CSV and plot) is `cell bench`; this script adds the threshold sweeps.

--tune: for each model, sweep these Module III thresholds on other bins (seeds 1000.., same
bin sizes), print the sweep, and add rows at the threshold with the highest success rate x PPH
(both matter: PPH alone would take any threshold that trades picks for speed).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cell.bench import METHODS
from cell.bench import PAPER as TABLE_V
from cell.experiment import configure, fake_cell_config, pooled, run_task
from cell.factory import make_asp_policy

# Table V, consecutive picking, 10 and 15 objects: (success %, PPH, avg A)
PAPER = {m.label: {n: TABLE_V[(m.label, f"consecutive-{n}")] for n in (10, 15)} for m in METHODS}
TUNE_FIRST_SEED = 1000


def run_row(policy: str, model: str | None, recovery: bool, p_thld: float | None, objects: int, seeds: range) -> dict:
    return pooled(run_summaries(policy, model, recovery, p_thld, objects, seeds))


def run_summaries(
    policy: str, model: str | None, recovery: bool, p_thld: float | None, objects: int, seeds: range
) -> list[dict]:
    base = fake_cell_config()
    if model:
        base = dataclasses.replace(
            base, policy=dataclasses.replace(base.policy, name=policy, model_path=model, p_thld=p_thld, device="cpu")
        )
    config = configure(base, policy=policy, objects=objects, recovery=recovery)
    prebuilt = make_asp_policy(config) if model else None  # load once, reuse for every seed (it keeps no state)
    return [run_task(config, seed, policy=prebuilt)[0].summary for seed in seeds]


def cell(p: dict, show_complexity: bool) -> str:
    avg = f"{p['avg_action_complexity']:.1f}" if show_complexity and p["avg_action_complexity"] is not None else "-"
    return f"{100 * p['success_rate']:.1f} ({p['successes']}/{p['attempts']}) | {p['pph']:.0f} | {avg}"


def tune(label: str, model: str, thresholds: list[float], objects: list[int], seeds: range, emit) -> float:
    """The threshold with the highest success rate x PPH on the tuning bins (all bin sizes pooled)."""
    best, best_value = thresholds[0], -1.0
    for p_thld in thresholds:
        per_size = [run_summaries("asp", model, False, p_thld, n, seeds) for n in objects]
        results = [pooled(summaries) for summaries in per_size]
        merged = pooled([s for summaries in per_size for s in summaries])
        value = merged["success_rate"] * merged["pph"]
        emit(
            f"| tune {label} p{p_thld:g} | "
            + " | ".join(cell(r, True) for r in results)
            + f" | {100 * merged['success_rate']:.1f} % x {merged['pph']:.0f} = {value:.0f} |"
        )
        if value > best_value:
            best, best_value = p_thld, value
    emit(f"  -> {label}: p_thld {best:g}")
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--im", help="initial model checkpoint (im.pt)")
    parser.add_argument("--fm", help="final model checkpoint (fm.pt)")
    parser.add_argument("--sup", help="a plainly supervised checkpoint (model.pt), for comparison")
    parser.add_argument("--objects", type=int, nargs="+", default=[10, 15])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--p-thld", type=float, nargs="+", default=[0.5])
    parser.add_argument("--tune", type=float, nargs="*", help="thresholds to sweep on the tuning bins")
    parser.add_argument("--tune-seeds", type=int, default=10)
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads for planning")
    parser.add_argument("--out", help="also write the table (markdown) here")
    args = parser.parse_args()

    import torch

    torch.set_num_threads(args.threads)
    started = time.monotonic()
    lines: list[str] = []

    def emit(line: str) -> None:
        lines.append(line)
        print(line, flush=True)

    models = [(name, path) for name, path in (("IM", args.im), ("FM", args.fm), ("SUP", args.sup)) if path]
    thresholds = {name: list(args.p_thld) for name, _ in models}
    if args.tune:
        emit(f"threshold sweep on tuning bins (seeds {TUNE_FIRST_SEED}..{TUNE_FIRST_SEED + args.tune_seeds - 1}):")
        tuning_seeds = range(TUNE_FIRST_SEED, TUNE_FIRST_SEED + args.tune_seeds)
        for name, path in models:
            chosen = tune(name, path, args.tune, args.objects, tuning_seeds, emit)
            if chosen not in thresholds[name]:
                thresholds[name].append(chosen)
        emit("")

    emit("| method | " + " | ".join(f"{n} obj: success % | PPH | avg A" for n in args.objects) + " |")
    emit("|---|" + "---|---|---|" * len(args.objects))
    seeds = range(args.seeds)
    for label, policy in (("DL", "dl"), ("RAND", "rand"), ("TFS", "tfs")):
        emit(
            f"| {label} | "
            + " | ".join(cell(run_row(policy, None, False, None, n, seeds), policy == "rand") for n in args.objects)
            + " |"
        )
    for name, path in models:
        for p_thld in thresholds[name]:
            for recovery in (False, True) if name != "IM" else (False,):
                label = f"{name}{'-R' if recovery else ''} p{p_thld:g}"
                emit(
                    f"| {label} | "
                    + " | ".join(cell(run_row("asp", path, recovery, p_thld, n, seeds), True) for n in args.objects)
                    + " |"
                )
    emit(
        f"\nfake backend, consecutive picking, seeds 0..{args.seeds - 1} pooled; "
        f"{time.monotonic() - started:.0f} s wall.\npaper (real robot, Table V):"
    )
    for k, v in PAPER.items():
        emit(
            f"  {k}: "
            + ", ".join(
                f"{n} obj {s:.1f} % / {pph} PPH / A {a if a is not None else '-'}" for n, (s, pph, a) in v.items()
            )
        )
    if args.out:
        Path(args.out).write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
