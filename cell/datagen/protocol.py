"""One fully labelled scene of simulated ASP training data: every action tried on the same pile and grasp.

One scene = one settled bin (object count drawn from a range, seed = base seed + scene number), one depth
capture, one grasp (a random one of the top FGE candidates among those that hold exactly one harness), a
saved physics state, then all seven actions of Table I from that state (`cell.sim_protocol.run_actions`).
Each (scene, grasp, action) becomes one data set sample (source "sim", the frame captured before the
grasp, success 0/1); its `extra` holds the scene's full label (the cheapest action that succeeded, or
None), every action's success and the action's own outcome.

With `contrast_grasps` K > 0 a scene also closes, from the same pre-grasp state, on up to K other top FGE
candidates that hold one harness and runs `contrast_actions` (default dl) from each: samples of the same pile
(same scene id, same frame) whose grasps differ, so a model can learn which grasp of a pile works, not only
which piles are easy. Their `extra` has "contrast": true, the actions run in "successes" and no full "label".

With `wear_in_picks` K > 0 a fresh pile first goes through 0..K picks (the number drawn per scene;
`cell.sim_protocol.wear_in`) before it is labelled: a running cell's later attempts meet piles that earlier
picks lifted, dragged and dropped, which a model trained on fresh piles never saw.

A scene is computed in a worker from its job and number alone, so it recomputes bit-identically from its seed.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

import numpy as np

from core.actions import ACTION_NAMES
from hal.sim.config import SimConfig
from policy.fge import FgeParams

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
