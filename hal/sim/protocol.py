"""The paper's data-collection protocol on the simulated cell, shared by `benchmarks/sim_actions.py` and
`cell datagen`.

One trial: a settled pile, one depth capture, an FGE grasp that holds exactly one harness (approach,
descend, close), a saved physics state, then every action of Table I from that same state: lift, helix,
spin, a 0.5 s hold (the force check's still window), then the outcome.

How the outcome is judged (`judge`):

- ``"place"``: the whole place motion and the carry into the output bin; success = the referee counts
  exactly one harness delivered (`hal.sim.delivery`). The reference label, about 8 s of physics per action.
- ``"hold"``: judged from the physics right after the hold, without the place (`settled_outcome`): the grip
  still holds, nothing else hangs from or is lifted with the held harness (no contact with another harness
  clear above the pile, no other harness moving or raised), the held one clear of the pile, and its load
  no more than its own weight. Its agreement with ``"place"`` is measured by `cell datagen --measure-agreement`.

`run_actions` runs several actions from one saved state; with `share_prefixes` the phases that two actions
have in common are run once (every action starts with the same lift; `hs` is `h` and a spin, and so on)
and later ones start from a snapshot of the earlier one. Snapshots replay bit-identically, so the labels do
not change, only the wall time.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from hal import primitives
from hal.errors import HalError
from hal.geometry import BinGeometry, GripperGeometry
from hal.sim.delivery import share_outside_bin
from hal.types import Motion, MotionState, TcpPose
from policy.actions import ACTIONS, Action, action_by_name, nominal_phase_durations_s
from policy.baselines import detect_grasps_in
from policy.fge import FgeParams
from policy.observation import CameraModel, DepthFrame
from policy.plan import GraspCandidate, NoGraspFound

CAMERA = CameraModel.looking_down(400, 440, 909.0, (0.525, 0.065, 1.0))
BIN = BinGeometry(center_x_m=0.525, center_y_m=0.065)
HAND = GripperGeometry()
PICK = primitives.PickGeometry()
HELIX = primitives.HelixParams()
HOLD_S = 0.5  # the force check's still window
MAX_GRASP_TRIES = 4
JUDGES = ("place", "settled", "hold")
GRAVITY_M_S2 = 9.81

# The hold judgement's thresholds (see `settled_outcome`); chosen on measured agreement with the place.
CLEAR_ABOVE_RIM_M = 0.02  # a contact between the held harness and another this far above the rim: hooked
RAISED_M = 0.03  # another harness whose top rose this much since the grasp was lifted with the held one
MOVING_M_S = 0.05  # ... or still moves this fast after the hold
LOAD_OVER_WEIGHT = 1.3  # held load above this many times the harness's own weight: it pulls on something


def workspace() -> tuple[float, float, float, float]:
    m = PICK.wall_margin_m
    return (BIN.center_x_m - BIN.size_x_m / 2 + m, BIN.center_x_m + BIN.size_x_m / 2 - m,
            BIN.center_y_m - BIN.size_y_m / 2 + m, BIN.center_y_m + BIN.size_y_m / 2 - m)


def run_motion(backend, motion: Motion, step_s: float = 0.05) -> None:
    backend.arm.start_motion(motion)
    while backend.arm.poll_motion().state is MotionState.RUNNING:
        backend.clock.sleep(step_s)


# ---------------------------------------------------------------------------- grasping

def capture_grasps(backend, fge: FgeParams | None = None) -> tuple[DepthFrame, list[GraspCandidate]]:
    """One depth capture and its FGE candidates, best first (raises NoGraspFound)."""
    frame = backend.camera.capture(3.0)
    return frame, detect_grasps_in(frame, fge or FgeParams(), workspace())


def close_on(backend, candidate: GraspCandidate) -> int:
    """Approach, descend and close on one candidate; returns how many harnesses the fingers hold."""
    pose = grasp_pose(candidate)
    run_motion(backend, primitives.approach(backend.arm.tcp_pose(), pose, PICK))
    run_motion(backend, primitives.descend(pose))
    backend.gripper.close()
    while backend.gripper.is_moving():
        backend.clock.sleep(0.05)
    return len(backend.world.held_ids())


def grasp_pose(candidate: GraspCandidate) -> TcpPose:
    return TcpPose(candidate.x_m, candidate.y_m, candidate.z_m, candidate.yaw_rad)


def grasp_in_order(backend, grasps, order, skipped: list | None = None) -> tuple[int, TcpPose] | None:
    """Close on `grasps[i]` for i in `order` (each from the same state) until the fingers hold exactly one
    harness: (i, pose), the gripper closed on it. Grasps that close on nothing or on two harnesses at once
    are tried no further (no action can make those a single pick) and noted in `skipped`."""
    start = backend.snapshot()
    for i in order:
        backend.restore(start)
        held = close_on(backend, grasps[i])
        if held == 1:
            return i, grasp_pose(grasps[i])
        if skipped is not None:
            skipped.append("empty" if held == 0 else "double")
    return None


def grasp_pile(backend, skipped: list | None = None) -> TcpPose | None:
    """Capture, then close on FGE grasps best first (at most MAX_GRASP_TRIES) until one holds exactly one."""
    try:
        _, grasps = capture_grasps(backend)
    except NoGraspFound:
        return None
    found = grasp_in_order(backend, grasps, range(min(MAX_GRASP_TRIES, len(grasps))), skipped)
    return None if found is None else found[1]


# ---------------------------------------------------------------------------- judging

@dataclass
class HoldState:
    """What the physics shows at the end of the hold, for the hold judgement (and its measurement)."""

    holding: bool  # the grip still holds the harness (it did not slip)
    held_share_out: float  # share of the held harness's length outside the bin volume
    held_bottom_z_m: float  # lowest point of the held harness
    hooked_contacts: int  # contacts between the held harness and another one clear above the rim
    raised_m: float  # largest rise of another harness's top since the grasp
    others_speed_m_s: float  # fastest other harness
    others_share_out: float  # largest share of another harness outside the bin volume
    load_ratio: float  # held load / the harness's own weight

    def as_dict(self) -> dict:
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in self.__dict__.items()}


def pile_tops(world) -> np.ndarray:
    """Highest point of every harness (list index order); the reference for `raised_m`."""
    return np.array([segment_points(world, i)[:, 2].max() for i in range(len(world.harnesses))])


def segment_points(world, index: int) -> np.ndarray:
    starts, ends = world.segment_ends(index)
    return np.vstack([starts, ends])


def hold_state(world, tops_at_grasp: np.ndarray) -> HoldState:
    b = world.bin_geometry
    rim_z = b.floor_z_m + b.wall_height_m
    held = world.held_indices()
    others = [i for i in world.in_bin_indices() if i not in held]
    if not held:
        return HoldState(False, 0.0, math.nan, 0, 0.0, world.max_speed_m_s(others), 0.0, 0.0)
    target = held[0]
    points = segment_points(world, target)
    d, geom_harness = world.data, world.scene.geom_harness
    hooked = 0
    for k in range(d.ncon):
        c = d.contact[k]
        a, bb = geom_harness[c.geom1], geom_harness[c.geom2]
        if c.dist <= 0 and a >= 0 and bb >= 0 and a != bb and target in (a, bb) and c.pos[2] > rim_z + CLEAR_ABOVE_RIM_M:
            hooked += 1
    tops = pile_tops(world)
    raised = max((float(tops[i] - tops_at_grasp[i]) for i in others), default=0.0)
    weight = world.harness(target).mass_kg * GRAVITY_M_S2
    return HoldState(True, share_outside_bin(world, target), float(points[:, 2].min()), hooked, raised,
                     world.max_speed_m_s(others), max((share_outside_bin(world, i) for i in others), default=0.0),
                     float(np.linalg.norm(world.load_n)) / weight)


def settled_outcome(state: HoldState) -> tuple[bool, str]:
    """(success, outcome) judged at the end of the hold; outcome in single | slipped | hooked | dragged | loaded."""
    if not state.holding:
        return False, "slipped"
    if state.hooked_contacts > 0:
        return False, "hooked"
    if state.raised_m > RAISED_M or state.others_speed_m_s > MOVING_M_S or state.others_share_out > 0.0:
        return False, "dragged"
    if state.load_ratio > LOAD_OVER_WEIGHT:
        return False, "loaded"
    return True, "single"


# ---------------------------------------------------------------------------- actions

@dataclass
class _Run:
    """Bookkeeping of one action while it runs (possibly continued from another's snapshot)."""

    name: str
    wall_s: float = 0.0
    sim_s: float = 0.0
    extra: dict = field(default_factory=dict)


def _timed(backend, run: _Run, motion_maker) -> None:
    wall, sim = time.perf_counter(), backend.clock.now()
    run_motion(backend, motion_maker())
    run.wall_s += time.perf_counter() - wall
    run.sim_s += backend.clock.now() - sim


def _action_phases(backend, grasp: TcpPose, action: Action):
    """The motions of an action in order: (phase key, maker); the key names what two actions share."""
    lift_s, helix_s, spin_s = nominal_phase_durations_s(action)
    phases = [(("lift", lift_s), lambda: primitives.lift(grasp, HELIX, lift_s))]
    if action.has_helix:
        phases.append((("helix", action.helix_angle_rad, helix_s),
                       lambda: primitives.helix_motion(backend.arm.tcp_pose(), HELIX, action, helix_s)))
    if action.has_spin:
        phases.append((("spin", action.spin_angle_rad, spin_s),
                       lambda: primitives.spin_motion(backend.arm.tcp_pose(), action, spin_s)))
    return phases


def place_verdict(world) -> tuple[bool, str] | None:
    """The outcome, if it is already settled while the place motion carries the harness off, else None.

    Settled failure: the harness slipped out of the fingers (never a single pick after that), or another
    harness has more than `dragged_share` of its length out of the bin. Settled success: the whole held
    harness is out of the bin volume and no part of any other one is (nothing can hook on it any more).
    """
    record = world.attempt
    held = world.held_indices()
    if not held or (record is not None and record.disposition == "slipped"):
        return False, "slipped"
    others = [share_outside_bin(world, i) for i in world.in_bin_indices() if i not in held]
    worst = max(others, default=0.0)
    if worst > world.config.dragged_share:
        return False, "dragged"
    if worst == 0.0 and share_outside_bin(world, held[0]) >= 1.0:
        return True, "single"
    return None


def _place(backend, stop_when_settled: bool, step_s: float = 0.05):
    """Run the place motion, watching `place_verdict`: (first verdict or None, share of the place run)."""
    backend.arm.start_motion(primitives.place(backend.arm.tcp_pose(), PICK))
    while True:
        progress = backend.arm.poll_motion()
        if progress.state is not MotionState.RUNNING:
            return None, 1.0
        verdict = place_verdict(backend.world)
        if verdict is not None:
            if stop_when_settled:
                backend.arm.stop()
                return verdict, progress.fraction
            run_motion_to_end(backend, step_s)
            return verdict, progress.fraction
        backend.clock.sleep(step_s)


def run_motion_to_end(backend, step_s: float = 0.05) -> None:
    while backend.arm.poll_motion().state is MotionState.RUNNING:
        backend.clock.sleep(step_s)


def _finish(backend, run: _Run, judge: str, tops_at_grasp: np.ndarray | None, measure: bool) -> dict:
    """Hold, then judge: from the physics at once ("hold"), by the place watched until its outcome is
    settled ("settled"), or by the whole place and the referee ("place"). With `measure` (judge "place")
    the record also holds what the two early judgements said, from the same run."""
    wall = time.perf_counter()
    backend.clock.sleep(HOLD_S)
    hold_n = float(backend.wrist.read(0.2).force_magnitude_n)
    record = {"action": run.name, "hold_n": hold_n, "action_sim_s": run.sim_s, "action_wall_s": run.wall_s,
              "judge": judge}
    if judge == "hold" or measure:
        state = hold_state(backend.world, tops_at_grasp)
        hold_success, hold_outcome = settled_outcome(state)
        record.update({"hold_state": state.as_dict(), "hold_success": hold_success, "hold_outcome": hold_outcome})
    if judge == "hold":
        record.update({"success": hold_success, "outcome": hold_outcome, "placed": None,
                       "peak_n": backend.world.attempt.peak_pull_n})
    else:
        verdict, fraction = _place(backend, stop_when_settled=judge == "settled")
        if judge == "settled" and verdict is not None:
            success, outcome = verdict
            record.update({"success": success, "outcome": outcome, "placed": None, "settled_at": round(fraction, 3),
                           "peak_n": backend.world.attempt.peak_pull_n})
        else:
            backend.gripper.open()
            attempt = backend.referee.last_attempt()
            placed = backend.referee.last_placed_count()
            record.update({"success": placed == 1 and attempt.outcome == "single", "placed": placed,
                           "outcome": attempt.outcome, "peak_n": attempt.peak_pull_n})
            if measure:
                record["settled_success"] = record["success"] if verdict is None else verdict[0]
                record["settled_outcome"] = record["outcome"] if verdict is None else verdict[1]
                record["settled_at"] = None if verdict is None else round(fraction, 3)
    record["judge_wall_s"] = time.perf_counter() - wall
    return record


def run_action(backend, grasp: TcpPose, name: str, judge: str = "place", measure: bool = False) -> dict:
    """One action from the current state (the gripper closed on one harness), judged as `judge` says.

    The record: action, success, outcome, placed (None when judged early), hold_n, peak_n, action_sim_s,
    action_wall_s, judge_wall_s; with `measure` (judge "place") also hold_success / settled_success: what
    the early judgements said in the same run."""
    _check_judge(judge, measure)
    tops = pile_tops(backend.world)
    run = _Run(name)
    for _, maker in _action_phases(backend, grasp, action_by_name(name)):
        _timed(backend, run, maker)
    return _finish(backend, run, judge, tops, measure)


def _check_judge(judge: str, measure: bool) -> None:
    if judge not in JUDGES:
        raise ValueError(f"judge must be one of {', '.join(JUDGES)}, got {judge!r}")
    if measure and judge != "place":
        raise ValueError("measuring the early judgements needs the full place (judge 'place')")


def diverged_record(name: str, error: Exception) -> dict:
    return {"action": name, "success": False, "placed": 0, "outcome": "diverged", "peak_n": float("nan"),
            "error": str(error)}


def run_actions(backend, grasp: TcpPose, names=None, judge: str = "place", share_prefixes: bool = True,
                measure: bool = False) -> list[dict]:
    """Every action in `names` (default: all of Table I) from the current state (the gripper closed on one
    harness), one record each in the order of `names`. A diverged physics state fails that action only
    (outcome "diverged"). With `share_prefixes` the common phases run once (see the module docstring)."""
    _check_judge(judge, measure)
    names = list(names or [a.name for a in ACTIONS])
    saved = backend.snapshot()
    tops = pile_tops(backend.world)
    records: dict[str, dict] = {}
    if not share_prefixes:
        for name in names:
            backend.restore(saved)
            try:
                records[name] = run_action(backend, grasp, name, judge, measure)
            except HalError as error:
                records[name] = diverged_record(name, error)
        return [records[n] for n in names]
    # a tree of phases: the state after each distinct phase prefix, with the time spent reaching it
    reached: dict[tuple, tuple] = {(): (saved, 0.0, 0.0)}
    for name in names:
        phases = _action_phases(backend, grasp, action_by_name(name))
        keys = tuple(key for key, _ in phases)
        depth = max(k for k in range(len(keys) + 1) if keys[:k] in reached)
        state, wall_s, sim_s = reached[keys[:depth]]
        run = _Run(name, wall_s, sim_s)
        try:
            backend.restore(state)
            for k in range(depth, len(keys)):
                _timed(backend, run, phases[k][1])
                reached[keys[:k + 1]] = (backend.snapshot(), run.wall_s, run.sim_s)
            records[name] = _finish(backend, run, judge, tops, measure)
        except HalError as error:
            records[name] = diverged_record(name, error)
    return [records[n] for n in names]


def full_label(records: list[dict]) -> str | None:
    """The cheapest action that succeeded (lowest complexity), or None when none did."""
    wins = [action_by_name(r["action"]) for r in records if r["success"]]
    return min(wins, key=lambda a: a.complexity).name if wins else None
