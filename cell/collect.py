"""Collect ASP training data by running the cell: every finished attempt becomes one sample.

Tasks are consecutive picking (empty the bin), one after another, cycling through the given
bin sizes (the paper: each action on clusters of 6, 10, 12 and 18 objects) with seeds
seed, seed + 1, ... until the asked number of attempts is reached. One task = one scene.
The label is the attempt record's `success` (one harness alone in the place bin); the object
count is how many harnesses were in the bin before the attempt. On a cell without a referee (a real
one) that success is the attempt's label (`cell.labels`): the operator's answer, or the force check's
unconfirmed verdict; the sample's `extra["label"]` says which (`confirmed`), so training can filter.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from cell.config import CellConfig
from cell.display import SilentView
from cell.experiment import configure, run_task
from cell.factory import bin_workspace
from cell.labels import KeySource
from cell.progress import counter
from policy.collection_policy import CollectionPolicy
from policy.dataset import DatasetWriter, GraspLabel, Sample

# A task that ends by a fault before its first attempt, this many times in a row: stop.
MAX_BARREN_TASKS = 3
# Collection uses other bins than the benchmarks (seeds 0..): the models are tested on unseen bins.
DEFAULT_SEED = 100_000


@dataclass
class CollectionSummary:
    attempts: int
    successes: int
    tasks: int
    faults: int
    wall_s: float
    out_dir: Path


def _source(config: CellConfig) -> str:
    backend = config.backend
    if backend.name == "nextage":  # a dry run is the fake cell's bin with the NEXTAGE arm's motions
        return "fake" if backend.dry_run else "real"
    return backend.name


class _QuestionView(SilentView):
    """Silent but for the operator's label questions, which go where the progress lines go (above a bar)."""

    def __init__(self, show: Callable[[str], None], keys: KeySource | TextIO | None):
        super().__init__(keys=keys)
        self._show = show

    def show_question(self, question: str) -> None:
        self._show(question)


class _SampleRecorder:
    """Attempt listener: writes the finished attempt as a sample."""

    def __init__(self, writer: DatasetWriter, workspace, objects: int, scene_id: str, source: str, task: int):
        self.writer = writer
        self.workspace = workspace
        self.objects_before = objects
        self.scene_id = scene_id
        self.source = source
        self.task = task
        self.backend = None  # set by `prepare`: for the fake's hidden truth, kept for analysis only
        self.attempts = 0
        self.successes = 0

    def prepare(self, backend) -> None:
        self.backend = backend

    def __call__(self, record: dict, frame, plan) -> None:
        objects_before = self.objects_before
        if record.get("objects_left") is not None:
            self.objects_before = record["objects_left"]
        if frame is None or plan is None:
            return
        extra = {
            "outcome": record["outcome"],
            "attempt": record["attempt"],
            "task": self.task,
            "grasp_rank": plan.grasps.index(plan.grasp) + 1,
            "placed_count": record.get("placed_count"),
        }
        if "label" in record:  # a cell without a referee: who says so, and whether anyone confirmed it
            extra["label"] = dict(record["label"])
        truth = self._hidden_truth()
        if truth:
            extra["truth"] = truth
        self.writer.append(
            Sample(
                frame=frame,
                workspace_xy_m=self.workspace,
                grasp=GraspLabel(plan.grasp.u_px, plan.grasp.v_px, plan.grasp.angle_image_rad, plan.grasp.score),
                action=plan.action.name,
                success=bool(record["success"]),
                objects=objects_before,
                source=self.source,
                scene_id=self.scene_id,
                extra=extra,
            )
        )
        self.attempts += 1
        self.successes += int(bool(record["success"]))

    def _hidden_truth(self) -> dict | None:
        referee = getattr(self.backend, "referee", None)
        last = getattr(referee, "last_attempt", None)
        attempt = last() if callable(last) else None
        if attempt is None or attempt.features is None:
            return None
        return {
            "difficulty": round(attempt.difficulty, 4),
            "p_full_effort": round(attempt.p_full_effort, 4),
            "latent": round(attempt.latent, 4),
            "features": attempt.features.as_dict(),
        }


def collect(
    config: CellConfig,
    out_dir: str | Path,
    objects: list[int],
    attempts: int,
    actions: str = "cycle",
    grasps: str = "random",
    seed: int = DEFAULT_SEED,
    stream=None,
    progress: Callable[[str], None] | None = None,
    keys: KeySource | TextIO | None = None,
) -> CollectionSummary:
    """Run tasks until `attempts` samples are recorded; `progress` gets a line per task (default: printed to
    `stream`, stderr), and moves its bar per attempt where it has one (`cell.progress`). On a cell without a
    referee and `run.labels = "operator"`, the label questions go to `progress` too and `keys` answers them
    (`cell.display.LineView`; default: the terminal)."""
    if attempts < 1:
        raise ValueError(f"attempts must be >= 1, got {attempts}")
    if not objects or any(n < 1 for n in objects):
        raise ValueError(f"objects must be a list of bin sizes >= 1, got {objects}")
    workspace = bin_workspace(config)
    policy = CollectionPolicy(config.fge_params(), workspace, actions=actions, grasps=grasps, seed=seed)
    source = _source(config)
    if progress is None:

        def progress(line: str) -> None:
            print(line, file=stream or sys.stderr, flush=True)

    count = counter(progress)
    started = time.monotonic()
    done = successes = tasks = faults = barren = 0
    count(0, attempts)
    view = _QuestionView(progress, keys)
    with DatasetWriter(out_dir) as writer:
        while done < attempts:
            n_objects = objects[tasks % len(objects)]
            task_seed = seed + tasks
            base = dataclasses.replace(config, task=dataclasses.replace(config.task, kind="consecutive"))
            limit = min(attempts - done, dataclasses.replace(base.task, objects=n_objects).attempt_limit())
            task_config = configure(base, objects=n_objects, max_attempts=limit)
            scene = f"{config.backend.name}-{n_objects}obj-s{task_seed}"
            recorder = _SampleRecorder(writer, workspace, n_objects, scene, source, tasks)

            def counted(record, frame, plan) -> None:  # after the recorder: its count includes this attempt
                count(done + recorder.attempts, attempts)

            result, _ = run_task(
                task_config,
                task_seed,
                prepare=recorder.prepare,
                view=view,
                attempt_listeners=[recorder, counted],
                policy=policy,
            )
            tasks += 1
            done += recorder.attempts
            successes += recorder.successes
            if result.fault is not None:
                faults += 1
                progress(
                    f"  task {tasks} ({scene}) stopped by a fault after {recorder.attempts} attempts: "
                    f"{result.fault.describe()}"
                )
            if result.fault is None and str(result.summary["stop_reason"]).startswith("stopped by operator"):
                progress(f"stopping: {result.summary['stop_reason']} in task {tasks}")  # not on to the next bin
                break
            barren = barren + 1 if recorder.attempts == 0 else 0
            if barren >= MAX_BARREN_TASKS:
                progress(f"stopping: {barren} tasks in a row gave no attempt")
                break
            rate = done / max(time.monotonic() - started, 1e-9)
            progress(
                f"task {tasks}: {n_objects} objects, seed {task_seed}: {recorder.attempts} attempts, "
                f"{recorder.successes} single picks | total {done}/{attempts} ({successes / max(done, 1):.0%} "
                f"success), {rate:.1f} attempts/s, ETA {(attempts - done) / max(rate, 1e-9):.0f} s"
            )
    return CollectionSummary(done, successes, tasks, faults, time.monotonic() - started, Path(out_dir))
