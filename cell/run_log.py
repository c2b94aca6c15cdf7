"""A run folder: the effective config, one JSON line per attempt, plan images, the summary.

Each attempt line is flushed and fsynced as it is written, and the summary is replaced
atomically, so a killed process leaves everything up to the last finished attempt readable.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path


class RunLog:
    def __init__(self, run_dir: Path):
        self.run_dir = Path(run_dir)
        self.plans_dir = self.run_dir / "plans"
        self.plans_dir.mkdir(parents=True, exist_ok=True)
        self.attempts_path = self.run_dir / "attempts.jsonl"
        self.summary_path = self.run_dir / "summary.json"
        self._attempts = open(self.attempts_path, "a", encoding="utf-8")

    @staticmethod
    def create(runs_dir: str | Path, label: str) -> RunLog:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        base = Path(runs_dir) / f"{stamp}-{label}"
        run_dir, n = base, 1
        while run_dir.exists():
            n += 1
            run_dir = base.with_name(f"{base.name}-{n}")
        return RunLog(run_dir)

    def write_config(self, toml_text: str) -> None:
        (self.run_dir / "config.toml").write_text(toml_text)

    def append(self, record: dict) -> None:
        self._attempts.write(json.dumps(record, sort_keys=True) + "\n")
        self._attempts.flush()
        os.fsync(self._attempts.fileno())

    def plan_image_path(self, attempt: int) -> Path:
        return self.plans_dir / f"plan_{attempt:04d}.png"

    def write_summary(self, summary: dict, extra_path: str | Path | None = None) -> None:
        text = json.dumps(summary, indent=2, sort_keys=True) + "\n"
        for path in filter(None, (self.summary_path, extra_path)):
            path = Path(path)
            tmp = path.with_name(path.name + ".tmp")
            tmp.write_text(text)
            os.replace(tmp, path)

    def close(self) -> None:
        if not self._attempts.closed:
            self._attempts.close()


def read_log(run_dir: str | Path) -> list[dict]:
    """Every complete line of a run's log (a torn last line, from a kill mid-write, is skipped)."""
    records = []
    with open(Path(run_dir) / "attempts.jsonl", encoding="utf-8") as lines:
        for line in lines:
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                break
    return records


def read_attempts(run_dir: str | Path) -> list[dict]:
    """The attempt records of a run, without its events (the closing `stop` line)."""
    return [r for r in read_log(run_dir) if "event" not in r]
