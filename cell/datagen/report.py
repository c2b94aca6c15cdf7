"""The datagen run's summary and its progress line per scene."""

from __future__ import annotations

import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class DatagenSummary:
    out_dir: Path
    scenes_done: int = 0  # fully labelled scenes written by this run
    scenes_skipped: int = 0  # no grasp held one harness, the pile did not settle, the physics diverged
    scenes_resumed: int = 0  # already finished before this run
    samples: int = 0
    wall_s: float = 0.0
    scene_wall_s: list[float] = field(default_factory=list)  # a worker's wall time per fully labelled scene
    scene_cpu_s: list[float] = field(default_factory=list)  # ... and its CPU time (the wall time on an idle core)
    scene_objects: list[int] = field(default_factory=list)
    labels: Counter = field(default_factory=Counter)
    statuses: Counter = field(default_factory=Counter)
    agreement: Counter = field(default_factory=Counter)  # judge "place": the settled judgement against it
    interrupted: bool = False

    @property
    def samples_per_hour(self) -> float:
        return self.samples * 3600 / max(self.wall_s, 1e-9)

    @property
    def scenes_per_hour(self) -> float:
        return self.scenes_done * 3600 / max(self.wall_s, 1e-9)

    def lines(self) -> list[str]:
        out = [
            f"datagen: {self.scenes_done} fully labelled scenes ({self.samples} samples) in {self.wall_s:.0f} s "
            f"wall; {self.scenes_skipped} scenes skipped ({_counts(self.statuses, exclude='ok')}); "
            f"{self.scenes_resumed} were done before",
            f"  {self.samples_per_hour:.0f} samples per hour, {self.scenes_per_hour:.1f} fully labelled scenes "
            f"per hour ({self.wall_s / max(self.scenes_done, 1):.1f} s of job wall time per scene; load average "
            f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)",
        ]
        for name, values in (("wall", self.scene_wall_s), ("CPU", self.scene_cpu_s)):
            if not values:
                continue
            w = np.array(values)
            out.append(
                f"  {name} seconds per fully labelled scene (one worker): mean {w.mean():.1f}, median "
                f"{np.median(w):.1f}, max {w.max():.1f}; by objects: "
                + ", ".join(
                    f"{n}: {np.mean([s for s, k in zip(w, self.scene_objects) if k == n]):.1f}"
                    for n in sorted(set(self.scene_objects))
                )
            )
        if self.scene_wall_s:
            out.append("  full labels: " + _counts(self.labels))
        a = self.agreement
        if a["actions"]:
            out.append(
                f"  settled judgement against the full place: agrees on {a['agree']}/{a['actions']} actions = "
                f"{100 * a['agree'] / a['actions']:.1f} % ({a['success']} successes by the place); it would "
                f"have stopped {a['early_success']} places early as successes, {a['early_failure']} as failures"
            )
        return out


def _counts(counter: Counter, exclude: str = "") -> str:
    items = [(k, v) for k, v in sorted(counter.items(), key=lambda kv: str(kv[0])) if k != exclude or not exclude]
    return ", ".join(f"{'none' if k is None else k}: {v}" for k, v in items) or "none"


def count_agreement(agreement: Counter, records: list[dict]) -> None:
    for r in records:
        if r.get("judge") == "place" and "settled_success" in r:
            agreement["actions"] += 1
            agreement["agree"] += int(bool(r["settled_success"]) == bool(r["success"]))
            agreement["success"] += int(bool(r["success"]))
            if r.get("settled_at") is not None:  # settled before the place ended: the time it saves
                agreement["early_" + ("success" if r["settled_success"] else "failure")] += 1


def progress_line(i: int, total: int, result: dict, s: DatagenSummary) -> str:
    def bits(records):
        return "".join(str(int(bool(r["success"]))) for r in records)

    what = (
        f"grasp #{result['grasp']['rank']}/{result['grasp']['candidates']}, label "
        f"{result['label'] or 'none'}, "
        + bits(result["records"])
        + "".join(f", #{c['grasp']['rank']}: {bits(c['records'])}" for c in result.get("contrast", []))
        if result["status"] == "ok"
        else result["status"]
    )
    rate = s.scenes_done / max(s.wall_s, 1e-9)
    eta = (total - i) * s.wall_s / max(i, 1)
    return (
        f"[{i}/{total}] {result['scene_id']}: {result['objects']} objects, {what}, {result['wall_s']:.1f} s | "
        f"{s.samples} samples, {s.samples_per_hour:.0f}/h, {rate * 3600:.0f} scenes/h, ETA {eta:.0f} s"
    )
