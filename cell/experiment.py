"""Run whole tasks programmatically (tests, benchmarks) and aggregate them as the paper's Table V does."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from cell.config import BackendConfig, CellConfig, PolicyConfig
from cell.display import LineView, SilentView
from cell.factory import make_backend, make_policy
from cell.run_log import RunLog
from cell.runner import CellRunner, RunResult
from hal.interfaces import Backend


def fake_cell_config() -> CellConfig:
    """The fake cell with the TFS baseline: where tests and fake-backend benchmarks start from (the
    built-in default of `cell run` is the simulated cell with the shipped learned policy)."""
    return CellConfig(backend=BackendConfig(name="fake"), policy=PolicyConfig(name="tfs"))


def configure(
    base: CellConfig | None = None,
    *,
    policy: str | None = None,
    objects: int | None = None,
    kind: str | None = None,
    recovery: bool | None = None,
    max_attempts: int | None = None,
    display: bool = False,
) -> CellConfig:
    """A copy of `base` (default: `fake_cell_config()`) with the task and policy changed; validated."""
    base = base or fake_cell_config()
    task_changes = {
        k: v
        for k, v in {"kind": kind, "objects": objects, "recovery": recovery, "max_attempts": max_attempts}.items()
        if v is not None
    }
    return dataclasses.replace(
        base,
        task=dataclasses.replace(base.task, **task_changes),
        policy=dataclasses.replace(base.policy, name=policy or base.policy.name),
        run=dataclasses.replace(base.run, display=display),
    ).validate()


def run_task(
    config: CellConfig,
    seed: int,
    log: RunLog | None = None,
    prepare: Callable[[Backend], None] | None = None,
    view: LineView | None = None,
    attempt_listeners=(),
    policy=None,
) -> tuple[RunResult, Backend]:
    """One whole task, silent unless given a view; `prepare(backend)` runs before the cell starts
    (fault injection in tests); `policy` overrides the configured one."""
    backend = make_backend(config, seed)
    if prepare:
        prepare(backend)
    runner = CellRunner(
        config,
        backend,
        policy or make_policy(config, seed),
        log=log,
        view=view or SilentView(),
        seed=seed,
        attempt_listeners=attempt_listeners,
    )
    return runner.run(), backend


def pooled(summaries: list[dict]) -> dict:
    """Success rate and PPH pooled over runs (all attempts and all cell time together)."""
    successes = sum(s["successes"] for s in summaries)
    placing = sum(s["placing_attempts"] for s in summaries)
    cell_time_s = sum(s["sim_time_s"] for s in summaries)
    complexities = [
        (s["avg_action_complexity"], s["attempts"]) for s in summaries if s["avg_action_complexity"] is not None
    ]
    n = sum(w for _, w in complexities)
    return {
        "runs": len(summaries),
        "attempts": sum(s["attempts"] for s in summaries),
        "successes": successes,
        "placing_attempts": placing,
        "success_rate": successes / placing if placing else 0.0,
        "pph": successes * 3600.0 / cell_time_s if cell_time_s else 0.0,
        "avg_action_complexity": sum(a * w for a, w in complexities) / n if n else None,
    }
