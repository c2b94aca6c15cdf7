"""`cell datagen`: ASP training data from the simulated cell, fully labelled: every action tried on the same
pile and grasp.

Scenes run in parallel over local processes, or as Ray tasks (`ray_address`). Workers only compute; the one
writer is the process that runs the job, which appends a scene's samples to the data set and then one line to
`datagen.jsonl` (what became of every scene, written last). Resumable: a rerun into the same folder skips
scenes already in that log and writes only the samples a scene still lacks.

    protocol  the job (`JobSpec`) and one fully labelled scene (`generate_scene`)
    parallel  the scenes over local worker processes or Ray tasks
    records   the data set samples of a scene, `datagen.jsonl`, the folder's lock
    report    the run's summary and its progress line per scene
    run       `run_datagen`: the job into a data set folder
"""

from cell.datagen.protocol import (
    DEFAULT_JUDGE,
    DEFAULT_OBJECTS,
    DEFAULT_SEED,
    DEFAULT_WEAR_IN_ACTIONS,
    JobSpec,
    contrast_grasps,
    generate_scene,
    grasp_entry,
)
from cell.datagen.records import LOG_NAME, SceneLog, existing_samples, write_scene
from cell.datagen.report import DatagenSummary
from cell.datagen.run import Progress, run_datagen

__all__ = [
    "DEFAULT_JUDGE",
    "DEFAULT_OBJECTS",
    "DEFAULT_SEED",
    "DEFAULT_WEAR_IN_ACTIONS",
    "LOG_NAME",
    "DatagenSummary",
    "JobSpec",
    "Progress",
    "SceneLog",
    "contrast_grasps",
    "existing_samples",
    "generate_scene",
    "grasp_entry",
    "run_datagen",
    "write_scene",
]
