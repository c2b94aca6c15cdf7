"""`cell bench`: the paper's Table V protocol on the fake or the sim backend, as a table, a CSV and a plot.

Table V (section V.B): consecutive picking of 5, 10 and 15 objects (empty the bin), randomized
picking from bins of 18-20, 20-22 and 22-25 objects (reload and shuffle after every attempt), for
the baselines DL, RAND, TFS and the learned policy with the initial (IM) and final (FM) checkpoint
of active learning, FM-R being FM with the recovery module on. Every (method, setting, seed) is
one whole task run by `cell.experiment.run_task`; a cell of the table pools its seeds (all
attempts and all cell time together, `cell.experiment.pooled`). Every method sees the same bins
for a seed: seed s builds the same pile for DL as for FM.

PPH is successful picks per hour of the backend's clock. On the fake and sim backends that clock
is simulated: motion durations from the arm's trajectory source, the camera's modelled scan time
(`capture_time_s`, 1 s; the renderer's own cost is not the cell's), and the planning time measured
on the wall clock, which `behaviors/perception.py` adds through `clock.add_compute_time` (a loaded
machine lowers PPH a little; on sim the physics does not step through it, so a run of a seed picks
the same way however fast the machine plans).

The task config has one bin size; a randomized setting has a range. The bench draws the size of
every fill (the first bin and each reload) uniformly from the range, from a generator seeded by
the run's seed and the range, through a thin wrapper around the backend's referee
(`RangeReferee`); the sizes drawn are recorded in `runs.csv`.

Outputs in the out folder: `table.md` (the paper's layout, our numbers with the paper's below),
`table.csv` (one row per method x setting), `runs.csv` (one row per run, with its seed and bin
sizes), `table.png` (grouped bars of success rate and PPH, the paper's values marked) and
`runs.jsonl`, every finished run as it finishes: a bench given the same out folder again takes the runs
already there and runs only the rest (`cell.bench_records`), so the hours of a full bench can be spread
over several sittings, and more seeds added later.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import multiprocessing
import os
import sys
import time
import traceback
from collections import Counter
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cell import bench_records as records
from cell.config import CellConfig, ConfigError
from cell.experiment import configure, pooled, run_task
from cell.metrics import wilson_interval
from hal.interfaces import Backend, BinReferee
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

# The paper's Table V (real NEXTAGE cell): (success rate %, PPH, avg action complexity or None).
PAPER: dict[tuple[str, str], tuple[float, int, float | None]] = {
    ("DL", "consecutive-5"): (64.0, 128, None),
    ("DL", "consecutive-10"): (60.0, 92, None),
    ("DL", "consecutive-15"): (56.0, 108, None),
    ("RAND", "consecutive-5"): (88.0, 115, 2.3),
    ("RAND", "consecutive-10"): (92.0, 117, 2.5),
    ("RAND", "consecutive-15"): (76.0, 99, 2.8),
    ("TFS", "consecutive-5"): (96.0, 133, None),
    ("TFS", "consecutive-10"): (92.0, 127, None),
    ("TFS", "consecutive-15"): (90.0, 124, None),
    ("IM", "consecutive-5"): (84.0, 131, 0.8),
    ("IM", "consecutive-10"): (76.0, 117, 2.3),
    ("IM", "consecutive-15"): (74.0, 111, 2.9),
    ("FM", "consecutive-5"): (88.0, 156, 0.8),
    ("FM", "consecutive-10"): (88.0, 140, 2.8),
    ("FM", "consecutive-15"): (86.0, 143, 2.3),
    ("FM-R", "consecutive-5"): (89.8, 154, 0.8),
    ("FM-R", "consecutive-10"): (89.8, 142, 2.8),
    ("FM-R", "consecutive-15"): (84.4, 123, 2.9),
    ("DL", "randomized-18-20"): (46.6, 93, None),
    ("DL", "randomized-20-22"): (40.0, 80, None),
    ("DL", "randomized-22-25"): (23.3, 47, None),
    ("FM", "randomized-18-20"): (86.7, 113, 2.9),
    ("FM", "randomized-20-22"): (80.0, 112, 3.3),
    ("FM", "randomized-22-25"): (73.3, 103, 4.3),
    ("FM-R", "randomized-18-20"): (92.6, 108, 2.6),
    ("FM-R", "randomized-20-22"): (91.7, 103, 4.5),
    ("FM-R", "randomized-22-25"): (76.9, 107, 4.6),
}

# The paper's randomized rows pool about 30 placing attempts per cell (46.6 % ~ 14/30, 23.3 % ~ 7/30):
# 6 attempts per run x the default 5 seeds gives as many.
FULL_RANDOMIZED_ATTEMPTS = 6
DEFAULT_SEEDS = 5
# --quick, a smoke run of every row and column (a few attempts a cell: its rates say little): one seed; a
# consecutive run stops after 3 attempts (the first, most entangled picks of each bin), a randomized run
# after 1 (one fresh bin of the range). At 5 and 2 attempts the sim bench took 42 min on two slow cores.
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


class RangeReferee(BinReferee):
    """The backend's referee, refilling the bin to a size drawn from [low, high] on every reload.

    The runner reloads after every attempt, the last one too; with `attempt_limit` the reload after
    the last attempt is left out (settling 20-odd simulated harnesses that nobody picks from costs
    seconds a run).
    """

    def __init__(
        self, inner: BinReferee, low: int, high: int, rng: np.random.Generator, fills: list[int], attempt_limit: int = 0
    ):
        self._inner, self._low, self._high, self._rng = inner, low, high, rng
        self._attempt_limit = attempt_limit
        self.fills = fills  # every bin size so far, the first one included

    def objects_in_bin(self) -> int:
        return self._inner.objects_in_bin()

    def last_placed_count(self) -> int:
        return self._inner.last_placed_count()

    def reload_bin(self, n_objects: int) -> None:  # n_objects is the task's single size: the range replaces it
        if self._attempt_limit and len(self.fills) >= self._attempt_limit:
            return  # that was the last attempt: the run stops now
        n = int(self._rng.integers(self._low, self._high + 1))
        self.fills.append(n)
        self._inner.reload_bin(n)

    def __getattr__(self, name):  # a backend's own extras (the fake's hidden attempt records)
        return getattr(self._inner, name)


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


@dataclass
class Cell:
    method: Method
    setting: Setting
    runs: list[dict] = field(default_factory=list)

    @property
    def summaries(self) -> list[dict]:
        return [r["summary"] for r in self.runs if r["summary"] is not None]

    @property
    def errors(self) -> list[str]:
        return [r["error"] for r in self.runs if r["error"]]

    def pooled(self) -> dict:
        return pooled(self.summaries)


@dataclass
class BenchResult:
    protocol: Protocol
    backend: str
    cells: dict[tuple[str, str], Cell]
    skipped: dict[str, str]  # method label -> why
    wall_s: float
    out_dir: Path
    notes: list[str] = field(default_factory=list)
    taken: int = 0  # runs taken from the out folder's records instead of being run

    def ran(self) -> list[Method]:
        return [m for m in self.protocol.methods if m.label not in self.skipped]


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
        record, of_other_conditions = _finished_run(previous, job.key, conditions[job.key], out_dir, is_asked[job.key])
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
    for done, record in enumerate(_run_all(jobs, workers), 1):
        record.update(conditions=conditions[records.run_key(record)], code=code, platform=platform)
        records.append_record(out_dir, record)  # now, so that a stopped bench keeps every finished run
        cells[(record["method"], record["setting"])].runs.append(record)
        emit(f"[{done}/{len(jobs)}] {_run_line(record)}")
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
    result.notes.append("code version of the runs: " + _runs_per_value(cells, "code", "unknown"))
    result.notes.append(
        "platform of the runs (the physics depends on it): " + _runs_per_value(cells, "platform", "not recorded")
    )
    write_outputs(result)
    emit(f"bench done in {wall_s:.0f} s wall; wrote {out_dir / 'table.md'}, table.csv, runs.csv, table.png")
    return result


def _finished_run(
    previous: dict, key: tuple[str, str, int], expected: dict, out_dir: Path, asked: bool
) -> tuple[dict | None, bool]:
    """(the folder's finished run to take or None, whether it was left out as a run of another experiment):
    such a run is an error where it was asked for, and only left out of the table where it was not."""
    try:
        return records.reusable(previous, key, expected, out_dir), False
    except ConfigError:
        if asked:
            raise
        return None, True


def _without_empty_extras(
    asked: Protocol, widened: Protocol, methods: list[Method], taken: list[dict]
) -> tuple[Protocol, list[Method]]:
    """The widened table less the rows and columns not asked for that no finished run fills."""
    labels, keys = {r["method"] for r in taken}, {r["setting"] for r in taken}
    kept = tuple(m for m in widened.methods if m in asked.methods or m.label in labels)
    settings = tuple(s for s in widened.settings if s in asked.settings or s.key in keys)
    return dataclasses.replace(widened, methods=kept, settings=settings), [m for m in methods if m in kept]


def _runs_per_value(cells: dict, key: str, missing: str) -> str:
    """ "value (n runs), ..." of one record field over every run of the table."""
    counts = Counter(r.get(key, missing) for cell in cells.values() for r in cell.runs)
    return ", ".join(f"{v} ({n} runs)" for v, n in counts.items())


def _run_all(jobs: list[Job], workers: int):
    if workers == 1 or len(jobs) <= 1:
        for job in jobs:
            yield run_job(job)
        return
    # spawn: a fresh interpreter per worker, no forked torch or MuJoCo state
    with ProcessPoolExecutor(
        max_workers=min(workers, len(jobs)), mp_context=multiprocessing.get_context("spawn")
    ) as pool:
        futures = [pool.submit(run_job, job) for job in jobs]
        for future in as_completed(futures):
            yield future.result()


def _run_line(record: dict) -> str:
    head = f"{record['method']} {record['setting']} seed {record['seed']}"
    if record["error"]:
        return f"{head}: CRASHED {record['error'].splitlines()[0]}"
    s = record["summary"]
    tail = f"; fault {s['fault']['kind']}" if s.get("fault") else ""
    return (
        f"{head}: {s['successes']}/{s['placing_attempts']} picks in {s['attempts']} attempts, "
        f"PPH {s['pph']:.0f}, bins {'/'.join(map(str, record['bin_sizes']))}, {record['wall_s']:.1f} s{tail}"
    )


# ---- outputs ------------------------------------------------------------------------------

CSV_FIELDS = (
    "method",
    "setting",
    "task",
    "objects",
    "seeds",
    "runs",
    "crashed_runs",
    "fault_runs",
    "attempts",
    "placing_attempts",
    "successes",
    "success_rate_pct",
    "success_rate_ci95_low_pct",
    "success_rate_ci95_high_pct",
    "pph",
    "avg_action_complexity",
    "cell_time_s",
    "wall_time_s",
    "paper_success_rate_pct",
    "paper_pph",
    "paper_avg_action_complexity",
)
RUN_FIELDS = (
    "method",
    "setting",
    "seed",
    "bin_sizes",
    "attempts",
    "placing_attempts",
    "successes",
    "pph",
    "cell_time_s",
    "wall_time_s",
    "stop_reason",
    "error",
)


def table_rows(result: BenchResult) -> list[dict]:
    """One dict per method x setting that ran, the CSV's fields."""
    rows = []
    for method in result.ran():
        for setting in result.protocol.settings:
            cell = result.cells[(method.label, setting.key)]
            p = cell.pooled()
            avg = p["avg_action_complexity"]
            paper = PAPER.get((method.label, setting.key))
            low, high = wilson_interval(p["successes"], p["placing_attempts"])
            rows.append(
                {
                    "method": method.label,
                    "setting": setting.key,
                    "task": setting.kind,
                    "objects": setting.objects,
                    "seeds": " ".join(str(r["seed"]) for r in cell.runs),
                    "runs": len(cell.runs),
                    "crashed_runs": len(cell.errors),
                    "fault_runs": sum(1 for s in cell.summaries if s.get("fault")),
                    "attempts": p["attempts"],
                    "placing_attempts": p["placing_attempts"],
                    "successes": p["successes"],
                    "success_rate_pct": round(100 * p["success_rate"], 1),
                    "success_rate_ci95_low_pct": round(100 * low, 1),
                    "success_rate_ci95_high_pct": round(100 * high, 1),
                    "pph": round(p["pph"], 1),
                    "avg_action_complexity": "" if avg is None else round(avg, 2),
                    "cell_time_s": round(sum(s["sim_time_s"] for s in cell.summaries), 1),
                    "wall_time_s": round(sum(r["wall_s"] for r in cell.runs), 1),
                    "paper_success_rate_pct": "" if paper is None else paper[0],
                    "paper_pph": "" if paper is None else paper[1],
                    "paper_avg_action_complexity": "" if paper is None or paper[2] is None else paper[2],
                }
            )
    return rows


def sr_pph(success_rate_pct: float, pph: float) -> str:
    """A table cell: success rate % / PPH, as the markdown shows it."""
    return f"{success_rate_pct:.1f} / {pph:.0f}"


def write_outputs(result: BenchResult) -> None:
    rows = table_rows(result)
    _write_csv(result.out_dir / "table.csv", CSV_FIELDS, rows)
    _write_csv(result.out_dir / "runs.csv", RUN_FIELDS, _run_rows(result))
    (result.out_dir / "table.md").write_text(markdown(result, rows))
    plot(result.out_dir / "table.png", result, rows)


def _write_csv(path: Path, fields, rows) -> None:
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)


def _run_rows(result: BenchResult) -> list[dict]:
    rows = []
    for method in result.ran():
        for setting in result.protocol.settings:
            for r in result.cells[(method.label, setting.key)].runs:
                s = r["summary"] or {}
                rows.append(
                    {
                        "method": r["method"],
                        "setting": r["setting"],
                        "seed": r["seed"],
                        "bin_sizes": " ".join(map(str, r["bin_sizes"])),
                        "attempts": s.get("attempts", ""),
                        "placing_attempts": s.get("placing_attempts", ""),
                        "successes": s.get("successes", ""),
                        "pph": s.get("pph", ""),
                        "cell_time_s": s.get("sim_time_s", ""),
                        "wall_time_s": round(r["wall_s"], 2),
                        "stop_reason": s.get("stop_reason", ""),
                        "error": (r["error"] or "").splitlines()[0] if r["error"] else "",
                    }
                )
    return rows


def markdown(result: BenchResult, rows: list[dict]) -> str:
    by_cell = {(r["method"], r["setting"]): r for r in rows}
    settings = result.protocol.settings
    header = "| Method | " + " | ".join(f"{s.kind} {s.objects}" for s in settings) + " |"
    rule = "|---|" + "---|" * len(settings)
    out = io.StringIO()
    w = out.write
    w(f"# Table V on the {result.backend} backend ({result.protocol.name} protocol)\n\n")
    w(
        "Success rate % / PPH, pooled over the seeds. Below each of our rows, the paper's (real NEXTAGE "
        "cell); `-` where the paper has no number.\n\n"
    )
    w(header + "\n" + rule + "\n")
    for method in result.protocol.methods:
        if method.label in result.skipped:
            w(f"| {method.label} | " + " | ".join("not run" for _ in settings) + " |\n")
        else:
            w(f"| {method.label} | " + " | ".join(_md_cell(by_cell[(method.label, s.key)]) for s in settings) + " |\n")
        w(
            f"| {method.label} (paper) | "
            + " | ".join(
                sr_pph(*PAPER[(method.label, s.key)][:2]) if (method.label, s.key) in PAPER else "-" for s in settings
            )
            + " |\n"
        )
    w(
        "\nSuccesses / placing attempts (attempts), the success rate's 95 % interval (Wilson), average action "
        "complexity A:\n\n"
    )
    w(header + "\n" + rule + "\n")
    for method in result.ran():
        cells = []
        for s in settings:
            r = by_cell[(method.label, s.key)]
            if r["runs"] == 0:
                cells.append("no run")
                continue
            avg = "-" if r["avg_action_complexity"] == "" else f"{r['avg_action_complexity']:.1f}"
            interval = f"{r['success_rate_ci95_low_pct']:.0f}-{r['success_rate_ci95_high_pct']:.0f} %"
            cells.append(f"{r['successes']}/{r['placing_attempts']} ({r['attempts']}), {interval}, A {avg}")
        w(f"| {method.label} | " + " | ".join(cells) + " |\n")
    w("\n## Notes\n\n")
    w(f"- {result.protocol.describe()}.\n")
    w(
        "- Consecutive: the bin is emptied (or the run stops at its attempt limit); randomized: the bin is "
        "reloaded after every attempt to a size drawn from the range (sizes per run in runs.csv).\n"
    )
    w(
        "- PPH: successful picks per hour of the cell's clock: simulated motion time plus the capture and "
        "planning time measured on the wall clock. Every method sees the same bins for a seed.\n"
    )
    for note in result.notes:
        w(f"- {note}.\n")
    for label, why in result.skipped.items():
        w(f"- {label} skipped: {why}.\n")
    crashed = [(c.method.label, c.setting.key, e.splitlines()[0]) for c in result.cells.values() for e in c.errors]
    for label, key, first_line in crashed:
        w(f"- {label} {key}: a run crashed ({first_line}); the cell pools the others (`!`).\n")
    faults = [
        (c.method.label, c.setting.key, s["fault"]["kind"])
        for c in result.cells.values()
        for s in c.summaries
        if s.get("fault")
    ]
    if faults:
        w(
            f"- {len(faults)} run(s) stopped on a fault (their attempts count): "
            + ", ".join(f"{a} {b} {k}" for a, b, k in faults)
            + ".\n"
        )
    ran_now = sum(len(c.runs) for c in result.cells.values()) - result.taken
    earlier = f"; {result.taken} runs taken from {records.RECORDS_FILE}, run earlier" if result.taken else ""
    w(
        f"- Wall time {result.wall_s:.0f} s for the {ran_now} runs run now{earlier} (table.csv's wall_time_s sums "
        f"its runs' wall times).\n"
    )
    return out.getvalue()


def _md_cell(row: dict) -> str:
    if row["runs"] == row["crashed_runs"]:
        text = "no run"
    elif row["attempts"] == 0:
        text = "no attempt"  # every run stopped before its first attempt (a fault: see the notes)
    else:
        text = sr_pph(row["success_rate_pct"], row["pph"])
    return text + (" !" if row["crashed_runs"] else "")


def plot(path: Path, result: BenchResult, rows: list[dict]) -> None:
    """Grouped bars per setting, one bar per method; the paper's value as a black tick on its bar."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    settings = result.protocol.settings
    methods = result.ran()
    by_cell = {(r["method"], r["setting"]): r for r in rows}
    fig, axes = plt.subplots(2, 1, figsize=(11, 6.5), sharex=True)
    x = np.arange(len(settings))
    width = 0.8 / max(1, len(methods))
    for ax, key, paper_index, ylabel in (
        (axes[0], "success_rate_pct", 0, "success rate %"),
        (axes[1], "pph", 1, "PPH"),
    ):
        for i, method in enumerate(methods):
            offsets = x - 0.4 + width * (i + 0.5)
            ax.bar(offsets, [by_cell[(method.label, s.key)][key] for s in settings], width, label=method.label)
            paper = [
                (o, PAPER[(method.label, s.key)][paper_index])
                for o, s in zip(offsets, settings)
                if (method.label, s.key) in PAPER
            ]
            if paper:
                labelled = "paper" in ax.get_legend_handles_labels()[1]
                ax.scatter(
                    *zip(*paper), marker="_", s=180, color="black", zorder=3, label=None if labelled else "paper"
                )
        ax.set_ylabel(ylabel)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylim(0, 105)
    axes[1].set_xticks(x, [f"{s.kind}\n{s.objects}" for s in settings])
    fig.suptitle(
        f"Table V on the {result.backend} backend ({result.protocol.name}; seeds "
        f"{' '.join(map(str, result.protocol.seeds))}); black ticks: the paper"
    )
    fig.legend(
        *axes[0].get_legend_handles_labels(),
        loc="upper center",
        ncol=len(methods) + 1,
        fontsize=9,
        bbox_to_anchor=(0.5, 0.955),
        frameon=False,
    )
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---- command line -------------------------------------------------------------------------


def add_bench_command(commands) -> None:
    bench = commands.add_parser("bench", help="run the paper's Table V protocol; write table.md/.csv/.png")
    bench.add_argument(
        "--backend",
        choices=BENCH_BACKENDS,
        default=None,
        help="fake or sim (default: the config's, fake when that is nextage)",
    )
    bench.add_argument("--config", help="TOML config file for the cell (backend settings, p_thld, ...)")
    bench.add_argument(
        "--quick",
        action="store_true",
        help=f"{QUICK_SEEDS} seed, consecutive runs stop after {QUICK_CONSECUTIVE_ATTEMPTS} "
        f"attempts, randomized after {QUICK_RANDOMIZED_ATTEMPTS}",
    )
    bench.add_argument("--seeds", type=int, help=f"seeds 0..N-1 (default {DEFAULT_SEEDS}; {QUICK_SEEDS} with --quick)")
    bench.add_argument(
        "--out",
        help="output folder (default runs/bench-<time>-<backend>[-quick]); a folder "
        "that holds runs of this bench already goes on from them",
    )
    bench.add_argument("--model-im", help=f"initial ASP checkpoint (default {_shown(DEFAULT_MODEL_IM)})")
    bench.add_argument("--model-fm", help=f"final ASP checkpoint (default {_shown(DEFAULT_MODEL_FM)})")
    bench.add_argument("--workers", type=int, help="parallel runs (default: the number of cores)")
    bench.add_argument(
        "--methods", nargs="+", metavar="M", help=f"only these rows ({' '.join(m.label for m in METHODS)}; default all)"
    )
    bench.add_argument(
        "--settings",
        nargs="+",
        metavar="S",
        help=f"only these columns ({' '.join(s.key for s in TABLE_V_SETTINGS)}; default all)",
    )
    bench.add_argument(
        "--table-only",
        action="store_true",
        help="run nothing: write the table from the finished runs in --out (cells pool the seeds "
        "they have; the notes list the missing runs); rows and columns not named by --methods "
        "/ --settings show where the folder holds runs",
    )


def _shown(path: Path) -> str:
    try:
        return str(path.relative_to(records.REPO_ROOT))
    except ValueError:
        return str(path)


def run_bench_command(args) -> int:
    from cell.config import load_config

    config = load_config(args.config)
    backend = args.backend or (config.backend.name if config.backend.name in BENCH_BACKENDS else "fake")
    config = dataclasses.replace(
        config,
        backend=dataclasses.replace(config.backend, name=backend),
        run=dataclasses.replace(config.run, display=False, save_plan_images=False),
    )
    if args.seeds is not None and args.seeds < 1:
        raise ConfigError(f"--seeds must be >= 1, got {args.seeds}")
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {args.workers}")
    whole = quick(args.seeds or QUICK_SEEDS) if args.quick else table_v(args.seeds or DEFAULT_SEEDS)
    out = args.out or Path(config.run.runs_dir) / (
        f"bench-{time.strftime('%Y%m%d-%H%M%S')}-{backend}{'-quick' if args.quick else ''}"
    )
    if args.table_only and not args.out:
        raise ConfigError("--table-only writes the table of the runs in a folder: name it with --out")
    asked = part_of(whole, args.methods, args.settings)
    if args.table_only:  # the folder's table: rows and columns not named show only where its runs fill them
        asked = dataclasses.replace(
            asked, methods=asked.methods if args.methods else (), settings=asked.settings if args.settings else ()
        )
    result = run_bench(
        asked,
        config,
        out,
        args.model_im,
        args.model_fm,
        args.workers,
        emit=lambda line: print(line, flush=True),
        run_missing=not args.table_only,
        table_of=whole,
    )
    print((result.out_dir / "table.md").read_text())
    return 0 if not any(c.errors for c in result.cells.values()) else 1


if __name__ == "__main__":
    from cell.cli import main

    sys.exit(main(["bench", *sys.argv[1:]]))
