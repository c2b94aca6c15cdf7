"""Continue a task from its run folder after a stop or a crash (`cell run --resume RUN_DIR`).

The effective config and every finished attempt come from the folder; the task goes on
from there, appending to the same log. A real cell's bin is as the last attempt left it.
A fake or simulated bin cannot be rebuilt exactly, so it is refilled with the number of
harnesses the log says are left, from a seed advanced by the attempts done (documented,
so results from resumed runs are not mistaken for one uninterrupted run).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from cell.config import CellConfig, ConfigError, load_config
from cell.run_log import read_attempts


@dataclass(frozen=True)
class ResumePoint:
    config: CellConfig  # with task.objects set to what is left in the bin for fake/sim backends
    records: list[dict]
    seed: int


def resume_point(run_dir: str | Path) -> ResumePoint:
    run_dir = Path(run_dir)
    if not (run_dir / "config.toml").is_file() or not (run_dir / "attempts.jsonl").is_file():
        raise ConfigError(f"{run_dir} is not a run folder (needs config.toml and attempts.jsonl)")
    config = load_config(run_dir / "config.toml")
    records = read_attempts(run_dir)
    seed = config.backend.seed + len(records)
    left = records[-1]["objects_left"] if records else None
    if left is not None and config.task.kind == "consecutive":
        if left == 0:
            raise ConfigError(f"{run_dir}: the bin was already empty after attempt {len(records)}; nothing to resume")
        # the attempt limit stays the original task's, which counts the attempts already made
        task = dataclasses.replace(config.task, objects=left, max_attempts=config.task.attempt_limit())
        config = dataclasses.replace(config, task=task)
    return ResumePoint(config, records, seed)
