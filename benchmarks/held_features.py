"""How well does what the physics knows of a grasped harness tell an action's outcome? (sim data sets)

    .venv/bin/python benchmarks/held_features.py --data data-sim/

Reads a `cell datagen` data set whose samples carry `extra.held` (`hal/sim/held_features.py`: contacts
with other harnesses, harnesses touched, covered share). For every action and feature it prints the ROC AUC
with which a larger value marks a failure: 0.5 is no signal and 1.0 separates them fully. One value per scene
(every action of a scene shares its grasp). Data sets made before the features were recorded have none.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from policy.actions import ACTION_NAMES  # noqa: E402
from policy.dataset import Dataset  # noqa: E402

FEATURES = ("contacts", "touching_harnesses", "covered_share")


def failure_auc(values, failed) -> float | None:
    """P(a failure's value > a success's value), ties count half (Mann-Whitney); None without both classes."""
    values, failed = np.asarray(values, float), np.asarray(failed, bool)
    bad, good = values[failed], values[~failed]
    if len(bad) == 0 or len(good) == 0:
        return None
    greater = (bad[:, None] > good[None, :]).sum()
    ties = (bad[:, None] == good[None, :]).sum()
    return float((greater + 0.5 * ties) / (len(bad) * len(good)))


def scene_table(data: Dataset) -> list[dict]:
    """One row per scene with held features: {feature: value, ..., "successes": {action: 0/1}}."""
    rows = {}
    for record in data:
        held = record.extra.get("held")
        if held:
            row = rows.setdefault(record.scene_id, {**held, "successes": {}})
            row["successes"][record.action] = int(record.success)
    return list(rows.values())


def auc_table(rows: list[dict]) -> dict[str, tuple[int, dict[str, float | None]]]:
    """{action: (failures, {feature: AUC})} over the scenes that tried the action."""
    table = {}
    for action in ACTION_NAMES:
        tried = [r for r in rows if action in r["successes"]]
        failed = [not r["successes"][action] for r in tried]
        table[action] = sum(failed), {f: failure_auc([r[f] for r in tried], failed) for f in FEATURES}
    return table


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True, help="a cell datagen data set folder")
    args = parser.parse_args(argv)
    rows = scene_table(Dataset(args.data))
    if not rows:
        print(f"{args.data}: no sample carries extra.held (made before cell datagen recorded it); "
              "generate a new data set with cell datagen", file=sys.stderr)
        return 1
    print(f"{len(rows)} scenes with held-harness features; ROC AUC of a larger value marking a failure:")
    print(f"{'action':8s}{'failures':>9s}" + "".join(f"{f:>20s}" for f in FEATURES))
    for action, (failures, by_feature) in auc_table(rows).items():
        cells = "".join(f"{'-' if auc is None else f'{auc:.3f}':>20s}" for auc in by_feature.values())
        print(f"{action:8s}{failures:>9d}{cells}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
