"""The Table V protocol: its rows (methods) and columns (settings), the full and quick protocols, one run of a
(method, setting, seed), and `run_bench`, which runs a protocol into an out folder.

Every (method, setting, seed) is one whole task run by `cell.experiment.run_task`; every method sees the same
bins for a seed. A randomized setting draws the size of every fill from its range (`RangeReferee`), from a
generator seeded by the run's seed and the range, so the sizes are the same for every method.
"""

from __future__ import annotations

import dataclasses
import os
import time
import traceback
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cell.bench import parallel, records, report
from cell.bench.paper import PAPER as PAPER  # the paper's numbers, beside its rows and columns
from cell.bench.referee import RangeReferee
from cell.bench.results import BenchResult, Cell
from cell.config import CellConfig, ConfigError
from cell.experiment import configure, run_task
from cell.progress import counter
from hal.interfaces import Backend
from policy.shipped_models import shipped_model_path

BENCH_BACKENDS = ("fake", "sim")
# the models shipped with the project (trained on `cell datagen` data from the simulated cell)
DEFAULT_MODEL_IM = shipped_model_path("sim_im")
DEFAULT_MODEL_FM = shipped_model_path("sim_fm")


@dataclass(frozen=True)
class Setting:
    """One column of Table V: a task kind and a bin size (a range for the randomized task)."""

    kind: str  # "consecutive" or "randomized"
    objects_min: int
    objects_max: int
    max_attempts: int = 0  # per run; 0: the task's own limit (TaskConfig.attempt_limit)

    def __post_init__(self):
        if self.kind not in ("consecutive", "randomized"):
            raise ValueError(f"setting kind {self.kind!r} is not 'consecutive' or 'randomized'")
        if not 1 <= self.objects_min <= self.objects_max:
            raise ValueError(f"setting bin size {self.objects_min}-{self.objects_max} is not a range of >= 1")
        if self.kind == "consecutive" and self.objects_min != self.objects_max:
            raise ValueError("a consecutive setting empties one bin: give one size, not a range")

    @property
    def objects(self) -> str:
        if self.objects_min == self.objects_max:
            return f"{self.objects_min}"
        return f"{self.objects_min}-{self.objects_max}"

    @property
    def key(self) -> str:
        return f"{self.kind}-{self.objects}"


@dataclass(frozen=True)
class Method:
    """One row of Table V."""

    label: str
    policy: str  # a policy name of cell.config.POLICIES
    model: str | None = None  # "im" or "fm" for the learned policy
    recovery: bool = False


METHODS = (
    Method("DL", "dl"),
    Method("RAND", "rand"),
    Method("TFS", "tfs"),
    Method("IM", "asp", "im"),
    Method("FM", "asp", "fm"),
    Method("FM-R", "asp", "fm", recovery=True),
)

TABLE_V_SETTINGS = (
    Setting("consecutive", 5, 5),
    Setting("consecutive", 10, 10),
    Setting("consecutive", 15, 15),
    Setting("randomized", 18, 20),
    Setting("randomized", 20, 22),
    Setting("randomized", 22, 25),
)

# The paper's randomized rows pool about 30 placing attempts per cell: 6 attempts per run x the default 5 seeds
# gives as many.
FULL_RANDOMIZED_ATTEMPTS = 6
DEFAULT_SEEDS = 5
# --quick, a smoke run of every row and column (a few attempts a cell: its rates say little): one seed; a
# consecutive run stops after 3 attempts (the first, most entangled picks of each bin), a randomized run
# after 1 (one fresh bin of the range), so that the whole quick bench stays short on the sim backend too.
QUICK_SEEDS = 1
QUICK_CONSECUTIVE_ATTEMPTS = 3
QUICK_RANDOMIZED_ATTEMPTS = 1


@dataclass(frozen=True)
class Protocol:
    name: str
    settings: tuple[Setting, ...]
    seeds: tuple[int, ...]
    methods: tuple[Method, ...] = METHODS

    def describe(self) -> str:
        per = "; ".join(
            f"{s.key}: "
            + (
                f"at most {s.max_attempts} attempts per run"
                if s.max_attempts
                else "until the bin is empty (at most 3 x objects + 5 attempts)"
            )
            for s in self.settings
        )
        return f"{self.name} protocol, seeds {' '.join(map(str, self.seeds))}; {per}"


def part_of(protocol: Protocol, methods: list[str] | None, settings: list[str] | None) -> Protocol:
    """The protocol restricted to the named rows (method labels) and columns (setting keys); None: all."""

    def pick(items, names, key, what):
        if not names:
            return items
        known = {key(i): i for i in items}
        unknown = [n for n in names if n not in known]
        if unknown:
            raise ConfigError(f"--{what}: no {', '.join(unknown)} in Table V; choose from {', '.join(known)}")
        return tuple(i for i in items if key(i) in names)

    return dataclasses.replace(
        protocol,
        methods=pick(protocol.methods, methods, lambda m: m.label, "methods"),
        settings=pick(protocol.settings, settings, lambda s: s.key, "settings"),
    )


def table_v(seeds: int = DEFAULT_SEEDS) -> Protocol:
    """The whole protocol: consecutive runs empty the bin (attempt limit 3 x objects + 5)."""
    settings = tuple(
        s if s.kind == "consecutive" else dataclasses.replace(s, max_attempts=FULL_RANDOMIZED_ATTEMPTS)
        for s in TABLE_V_SETTINGS
    )
    return Protocol("full", settings, tuple(range(seeds)))


def quick(seeds: int = QUICK_SEEDS) -> Protocol:
    settings = tuple(
        dataclasses.replace(
            s, max_attempts=QUICK_CONSECUTIVE_ATTEMPTS if s.kind == "consecutive" else QUICK_RANDOMIZED_ATTEMPTS
        )
        for s in TABLE_V_SETTINGS
    )
    return Protocol("quick", settings, tuple(range(seeds)))


# ---- one run -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Job:
    method: Method
    setting: Setting
    seed: int
    config: CellConfig  # the base config: backend, cell, policy model path

    @property
    def key(self) -> tuple[str, str, int]:
        return self.method.label, self.setting.key, self.seed


def method_config(
    base: CellConfig, method: Method, setting: Setting, objects: int, model_path: str | None = None
) -> CellConfig:
    """The base config with this row's policy (and checkpoint) and this column's task."""
    if model_path:
        base = dataclasses.replace(base, policy=dataclasses.replace(base.policy, model_path=str(model_path)))
    return configure(
        base,
        policy=method.policy,
        objects=objects,
        kind=setting.kind,
        recovery=method.recovery,
        max_attempts=setting.max_attempts,
    )


_policy_cache: dict = {}


def _learned_policy(config: CellConfig):
    """One loaded checkpoint per process and model: the ASP policy keeps no state between plans."""
    from cell.factory import make_asp_policy

    key = config.policy  # frozen: one entry per checkpoint and setting of the policy
    if key not in _policy_cache:
        import torch

        torch.set_num_threads(1)  # one run per core; more threads only fight over it
        _policy_cache[key] = make_asp_policy(config)
    return _policy_cache[key]


def run_job(job: Job) -> dict:
    """One whole task; never raises (a crash is recorded, the other runs go on)."""
    started = time.monotonic()
    s = job.setting
    rng = np.random.default_rng([job.seed, s.objects_min, s.objects_max])
    first = int(rng.integers(s.objects_min, s.objects_max + 1))
    fills: list[int] = [first]
    record = {"method": job.method.label, "setting": s.key, "seed": job.seed, "bin_sizes": fills}
    try:
        config = method_config(job.config, job.method, s, first)

        def prepare(backend: Backend) -> None:
            if s.kind == "randomized" and backend.referee is not None:
                backend.referee = RangeReferee(
                    backend.referee, s.objects_min, s.objects_max, rng, fills, config.task.attempt_limit()
                )

        policy = _learned_policy(config) if job.method.policy == "asp" else None
        result, _ = run_task(config, job.seed, prepare=prepare, policy=policy)
        del fills[max(1, result.summary["attempts"]) :]  # the sizes of the bins picked from
        record.update(summary=result.summary, fault=result.summary.get("fault"), error=None)
    except Exception as crash:
        record.update(
            summary=None, fault=None, error=f"{type(crash).__name__}: {crash}\n{traceback.format_exc(limit=6)}"
        )
    record["wall_s"] = time.monotonic() - started
    return record


# ---- the whole bench ---------------------------------------------------------------------


def resolve_models(model_im: str | Path | None, model_fm: str | Path | None) -> tuple[dict, dict]:
    """({"im": path, "fm": path} of the checkpoints there, {label: why skipped}).

    A path given explicitly that does not exist is a ConfigError (a typo should not cost a whole
    bench); a default path that does not exist skips its rows.
    """
    found, skipped = {}, {}
    for key, given, default in (("im", model_im, DEFAULT_MODEL_IM), ("fm", model_fm, DEFAULT_MODEL_FM)):
        path = Path(given) if given else Path(default)
        if path.is_file():
            found[key] = path
            continue
        if given:
            raise ConfigError(f"--model-{key} {path}: no such file")
        for method in METHODS:
            if method.model == key:
                skipped[method.label] = (
                    f"no {key.upper()} checkpoint at {path} (not trained yet?); pass --model-{key} PATH"
                )
    return found, skipped


def run_bench(
    protocol: Protocol,
    base: CellConfig,
    out_dir: str | Path,
    model_im: str | Path | None = None,
    model_fm: str | Path | None = None,
    workers: int | None = None,
    emit: Callable[[str], None] = print,
    run_missing: bool = True,
    table_of: Protocol | None = None,
) -> BenchResult:
    """Run every (method, setting, seed) of the protocol, write table.md / table.csv / runs.csv / table.png.

    With `run_missing` off, nothing is run: the table is written from the finished runs in `out_dir` that
    fit the protocol (a cell with fewer seeds pools the ones it has; the notes list what is missing).
    `table_of` (a wider protocol, such as the whole of Table V) adds its rows and columns that `out_dir`
    holds finished runs of, at this protocol's seeds and conditions, to the table: a bench of one row into a
    folder of several keeps the others in its table."""
    if base.backend.name not in BENCH_BACKENDS:
        raise ConfigError(f"bench backend {base.backend.name!r}: the bench runs on {', '.join(BENCH_BACKENDS)}")
    if not protocol.seeds:
        raise ConfigError("the bench needs at least one seed")
    workers = (os.cpu_count() or 1) if workers is None else workers
    if workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {workers}")
    out_dir = Path(out_dir)
    previous = records.read_records(out_dir)
    if not run_missing and not previous:
        raise ConfigError(
            f"--table-only: {out_dir} holds no finished bench runs ({records.RECORDS_FILE}) to "
            "table: run the bench into it first"
        )
    asked = protocol
    # every row and column the table may show; those not asked for and not filled by the folder are pruned below
    protocol = dataclasses.replace(table_of, seeds=asked.seeds) if table_of else asked
    models, skipped = resolve_models(model_im, model_fm)
    skipped = {label: why for label, why in skipped.items() if label in {m.label for m in protocol.methods}}
    for label, why in skipped.items():
        if label in {m.label for m in asked.methods}:
            emit(f"{label}: skipped, {why}")
    methods = [m for m in protocol.methods if m.label not in skipped]
    for method in methods:  # load each checkpoint once here: a bad one is an error now, not in every run
        if method.model and method in asked.methods:
            _learned_policy(
                method_config(
                    base, method, protocol.settings[0], protocol.settings[0].objects_min, models[method.model]
                )
            )
    out_dir.mkdir(parents=True, exist_ok=True)

    jobs = []
    for method in methods:
        config = (
            base
            if not method.model
            else dataclasses.replace(
                base, policy=dataclasses.replace(base.policy, model_path=str(models[method.model]))
            )
        )
        jobs += [Job(method, s, seed, config) for s in protocol.settings for seed in protocol.seeds]
    # the biggest bins first: fewer workers left idle behind one long run at the end
    jobs.sort(key=lambda j: (j.setting.kind != "randomized", -j.setting.objects_max))
    conditions = {
        job.key: records.conditions(
            method_config(job.config, job.method, job.setting, job.setting.objects_min),
            job.setting,
            bool(job.method.model),
        )
        for job in jobs
    }
    is_asked = {job.key: job.method in asked.methods and job.setting in asked.settings for job in jobs}
    taken, other_conditions = [], Counter()
    for job in jobs:
        record, of_other_conditions = records.finished_run(
            previous, job.key, conditions[job.key], out_dir, is_asked[job.key]
        )
        if record:
            taken.append(record)
        if of_other_conditions:
            other_conditions[f"{job.method.label} {job.setting.key}"] += 1
    protocol, methods = _without_empty_extras(asked, protocol, methods, taken)
    cells = {(m.label, s.key): Cell(m, s) for m in methods for s in protocol.settings}
    for record in taken:
        cells[(record["method"], record["setting"])].runs.append(record)
    taken_keys = {records.run_key(r) for r in taken}
    jobs = [job for job in jobs if job.key not in taken_keys and (job.method.label, job.setting.key) in cells]
    missing = [
        job.key
        for job in sorted(jobs, key=lambda j: (methods.index(j.method), protocol.settings.index(j.setting), j.seed))
    ]
    # only what was asked runs; the rest of the table is the folder's
    jobs = [job for job in jobs if is_asked[job.key]] if run_missing else []
    emit(
        f"bench: {base.backend.name} backend, {protocol.describe()}; {len(methods)} methods, "
        f"{len(jobs)} runs on {min(workers, max(1, len(jobs)))} worker process(es)"
    )
    if taken:
        emit(f"bench: {len(taken)} finished runs taken from {out_dir / records.RECORDS_FILE}")
    code = records.code_version()  # now: the workers run the code as it is when they start
    platform = records.platform_description()
    started = time.monotonic()
    count = counter(emit)
    count(0, len(jobs))
    for done, record in enumerate(parallel.run_all(run_job, jobs, workers), 1):
        record.update(conditions=conditions[records.run_key(record)], code=code, platform=platform)
        records.append_record(out_dir, record)  # now, so that a stopped bench keeps every finished run
        cells[(record["method"], record["setting"])].runs.append(record)
        emit(f"[{done}/{len(jobs)}] {report.run_line(record)}")
        count(done, len(jobs))
    wall_s = time.monotonic() - started
    for cell in cells.values():
        cell.runs.sort(key=lambda r: r["seed"])
    result = BenchResult(protocol, base.backend.name, cells, skipped, wall_s, out_dir, taken=len(taken))
    left, why = (
        (missing, "not run (table only)")
        if not run_missing
        else ([key for key in missing if not is_asked[key]], "not asked for this time")
    )
    if left:
        seeds_left: dict[tuple[str, str], list[str]] = {}
        for label, key, seed in left:
            seeds_left.setdefault((label, key), []).append(str(seed))
        result.notes.append(
            f"{why}, so these cells pool fewer seeds: "
            + ", ".join(f"{label} {key} (seeds {' '.join(seeds)})" for (label, key), seeds in seeds_left.items())
        )
    extras = [
        f"{m.label} {s.key}"
        for m in methods
        for s in protocol.settings
        if (m not in asked.methods or s not in asked.settings) and cells[(m.label, s.key)].runs
    ]
    if extras and run_missing:  # with --table-only every cell is the folder's; the wall-time note says so
        result.notes.append("tabled from the folder's earlier runs, not asked for this time: " + ", ".join(extras))
    if other_conditions:
        result.notes.append(
            "left out, as the folder holds them under other conditions than this bench's (another "
            "config or checkpoint; name its row and column with --methods and --settings to see "
            "which): " + ", ".join(f"{cell} ({n} runs)" for cell, n in other_conditions.items())
        )
    if base.backend.name == "sim":
        result.notes.append(f"sim arm trajectory source: {base.backend.sim.trajectory_source}")
    result.notes.append("code version of the runs: " + report.runs_per_value(cells, "code", "unknown"))
    result.notes.append(
        "platform of the runs (the physics depends on it): " + report.runs_per_value(cells, "platform", "not recorded")
    )
    report.write_outputs(result)
    emit(f"bench done in {wall_s:.0f} s wall; wrote {out_dir / 'table.md'}, table.csv, runs.csv, table.png")
    return result


def _without_empty_extras(
    asked: Protocol, widened: Protocol, methods: list[Method], taken: list[dict]
) -> tuple[Protocol, list[Method]]:
    """The widened table less the rows and columns not asked for that no finished run fills."""
    labels, keys = {r["method"] for r in taken}, {r["setting"] for r in taken}
    kept = tuple(m for m in widened.methods if m in asked.methods or m.label in labels)
    settings = tuple(s for s in widened.settings if s in asked.settings or s.key in keys)
    return dataclasses.replace(widened, methods=kept, settings=settings), [m for m in methods if m in kept]
