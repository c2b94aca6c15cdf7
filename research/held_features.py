"""How well does what the physics knows of a grasped harness, or what the depth image shows of it, tell an
action's outcome? (sim data sets)

    .venv/bin/python -m research.held_features --data data-sim/ [--data more/ ...]

Reads `cell datagen` data sets. For every action and feature it prints the ROC AUC with which a larger value
marks a failure: 0.5 is no signal, 1.0 (or 0.0) separates them fully. One value per scene (every action of a
scene shares its grasp), over the scenes that tried all seven actions.

- Held (`extra.held`, `hal/sim/held_features.py`): only the physics knows these: the grasped harness's
  contacts with other harnesses, how many it touches, the share of it that another one covers, the sum and the
  largest of its |Gauss linking| with each other one (how far they wind about each other). Data sets made before
  they were recorded have none (or no linking).
- Seen: what the camera shows, or the cell knows, before the action: the object count, the share of the
  workspace that the pile fills, the height of the grasp point, the share of a 25 mm disc around it that lies
  more than 4 mm above it (what covers it), the FGE score. If these cannot tell dl's failures apart, an image
  model trained on a few hundred piles is unlikely to either.
The last row of each table, dl on the piles where tfs works, is Module III's question: which piles would a cheap
action fail on? Then what choosing dl or tfs by each feature alone would win, against a blind mix at the same share
of tfs; each action's success by object count; and how often dl fails where tfs works.
"""

from __future__ import annotations

import argparse
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from benchmarks.force_check_sim import failure_auc
from core.actions import ACTION_NAMES
from policy.baselines import workspace_mask
from policy.dataset import Dataset, SampleRecord

HELD_FEATURES = ("contacts", "touching_harnesses", "covered_share", "linking_sum", "linking_max")
SEEN_FEATURES = ("objects", "filled_share", "grasp_height_m", "covering_share", "fge_score")
FILLED_ABOVE_M = 0.005  # a pixel of the workspace higher than this above the floor holds a harness
COVER_RADIUS_M = 0.025  # about two cable widths each side of the grasp
COVER_ABOVE_M = 0.004  # half a cable above the grasp point: another cable lies over it
DL_WHERE_TFS_WORKS = "dl|tfs ok"  # the table's row of dl on the piles where tfs works


def seen_features(data: Dataset, record: SampleRecord) -> dict[str, float]:
    """What the depth frame (and the cell's object count) shows of the pile and the grasp before the action."""
    frame = data.frame(record)
    heights = np.nan_to_num(frame.heights_cell(), nan=0.0)
    inside = (
        np.ones(heights.shape, bool) if record.workspace_xy_m is None else workspace_mask(frame, record.workspace_xy_m)
    )
    u = int(np.clip(round(record.grasp.u_px), 0, heights.shape[1] - 1))
    v = int(np.clip(round(record.grasp.v_px), 0, heights.shape[0] - 1))
    grasp_height = float(heights[max(v - 1, 0) : v + 2, max(u - 1, 0) : u + 2].max())
    depth = float(np.nan_to_num(frame.depth_m[v, u], nan=np.nanmedian(frame.depth_m)))
    radius_px = COVER_RADIUS_M / frame.camera.metres_per_pixel(depth)
    rows, cols = np.ogrid[: heights.shape[0], : heights.shape[1]]
    disc = (rows - v) ** 2 + (cols - u) ** 2 <= radius_px**2
    return {
        "objects": float(record.objects if record.objects is not None else np.nan),
        "filled_share": float((heights[inside] > FILLED_ABOVE_M).mean()) if inside.any() else np.nan,
        "grasp_height_m": grasp_height,
        "covering_share": float((heights[disc] > grasp_height + COVER_ABOVE_M).mean()),
        "fge_score": float(record.grasp.fge_score if record.grasp.fge_score is not None else np.nan),
    }


def scene_table(data: Dataset) -> list[dict]:
    """One row per scene that tried all seven actions: its held features (when recorded), its seen features,
    "objects" and "successes" ({action: 0/1})."""
    first, successes = {}, defaultdict(dict)
    for record in data:
        first.setdefault(record.scene_id, record)
        successes[record.scene_id][record.action] = int(record.success)
    rows = []
    for scene, record in first.items():
        if len(successes[scene]) < len(ACTION_NAMES):
            continue
        held = record.extra.get("held") or {}
        rows.append(
            {
                **{f: held[f] for f in HELD_FEATURES if f in held},
                **seen_features(data, record),
                "successes": successes[scene],
            }
        )
    return rows


def auc_table(rows: list[dict], features=HELD_FEATURES) -> dict[str, tuple[int, dict[str, float | None]]]:
    """{action: (failures, {feature: AUC})} over the rows that hold every feature (NaN-free)."""
    rows = [r for r in rows if all(f in r and np.isfinite(r[f]) for f in features)]
    table = {}
    for action in ACTION_NAMES:
        failed = [not r["successes"][action] for r in rows]
        table[action] = sum(failed), {f: failure_auc([r[f] for r in rows], failed) for f in features}
    # Module III's question: of the piles where tfs works, on which would dl fail too?
    rows = [r for r in rows if r["successes"]["tfs"]]
    failed = [not r["successes"]["dl"] for r in rows]
    table[DL_WHERE_TFS_WORKS] = sum(failed), {f: failure_auc([r[f] for r in rows], failed) for f in features}
    return table


def print_auc_table(title: str, rows: list[dict], features) -> None:
    print(title)
    print(f"{'action':10s}{'failures':>9s}" + "".join(f"{f:>20s}" for f in features))
    for action, (failures, by_feature) in auc_table(rows, features).items():
        cells = "".join(f"{'-' if auc is None else f'{auc:.3f}':>20s}" for auc in by_feature.values())
        print(f"{action:10s}{failures:>9d}{cells}")


def choice_by_feature(rows: list[dict], feature: str, tfs_share: float) -> tuple[float, float, float] | None:
    """Module III choosing dl or tfs by one feature: tfs on the `tfs_share` of piles where the feature points
    most to a dl failure, dl on the rest. (share of piles given tfs, success of that choice, success of a blind
    mix with the same share), or None where no pile has the feature."""
    rows = [r for r in rows if feature in r and np.isfinite(r[feature])]
    if not rows:
        return None
    values = np.array([r[feature] for r in rows], float)
    dl = np.array([r["successes"]["dl"] for r in rows], float)
    tfs = np.array([r["successes"]["tfs"] for r in rows], float)
    if (failure_auc(values, dl < 0.5) or 0.5) < 0.5:
        values = -values  # the feature's small values mark dl's failures
    use_tfs = np.zeros(len(rows), bool)  # the largest values; ties in the data set's order
    use_tfs[np.argsort(-values, kind="stable")[: round(tfs_share * len(rows))]] = True
    share = float(use_tfs.mean())
    return share, float(np.where(use_tfs, tfs, dl).mean()), float((1 - share) * dl.mean() + share * tfs.mean())


def print_choice_table(rows: list[dict], features) -> None:
    print(
        "dl or tfs chosen by one feature: success % with tfs on a quarter, half, three quarters of the piles "
        "(a blind mix with the same share in brackets)"
    )
    for feature in features:
        cells = []
        for share in (0.25, 0.5, 0.75):
            choice = choice_by_feature(rows, feature, share)
            cells.append(
                "-"
                if choice is None
                else f"tfs {100 * choice[0]:3.0f} %: {100 * choice[1]:5.1f} ({100 * choice[2]:5.1f})"
            )
        print(f"  {feature:20s}" + "   ".join(cells))


def print_success_by_objects(rows: list[dict]) -> None:
    by_count = defaultdict(list)
    for r in rows:
        by_count[int(r["objects"]) if np.isfinite(r["objects"]) else -1].append(r["successes"])
    print("success % of each action by object count:")
    print(f"{'objects':>8s}{'scenes':>7s}" + "".join(f"{a:>6s}" for a in ACTION_NAMES))
    for count in sorted(by_count):
        group = by_count[count]
        print(
            f"{count if count >= 0 else '?':>8}{len(group):>7d}"
            + "".join(f"{100 * np.mean([s[a] for s in group]):6.0f}" for a in ACTION_NAMES)
        )
    everything = [r["successes"] for r in rows]
    print(
        f"{'all':>8s}{len(rows):>7d}"
        + "".join(f"{100 * np.mean([s[a] for s in everything]):6.0f}" for a in ACTION_NAMES)
    )
    matters = [r for r in rows if not r["successes"]["dl"] and r["successes"]["tfs"]]
    print(f"dl fails where tfs works: {len(matters)} of {len(rows)} scenes")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--data", type=Path, required=True, action="append", help="a cell datagen data set folder (again for more)"
    )
    args = parser.parse_args(argv)
    rows = scene_table(Dataset.merged(args.data))
    if not rows:
        print(
            f"{', '.join(map(str, args.data))}: no scene tried all seven actions (not a cell datagen data set?)",
            file=sys.stderr,
        )
        return 1
    print(f"{len(rows)} fully labelled scenes; ROC AUC of a larger value marking a failure:")
    held_rows = [r for r in rows if any(f in r for f in HELD_FEATURES)]
    # the features every such scene has: data sets made before linking was recorded lack it
    held = [f for f in HELD_FEATURES if held_rows and all(f in r for r in held_rows)]
    if held:
        print_auc_table("held (physics only)", rows, held)
    else:
        print("held (physics only): no scene carries extra.held (made before cell datagen recorded it)")
    print_auc_table("seen (depth image, object count, FGE)", rows, SEEN_FEATURES)
    print_choice_table(rows, [*held, *SEEN_FEATURES])
    print_success_by_objects(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
