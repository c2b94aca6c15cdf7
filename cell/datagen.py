"""ASP training data from the simulated cell, fully labelled: every action tried on the same pile and grasp.

One scene = one settled bin (object count drawn from a range, seed = base seed + scene number), one depth
capture, one grasp (a random one of the top FGE candidates among those that hold exactly one harness), a
saved physics state, then all seven actions of Table I from that state (`cell.sim_protocol.run_actions`).
Each (scene, grasp, action) becomes one data set sample (source "sim", the frame captured before the
grasp, success 0/1); its `extra` holds the scene's full label (the cheapest action that succeeded, or
None), every action's success and the action's own outcome.

With `contrast_grasps` K > 0 a scene also closes, from the same pre-grasp state, on up to K other top FGE
candidates that hold one harness and runs `contrast_actions` (default dl) from each: samples of the same pile
(same scene id, same frame) whose grasps differ, so a model can learn which grasp of a pile works, not only
which piles are easy (`benchmarks/sim_grasp_contrast.py` measured that grasps of one pile differ). Their
`extra` has "contrast": true, the actions run in "successes" and no full "label".

With `wear_in_picks` K > 0 a fresh pile first goes through 0..K picks (the number drawn per scene;
`cell.sim_protocol.wear_in`) before it is labelled:
a running cell's later attempts meet piles that earlier picks lifted, dragged and dropped, which a direct lift
fails more often than a fresh one (with K = 6: dl worked in 4 of 12 worn-in scenes, tfs in 10, against 79 / 88 % of
127 fresh piles; `benchmarks/results/datagen_wear_in.txt`), and a model trained on fresh piles never saw them.

Scenes run in parallel over local processes, or as Ray tasks (`ray_address`). Workers only compute; the
one writer is this process, which appends a scene's samples to the data set and then one line to
`datagen.jsonl` (what became of every scene, written last). Resumable: a rerun into the same folder skips
scenes already in that log and writes only the samples a scene still lacks (a scene recomputes
bit-identically from its seed), so nothing is duplicated.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import multiprocessing
import os
import signal
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from core.actions import ACTION_NAMES
from hal.sim.config import HARNESS_KINDS, SimConfig
from policy.dataset import INDEX_NAME, Dataset, DatasetWriter, GraspLabel, Sample
from policy.fge import FgeParams

LOG_NAME = "datagen.jsonl"
DEFAULT_SEED = 200_000  # not the benchmark bins (seeds 0..) nor `cell collect`'s (100 000..)
DEFAULT_OBJECTS = (6, 18)  # the paper's clusters: 6, 10, 12, 18 objects
DEFAULT_JUDGE = "settled"
DEFAULT_WEAR_IN_ACTIONS = ("dl", "tfs")


@dataclass(frozen=True)
class JobSpec:
    """What to generate; everything a worker needs to compute a scene (picklable)."""

    scenes: int
    objects_min: int = DEFAULT_OBJECTS[0]
    objects_max: int = DEFAULT_OBJECTS[1]
    seed: int = DEFAULT_SEED
    sim: SimConfig = field(default_factory=SimConfig)
    fge: FgeParams = field(default_factory=FgeParams)
    judge: str = DEFAULT_JUDGE
    top_k: int = 10  # the grasp is drawn among this many best FGE candidates
    max_grasp_tries: int = 4  # ... trying at most this many of them (each from the same state)
    contrast_grasps: int = 0  # other grasps of the pile labelled with `contrast_actions` (module docstring)
    contrast_actions: tuple[str, ...] = ("dl",)
    wear_in_picks: int = 0  # at most this many picks run on a fresh pile before it is labelled (see wear_in)
    wear_in_actions: tuple[str, ...] = DEFAULT_WEAR_IN_ACTIONS

    def __post_init__(self):
        from cell.sim_protocol import JUDGES

        if self.scenes < 0:
            raise ValueError(f"scenes must be >= 0, got {self.scenes}")
        if not 1 <= self.objects_min <= self.objects_max:
            raise ValueError(f"objects range must be 1 <= min <= max, got {self.objects_min}..{self.objects_max}")
        if self.judge not in JUDGES:
            raise ValueError(f"judge must be one of {', '.join(JUDGES)}, got {self.judge!r}")
        if self.top_k < 1 or self.max_grasp_tries < 1:
            raise ValueError("top_k and max_grasp_tries must be >= 1")
        if self.contrast_grasps < 0:
            raise ValueError(f"contrast grasps must be >= 0, got {self.contrast_grasps}")
        _check_actions("contrast", self.contrast_actions)
        if self.wear_in_picks < 0:
            raise ValueError(f"wear-in picks must be >= 0, got {self.wear_in_picks}")
        _check_actions("wear-in", self.wear_in_actions)

    def scene_seed(self, number: int) -> int:
        return self.seed + number

    def scene_id(self, number: int) -> str:
        """Worn-in piles are other scenes than the fresh ones of the same seed, and named apart from them."""
        worn = f"-w{self.wear_in_picks}" if self.wear_in_picks else ""
        return f"sim-{self.sim.harness_kind}-s{self.scene_seed(number)}{worn}"

    def objects(self, number: int) -> int:
        rng = np.random.default_rng([self.scene_seed(number), 23])
        return int(rng.integers(self.objects_min, self.objects_max + 1))


def _check_actions(use: str, actions: tuple[str, ...]) -> None:
    if not actions or set(actions) - set(ACTION_NAMES):
        raise ValueError(f"{use} actions must be some of {', '.join(ACTION_NAMES)}, got {', '.join(actions) or 'none'}")


# ---------------------------------------------------------------------------- one scene (in a worker)


def generate_scene(job: JobSpec, number: int) -> dict:
    """Compute scene `number` of the job: a result dict (status "ok" with frame and records, or why not)."""
    from cell.sim_protocol import (
        UNJUDGED_OUTCOMES,
        capture_grasps,
        full_label,
        grasp_in_order,
        ready_pile,
        run_actions,
        wear_in,
    )
    from hal.errors import HalError
    from hal.sim.held_features import held_harness_features
    from policy.plan import NoGraspFound

    started, cpu = time.perf_counter(), time.process_time()
    seed, n_objects = job.scene_seed(number), job.objects(number)
    result = {
        "scene": number,
        "scene_id": job.scene_id(number),
        "seed": seed,
        "objects": n_objects,
        "kind": job.sim.harness_kind,
        "judge": job.judge,
        "pid": os.getpid(),
    }

    def done(status: str, **more) -> dict:
        result.update(status=status, wall_s=time.perf_counter() - started, cpu_s=time.process_time() - cpu, **more)
        return result

    try:
        backend = ready_pile(job.sim, n_objects, seed)
    except HalError as error:
        return done("settle_failed", error=str(error))
    if job.wear_in_picks:
        try:
            result["wear_in"] = wear_in(backend, job.wear_in_picks, seed, job.wear_in_actions)
        except HalError as error:
            return done("diverged", error=f"wear-in: {error}")
        result["objects"] = backend.world.objects_in_bin()
        if not result["objects"]:
            return done("no_grasp", error="the wear-in picks emptied the bin")
    try:
        frame, grasps = capture_grasps(backend, job.fge)
    except NoGraspFound as error:
        return done("no_grasp", error=str(error))
    # a random one of the top candidates (not always the best: the learned policy chooses among them)
    rng = np.random.default_rng([seed, 29])
    order = rng.permutation(min(job.top_k, len(grasps)))[: job.max_grasp_tries]
    skipped: list[str] = []
    before_grasp = backend.snapshot()
    try:
        found = grasp_in_order(backend, grasps, [int(i) for i in order], skipped, actions=ACTION_NAMES)
    except HalError as error:
        return done("diverged", error=str(error))
    if found is None:
        return done("no_single_grasp", skipped=skipped)
    rank, pose = found
    held = held_harness_features(backend.world)  # sim-only, before any action (hal.sim.held_features)
    records = run_actions(backend, pose, judge=job.judge, measure=job.judge == "place")
    unjudged = [r["action"] for r in records if r["outcome"] in UNJUDGED_OUTCOMES]
    if unjudged:  # not a failure of the action: a scene with a hole in its label is left out whole
        return done("diverged", error=f"physics diverged or the arm could not plan in {', '.join(unjudged)}")
    contrast = contrast_grasps(backend, before_grasp, grasps, rank, job) if job.contrast_grasps else []
    return done(
        "ok",
        frame=frame,
        label=full_label(records),
        records=records,
        skipped=skipped,
        held=held,
        grasp=grasp_entry(grasps, rank),
        contrast=contrast,
    )


def grasp_entry(grasps, rank: int) -> dict:
    g = grasps[rank]
    return {
        "u_px": g.u_px,
        "v_px": g.v_px,
        "angle_image_rad": g.angle_image_rad,
        "score": g.score,
        "rank": rank + 1,
        "candidates": len(grasps),
    }


def contrast_grasps(backend, before_grasp, grasps, main_rank: int, job: JobSpec) -> list[dict]:
    """`job.contrast_actions` from up to `job.contrast_grasps` other top-FGE grasps that hold one harness, best
    FGE first, each from the pile's pre-grasp state; a grasp whose physics diverged is left out."""
    from cell.sim_protocol import UNJUDGED_OUTCOMES, close_on, run_actions
    from hal import primitives
    from hal.errors import HalError
    from hal.sim.held_features import held_harness_features

    out = []
    for i in [k for k in range(min(job.top_k, len(grasps))) if k != main_rank]:
        if len(out) == job.contrast_grasps:
            break
        backend.restore(before_grasp)
        try:
            if close_on(backend, grasps[i]) != 1:
                continue
            held = held_harness_features(backend.world)
            records = run_actions(backend, primitives.pose_of(grasps[i]), names=job.contrast_actions, judge=job.judge)
        except HalError:
            continue
        if all(r["outcome"] not in UNJUDGED_OUTCOMES for r in records):
            out.append({"grasp": grasp_entry(grasps, i), "records": records, "held": held})
    return out


def _scene_task(args) -> dict:  # a module-level function for the process pool
    job, number = args
    return generate_scene(job, number)


# ---------------------------------------------------------------------------- writing (this process only)


def _json_clean(value):
    """JSON-safe copy: NaN and numpy scalars to plain values."""
    if isinstance(value, dict):
        return {k: _json_clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_clean(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return None if not np.isfinite(value) else round(float(value), 4)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


class SceneLog:
    """`datagen.jsonl`: one line per finished scene, appended and fsynced after its samples."""

    def __init__(self, root: Path):
        self.path = root / LOG_NAME
        self.finished: dict[str, dict] = {}
        if self.path.exists():
            raw = self.path.read_bytes()
            if raw and not raw.endswith(b"\n"):  # a killed writer's torn last line: no scene yet
                with open(self.path, "r+b") as f:
                    f.truncate(raw.rfind(b"\n") + 1)
                    f.flush()
                    os.fsync(f.fileno())
                raw = raw[: raw.rfind(b"\n") + 1]
            for line in raw.splitlines():
                entry = json.loads(line)
                self.finished[entry["scene_id"]] = entry
        self._file = open(self.path, "ab")

    def append(self, entry: dict) -> None:
        self._file.write((json.dumps(_json_clean(entry), sort_keys=True) + "\n").encode())
        self._file.flush()
        os.fsync(self._file.fileno())
        self.finished[entry["scene_id"]] = entry

    def close(self) -> None:
        self._file.close()


def existing_samples(root: Path) -> dict[str, set[tuple[int, str]]]:
    """(grasp rank, action) of the samples already in the data set, per scene id (what a resumed scene must not
    write again)."""
    if not (root / INDEX_NAME).exists():
        return {}
    have: dict[str, set[tuple[int, str]]] = {}
    for record in Dataset(root):
        have.setdefault(record.scene_id, set()).add((record.extra.get("grasp_rank"), record.action))
    return have


def write_scene(writer: DatasetWriter, result: dict, already: set[tuple[int, str]]) -> int:
    """Append the scene's samples that are not in the data set yet; returns how many were written."""
    written = _write_grasp(
        writer, result, result["grasp"], result["records"], result.get("held"), already, {"label": result["label"]}
    )
    for other in result.get("contrast", []):
        written += _write_grasp(
            writer, result, other["grasp"], other["records"], other["held"], already, {"contrast": True}
        )
    return written


def _write_grasp(writer: DatasetWriter, result: dict, g: dict, records: list[dict], held, already, tag: dict) -> int:
    successes = _successes(records)
    written = 0
    for r in records:
        if (g["rank"], r["action"]) in already:
            continue
        extra = tag | {
            "outcome": r["outcome"],
            "successes": successes,
            "grasp_rank": g["rank"],
            "grasp_candidates": g["candidates"],
            "seed": result["seed"],
            "kind": result["kind"],
            "judge": r.get("judge"),
            "placed": r.get("placed"),
            "hold_n": r.get("hold_n"),
            "peak_n": r.get("peak_n"),
            "action_sim_s": r.get("action_sim_s"),
            "slipped_in": r.get("slipped_in"),
            "held": held,
        }
        if "wear_in" in result:
            extra["wear_in"] = result["wear_in"]
        for key in ("settled_success", "settled_outcome", "settled_at"):
            if key in r:
                extra[key] = r[key]
        writer.append(
            Sample(
                frame=result["frame"],
                workspace_xy_m=result["workspace"],
                grasp=GraspLabel(float(g["u_px"]), float(g["v_px"]), float(g["angle_image_rad"]), float(g["score"])),
                action=r["action"],
                success=bool(r["success"]),
                objects=result["objects"],
                source="sim",
                scene_id=result["scene_id"],
                extra=_json_clean(extra),
            )
        )
        written += 1
    return written


# ---------------------------------------------------------------------------- running a job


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
    lock = _lock(root)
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
    results = _ray_results(job, todo, ray_address) if ray_address else _local_results(job, todo, workers)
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
                    _count_agreement(summary.agreement, result["records"])
                else:
                    summary.scenes_skipped += 1
                log.append(
                    {k: v for k, v in result.items() if k not in ("frame", "records", "workspace", "contrast")}
                    | {"successes": _successes(result.get("records", []))}
                    | (
                        {
                            "contrast": [
                                {"rank": c["grasp"]["rank"], "successes": _successes(c["records"])}
                                for c in result["contrast"]
                            ]
                        }
                        if result.get("contrast")
                        else {}
                    )
                )
                summary.wall_s = time.perf_counter() - started
                progress(_progress_line(i, len(todo), result, summary))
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


def _lock(root: Path):
    """One writer per data set folder: a second `cell datagen` on it stops at once (the lock goes with us)."""
    import fcntl

    handle = open(root / ".datagen.lock", "w")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.close()
        raise RuntimeError(f"{root} is being written by another datagen run") from None
    return handle


def _count_agreement(agreement: Counter, records: list[dict]) -> None:
    for r in records:
        if r.get("judge") == "place" and "settled_success" in r:
            agreement["actions"] += 1
            agreement["agree"] += int(bool(r["settled_success"]) == bool(r["success"]))
            agreement["success"] += int(bool(r["success"]))
            if r.get("settled_at") is not None:  # settled before the place ended: the time it saves
                agreement["early_" + ("success" if r["settled_success"] else "failure")] += 1


def _successes(records: list[dict]) -> dict[str, int]:
    return {r["action"]: int(bool(r["success"])) for r in records}


def _progress_line(i: int, total: int, result: dict, s: DatagenSummary) -> str:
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


def _local_results(job: JobSpec, todo: list[int], workers: int) -> Iterator[dict]:
    if workers == 1 or len(todo) <= 1:
        return (generate_scene(job, k) for k in todo)
    # spawn: workers start clean (no copied MuJoCo or OpenMP state); each computes whole scenes
    pool = multiprocessing.get_context("spawn").Pool(min(workers, len(todo)), initializer=_ignore_interrupts)
    return _PoolResults(pool, pool.imap_unordered(_scene_task, [(job, k) for k in todo], chunksize=1))


def _ignore_interrupts() -> None:
    """Ctrl-C is for the writer (it stops the pool), not a traceback from every worker."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class _PoolResults:
    def __init__(self, pool, iterator):
        self._pool, self._iterator = pool, iterator

    def __iter__(self):
        return self._iterator

    def close(self) -> None:
        self._pool.terminate()
        self._pool.join()


def _ray_results(job: JobSpec, todo: list[int], address: str) -> Iterable[dict]:
    """The same scenes as Ray tasks (one CPU each), results as they finish; `address`: a cluster's address,
    `auto` (the running cluster) or `local` (start a Ray instance on this machine). Every node needs this
    package installed (as the workers import it)."""
    try:
        import ray
    except ImportError:
        raise RuntimeError("--ray-address needs Ray: pip install 'harness-cell[ray]'") from None
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(
            address=None if address == "local" else address,
            include_dashboard=False,
            log_to_driver=False,
            configure_logging=False,
        )
    task = ray.remote(num_cpus=1)(generate_scene)
    job_ref = ray.put(job)
    in_flight_max = max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))
    pending, queue = [], list(todo)
    try:
        while queue or pending:
            while queue and len(pending) < in_flight_max:
                pending.append(task.remote(job_ref, queue.pop(0)))
            ready, pending = ray.wait(pending, num_returns=1)
            yield ray.get(ready[0])
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        if started_here:
            ray.shutdown()


# ---------------------------------------------------------------------------- command line


def add_datagen_command(commands) -> None:
    p = commands.add_parser("datagen", help="simulated ASP data, fully labelled: all seven actions per scene and grasp")
    p.add_argument("--out", required=True, help="data set folder (created, or continued: finished scenes are skipped)")
    p.add_argument(
        "--scenes",
        type=int,
        required=True,
        help="scenes in the job (scene k has seed SEED + k); a rerun does only the missing ones",
    )
    p.add_argument(
        "--objects",
        type=int,
        nargs=2,
        metavar=("MIN", "MAX"),
        default=list(DEFAULT_OBJECTS),
        help="object count per scene, drawn uniformly in [MIN, MAX] (default: 6 18, the paper's clusters)",
    )
    p.add_argument("--kind", choices=sorted(HARNESS_KINDS), help="harness kind (default: the config's, training)")
    p.add_argument(
        "--judge",
        choices=("settled", "place"),
        default=DEFAULT_JUDGE,
        help="settled (default): watch each place and stop it once its outcome is settled; place: every "
        "place to its end, the referee's label, and the summary gives the settled judgement's "
        "agreement with it (cell.sim_protocol)",
    )
    p.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    p.add_argument(
        "--ray-address",
        metavar="ADDR",
        help="run the scenes as Ray tasks: a cluster address, auto (the running cluster) or local",
    )
    p.add_argument(
        "--contrast-grasps",
        type=int,
        default=0,
        metavar="K",
        help="also label up to K other top FGE grasps of each pile with --contrast-actions, from the same "
        "state (default 0: one grasp per pile)",
    )
    p.add_argument(
        "--contrast-actions",
        nargs="+",
        default=["dl"],
        choices=list(ACTION_NAMES),
        metavar="ACTION",
        help="the actions tried at the contrast grasps (default: dl)",
    )
    p.add_argument(
        "--wear-in-picks",
        type=int,
        default=0,
        metavar="K",
        help="run up to K picks (drawn per scene) on each fresh pile before labelling it, so the data also "
        "holds piles a running cell has worked on (default 0: fresh piles only)",
    )
    p.add_argument(
        "--wear-in-actions",
        nargs="+",
        default=list(DEFAULT_WEAR_IN_ACTIONS),
        choices=list(ACTION_NAMES),
        metavar="ACTION",
        help="the actions the wear-in picks draw from (default: dl tfs)",
    )
    p.add_argument("--seed", type=int, default=DEFAULT_SEED, help=f"seed of scene 0 (default {DEFAULT_SEED})")
    p.add_argument("--config", help="cell TOML config: its [backend.sim] and [fge] settings")


def run_datagen_command(args) -> int:
    from cell.config import load_config

    config = load_config(args.config)
    sim = config.backend.sim if args.kind is None else dataclasses.replace(config.backend.sim, harness_kind=args.kind)
    try:
        job = JobSpec(
            scenes=args.scenes,
            objects_min=args.objects[0],
            objects_max=args.objects[1],
            seed=args.seed,
            sim=sim,
            fge=config.fge_params(),
            judge=args.judge,
            contrast_grasps=args.contrast_grasps,
            contrast_actions=tuple(args.contrast_actions),
            wear_in_picks=args.wear_in_picks,
            wear_in_actions=tuple(args.wear_in_actions),
        )
        with _stop_on_sigterm():
            summary = run_datagen(job, args.out, workers=args.workers, ray_address=args.ray_address)
    except (ValueError, RuntimeError) as bad:
        print(f"datagen: {bad}", file=sys.stderr)
        return 2
    print("\n".join(summary.lines()))
    return 0


@contextlib.contextmanager
def _stop_on_sigterm():
    """`kill` stops a long run as Ctrl-C does: the pool stops, the summary prints, and a rerun completes a scene
    cut off while being written (without this the writer dies at once and every worker prints a broken pipe)."""

    def stop(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
