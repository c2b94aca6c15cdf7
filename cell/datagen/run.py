"""`run_datagen`: the job's scenes not yet in the data set folder, computed in parallel, written here."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

from cell.datagen.parallel import local_results, ray_results
from cell.datagen.protocol import JobSpec
from cell.datagen.records import SceneLog, action_successes, existing_samples, lock_folder, write_scene
from cell.datagen.report import DatagenSummary, count_agreement, progress_line
from cell.progress import counter
from policy.dataset import DatasetWriter

Progress = Callable[[str], None]


def run_datagen(
    job: JobSpec,
    out_dir: str | Path,
    workers: int | None = None,
    ray_address: str | None = None,
    progress: Progress | None = None,
) -> DatagenSummary:
    """Generate the job's scenes not yet in `out_dir` (created, or continued)."""
    from cell.sim_protocol import BIN, PICK

    progress = progress or (lambda line: print(line, file=sys.stderr, flush=True))
    root = Path(out_dir)
    root.mkdir(parents=True, exist_ok=True)
    if workers is not None and workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    workers = workers or os.cpu_count() or 1
    summary = DatagenSummary(root)
    started = time.perf_counter()
    lock = lock_folder(root)
    try:
        have = existing_samples(root)
        log = SceneLog(root)
    except BaseException:
        lock.close()
        raise
    todo = [k for k in range(job.scenes) if job.scene_id(k) not in log.finished]
    summary.scenes_resumed = job.scenes - len(todo)
    where = f"Ray ({ray_address})" if ray_address else f"{min(workers, max(len(todo), 1))} local process(es)"
    progress(
        f"datagen: {len(todo)} scenes to do of {job.scenes} ({summary.scenes_resumed} done before) on {where}; "
        f"{job.objects_min}-{job.objects_max} {job.sim.harness_kind} harnesses, judge {job.judge}, "
        f"data set {root}"
    )
    count = counter(progress)
    count(0, len(todo))
    results = ray_results(job, todo, ray_address) if ray_address else local_results(job, todo, workers)
    try:
        with DatasetWriter(root) as writer:
            for i, result in enumerate(results, start=1):
                summary.statuses[result["status"]] += 1
                if result["status"] == "ok":
                    result["workspace"] = BIN.interior_xy(PICK.wall_margin_m)
                    summary.samples += write_scene(writer, result, have.get(result["scene_id"], set()))
                    summary.scenes_done += 1
                    summary.scene_wall_s.append(result["wall_s"])
                    summary.scene_cpu_s.append(result["cpu_s"])
                    summary.scene_objects.append(result["objects"])
                    summary.labels[result["label"]] += 1
                    count_agreement(summary.agreement, result["records"])
                else:
                    summary.scenes_skipped += 1
                log.append(
                    {k: v for k, v in result.items() if k not in ("frame", "records", "workspace", "contrast")}
                    | {"successes": action_successes(result.get("records", []))}
                    | (
                        {
                            "contrast": [
                                {"rank": c["grasp"]["rank"], "successes": action_successes(c["records"])}
                                for c in result["contrast"]
                            ]
                        }
                        if result.get("contrast")
                        else {}
                    )
                )
                summary.wall_s = time.perf_counter() - started
                progress(progress_line(i, len(todo), result, summary))
                count(i, len(todo))
    except KeyboardInterrupt:
        summary.interrupted = True
        progress(
            "datagen: stopped; rerun the same command to go on (a scene cut off while being written is completed then)"
        )
    finally:
        log.close()
        close = getattr(results, "close", None)
        if close:
            close()
        lock.close()
    summary.wall_s = time.perf_counter() - started
    return summary
