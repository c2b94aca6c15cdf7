"""How well does the wrist-force check (FM-R's recovery trigger) tell, in the sim, a harness that comes out alone?

    .venv/bin/python benchmarks/force_check_sim.py RUN.jsonl [...]

Reads `benchmarks/sim_actions.py` output: every record carries the wrist load after the action's 0.5 s hold
(`hold_n`, what the cell's force check averages), the peak pull during it (`peak_n`) and the referee's outcome
after the place (single, multiple, dragged). For each file it prints:
- the confusion of `behaviors.force_check.judge_force` at the default `ForceCheckParams` against that outcome.
  Only the hold criterion is scored: the records keep no force trace, so the end-of-action rise criterion is
  left out. At the defaults it adds a verdict only where the load fell from above 2.3 N (one weight + 1.5 N)
  at the end of the action to below the hold threshold (2.0 N) within the 0.5 s hold after it;
- the ROC AUC with which a larger hold load (and peak pull) marks a failure, overall and per action;
- the hold threshold swept: failures caught, singles flagged (each one a needless put-back), and the share of
  put-backs that were needed;
- for runs made with `--trace-place`, the same AUC and default-threshold counts for the load read on the way
  to the output bin, at several shares of the place motion: would a check made there tell better?
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from behaviors.force_check import DROPPED, ForceCheckParams, judge_force
from cell.sim_protocol import UNJUDGED_OUTCOMES
from core.actions import ACTION_NAMES

SWEEP_N = (1.0, 1.28, 1.6, 2.0, 2.4, 3.0)  # 2.0 N: the default (ForceCheckParams)
PLACE_SHARES = (0.05, 0.15, 0.3, 0.5, 0.7)


def failure_auc(values, failed) -> float | None:
    """P(a failure's value > a success's value), ties count half (Mann-Whitney); None without both classes."""
    values, failed = np.asarray(values, float), np.asarray(failed, bool)
    bad, good = values[failed], values[~failed]
    if len(bad) == 0 or len(good) == 0:
        return None
    greater = (bad[:, None] > good[None, :]).sum()
    ties = (bad[:, None] == good[None, :]).sum()
    return float((greater + 0.5 * ties) / (len(bad) * len(good)))


def load_at_share(trace: list, share: float) -> float | None:
    """The wrist load of the first `place_load` sample at or past `share` of the place (None if it never got
    there: the harness slipped, or the run stopped once settled)."""
    return next((load for fraction, load, *_ in trace if fraction >= share), None)


def read_records(path: Path) -> list[dict]:
    """The judged records of a sim_actions file: {action, hold_n, peak_n, failed, verdict}; diverged ones are left
    out (their physics, not the action, failed)."""
    params = ForceCheckParams()
    rows = []
    with open(path) as lines:
        for number, line in enumerate(lines, 1):
            try:
                pile = json.loads(line)
            except json.JSONDecodeError as err:
                raise ValueError(
                    f"{path}:{number}: not a JSON line ({err}); is it benchmarks/sim_actions.py output?"
                ) from None
            for record in pile.get("records", []):
                if record.get("outcome") in UNJUDGED_OUTCOMES:
                    continue
                if "hold_n" not in record:
                    raise ValueError(
                        f"{path}:{number}: a record without hold_n: made by an older sim_actions.py; rerun it"
                    )
                verdict, _ = judge_force(np.array([record["hold_n"]]), [], params, holding=True)
                rows.append(
                    {
                        "action": record["action"],
                        "hold_n": record["hold_n"],
                        "peak_n": record["peak_n"],
                        "failed": record["outcome"] != "single",
                        "verdict": verdict,
                        "place_load": record.get("place_load"),
                    }
                )
    return rows


def sweep(rows: list[dict], thresholds_n=SWEEP_N) -> list[tuple[float, int, int, int, int]]:
    """(hold threshold N, failures caught, failures, singles flagged, singles) over the held (not dropped) rows."""
    held = [r for r in rows if r["verdict"] != DROPPED]
    failures = sum(r["failed"] for r in held)
    out = []
    for threshold in thresholds_n:
        caught = sum(r["failed"] and r["hold_n"] > threshold for r in held)
        flagged = sum(not r["failed"] and r["hold_n"] > threshold for r in held)
        out.append((threshold, caught, failures, flagged, len(held) - failures))
    return out


def report(path: Path) -> str:
    rows = read_records(path)
    lines = [f"## {path.name}: {len(rows)} judged actions"]
    counts = Counter((r["verdict"], "failure" if r["failed"] else "single") for r in rows)
    lines.append(
        "verdict at the default params (hold only) x outcome: "
        + ", ".join(f"{verdict}/{outcome} {n}" for (verdict, outcome), n in sorted(counts.items()))
    )
    held = [r for r in rows if r["verdict"] != DROPPED]
    failed = [r["failed"] for r in held]

    def auc(values, flags) -> str:
        value = failure_auc(values, flags)
        return "-" if value is None else f"{value:.2f}"

    lines.append(
        f"ROC AUC of a larger value marking a failure: hold {auc([r['hold_n'] for r in held], failed)}, "
        f"peak {auc([r['peak_n'] for r in held], failed)}"
    )
    lines.append(
        f"{'action':8s}{'failures':>9s}{'singles':>8s}{'hold AUC':>9s}"
        f"{'single hold median N':>22s}{'failure hold median N':>23s}"
    )
    for action in ACTION_NAMES:
        mine = [r for r in held if r["action"] == action]
        if not mine:
            continue
        bad = [r["hold_n"] for r in mine if r["failed"]]
        good = [r["hold_n"] for r in mine if not r["failed"]]
        medians = [f"{np.median(v):.2f}" if v else "-" for v in (good, bad)]
        action_auc = auc(bad + good, [True] * len(bad) + [False] * len(good))
        lines.append(f"{action:8s}{len(bad):>9d}{len(good):>8d}{action_auc:>9s}{medians[0]:>22s}{medians[1]:>23s}")
    lines.append("hold threshold N: failures caught, singles flagged (needless put-backs), put-backs needed")
    for threshold, caught, failures, flagged, singles in sweep(rows):
        needed = f"{100 * caught / (caught + flagged):.0f} %" if caught + flagged else "-"
        lines.append(f"  {threshold:4.2f}: {caught}/{failures}, {flagged}/{singles}, {needed}")
    traced = [r for r in held if r["place_load"] is not None]
    if traced:
        params = ForceCheckParams()
        limit = params.entangled_ratio * params.harness_weight_n
        lines.append(
            f"load on the way to the output bin ({len(traced)} traced places): share of the place, "
            f"ROC AUC, failures and singles above {limit:.2f} N"
        )
        for share in PLACE_SHARES:
            there = [(load_at_share(r["place_load"], share), r["failed"]) for r in traced]
            there = [(load, failed) for load, failed in there if load is not None]
            loads, flags = [load for load, _ in there], [failed for _, failed in there]
            caught = sum(f and load > limit for load, f in there)
            flagged = sum(not f and load > limit for load, f in there)
            lines.append(
                f"  {share:4.2f}: AUC {auc(loads, flags)}, {caught}/{sum(flags)} failures, "
                f"{flagged}/{len(flags) - sum(flags)} singles"
            )
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", type=Path, nargs="+", help="benchmarks/sim_actions.py JSONL output")
    args = parser.parse_args(argv)
    params = ForceCheckParams()
    print(
        f"force check defaults: one harness {params.harness_weight_n} N; entangled above "
        f"{params.entangled_ratio} x that = {params.entangled_ratio * params.harness_weight_n:.2f} N; "
        f"dropped below {params.dropped_ratio * params.harness_weight_n:.2f} N"
    )
    for path in args.files:
        try:
            print(report(path))
        except (OSError, ValueError) as err:
            print(f"{path}: {err}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
