"""The paper's data-collection protocol on the simulated cell, shared by `benchmarks/sim_actions.py` and
`cell datagen`.

One trial: a settled pile, one depth capture, an FGE grasp that holds exactly one harness (approach,
descend, close), a saved physics state, then every action of Table I from that same state: lift, helix,
spin, a 0.5 s hold (the force check's still window), then the place and its judgement.

How the outcome is judged (`judge`):

- ``"place"``: the whole place motion and the carry into the output bin; success = the referee counts
  exactly one harness delivered (`hal.sim.delivery`). The reference label: 8 s of physics per action.
- ``"settled"``: the same place, watched every 0.05 s (`PlaceWatch`) and stopped as soon as its outcome is
  settled; where it never is, the place runs to the end and the referee judges as above. Settled success:
  for 0.15 s the held harness touches no other harness, no other one has more than the referee's
  `dragged_share` out of the bin and all are still (nothing hooked on it, nothing dragged along). Settled
  failure: the harness slipped out of the fingers, or another one hangs beyond the bin walls by more than
  30 % of its length and more than `dragged_share`. With `measure`, a
  "place" run also says what the settled judgement would have said (`settled_success`), from the same run:
  the agreement figure. The hold alone cannot be judged: the held harness's tail still lies in the pile.

`run_actions` runs several actions from one saved state; with `share_prefixes` the phases two actions have
in common run once (every action starts with the same lift; `hs` is `h` and a spin, `fs` is `f` and a
spin, `tfs` is `tf` and a spin) and later ones start from a snapshot of the earlier one. Snapshots replay
bit-identically, so the records do not change, only the wall time.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from cell.config import CellConfig
from cell.factory import camera_model
from core.actions import ACTIONS, DIRECT_LIFT, Action, action_by_name, nominal_phase_durations_s
from core.observation import DepthFrame
from core.poses import TcpPose
from hal import primitives
from hal.errors import HalError, Unreachable
from hal.sim import SimConfig, build_sim_backend
from hal.sim.delivery import share_outside_bin
from hal.types import Motion, MotionState
from policy.baselines import detect_grasps_in
from policy.fge import FgeParams
from policy.plan import GraspCandidate, NoGraspFound

# The cell's default geometry: the protocol measures the cell that `cell run` builds
_DEFAULTS = CellConfig()
CAMERA = camera_model(_DEFAULTS)
BIN = _DEFAULTS.bin
HAND = _DEFAULTS.hand.geometry()


def ready_pile(config: SimConfig, n_objects: int, seed: int):
    """A fresh settled pile in the protocol's cell: the sim backend connected, its wrist biased (the gripper
    is empty and still, so this load is zero). Raises HalError when the pile does not settle."""
    backend = build_sim_backend(config, CAMERA, BIN, HAND, n_objects, seed)
    backend.connect()
    backend.wrist.set_bias()
    return backend


PICK = _DEFAULTS.pick
HELIX = _DEFAULTS.helix
HOLD_S = 0.5  # the force check's still window
MAX_GRASP_TRIES = 4
JUDGES = ("place", "settled")
POLL_S = 0.05  # motions are polled (and a place watched) this often

# The settled judgement (`PlaceWatch`); `cell datagen --judge place` records its agreement with the
# referee (docs/simulation.md)
CLEAR_POLLS = 3  # the held harness touches no other one for this many polls in a row ...
STILL_M_S = 0.05  # ... while no other one moves faster than this
BEYOND_WALLS_SHARE = 0.3  # another harness with more than this share of its length beyond the walls: dragged out


def run_motion(backend, motion: Motion, step_s: float = POLL_S) -> None:
    backend.arm.start_motion(motion)
    while backend.arm.poll_motion().state is MotionState.RUNNING:
        backend.clock.sleep(step_s)


# ---------------------------------------------------------------------------- grasping


def capture_grasps(backend, fge: FgeParams | None = None) -> tuple[DepthFrame, list[GraspCandidate]]:
    """One depth capture and its FGE candidates, best first (raises NoGraspFound)."""
    frame = backend.camera.capture(3.0)
    return frame, detect_grasps_in(frame, fge or FgeParams(), BIN.interior_xy(PICK.wall_margin_m))


def close_on(backend, candidate: GraspCandidate) -> int:
    """Approach, descend and close on one candidate; returns how many harnesses the fingers hold."""
    pose = primitives.pose_of(candidate)
    run_motion(backend, primitives.approach(backend.arm.tcp_pose(), pose, PICK))
    run_motion(backend, primitives.descend(pose))
    backend.gripper.close()
    while backend.gripper.is_moving():
        backend.clock.sleep(POLL_S)
    return len(backend.world.held_ids())


def grasp_in_order(
    backend,
    grasps,
    order,
    skipped: list | None = None,
    avoid_parts: tuple[str, ...] = (),
    actions: tuple[str, ...] = (),
) -> tuple[int, TcpPose] | None:
    """Close on `grasps[i]` for i in `order` (each from the same state) until the fingers hold exactly one
    harness: (i, pose), the gripper closed on it. Grasps that close on nothing or on two harnesses at once
    are tried no further (no action can make those a single pick) and noted in `skipped`, as are grasps the
    arm cannot plan its way to, or plan one of `actions` from ("unreachable", checked before anything
    moves: every action of a trial runs from the same grasp), and grasps whose held part
    (`SimWorld.held_part`) is one of `avoid_parts` (a sim-only reference, not the protocol)."""
    start = backend.snapshot()
    for i in order:
        backend.restore(start)
        try:
            if any(backend.arm.pick_problem(pick_steps(grasps[i], name)) for name in actions):
                raise Unreachable("arm", "an action of the trial does not plan from this grasp")
            held = close_on(backend, grasps[i])
        except Unreachable:
            if skipped is not None:
                skipped.append("unreachable")
            continue
        part = backend.world.held_part()
        if held == 1 and part not in avoid_parts:
            return i, primitives.pose_of(grasps[i])
        if skipped is not None:
            skipped.append("empty" if held == 0 else "double" if held > 1 else part)
    return None


def grasp_pile(
    backend, skipped: list | None = None, avoid_parts: tuple[str, ...] = (), actions: tuple[str, ...] = ()
) -> TcpPose | None:
    """Capture, then close on FGE grasps best first (at most MAX_GRASP_TRIES, or every candidate when some
    parts are avoided) until one holds exactly one harness, by none of `avoid_parts`, from which every one
    of `actions` plans."""
    try:
        _, grasps = capture_grasps(backend)
    except NoGraspFound:
        return None
    tries = len(grasps) if avoid_parts else min(MAX_GRASP_TRIES, len(grasps))
    found = grasp_in_order(backend, grasps, range(tries), skipped, avoid_parts, actions)
    return None if found is None else found[1]


def pick_steps(candidate: GraspCandidate, action_name: str) -> primitives.PickSteps:
    """The whole attempt of one action from one grasp, as the cell would plan it."""
    return primitives.PickSteps(
        primitives.pose_of(candidate), action_by_name(action_name), HELIX, PICK, (BIN.center_x_m, BIN.center_y_m)
    )


# ---------------------------------------------------------------------------- judging


def touching(world, index: int) -> int:
    """Contacts between harness `index` and any other harness now."""
    return len(world.contact_partners(index))


class PlaceWatch:
    """Watches a place, poll by poll: `update(world)` gives (success, outcome) once the outcome is settled."""

    def __init__(self):
        self.clear_polls = 0

    def update(self, world) -> tuple[bool, str] | None:
        record = world.attempt
        held = world.held_indices()
        if not held or (record is not None and record.disposition == "slipped"):
            return False, "slipped"
        target = held[0]
        others = [i for i in world.in_bin_indices() if i not in held]
        dragged_share = world.config.dragged_share
        beyond_walls = max(BEYOND_WALLS_SHARE, dragged_share)
        if any(share_outside_bin(world, i, above_rim_counts=False) > beyond_walls for i in others):
            return False, "dragged"
        clear = (
            touching(world, target) == 0
            and world.max_speed_m_s(others) < STILL_M_S
            and all(share_outside_bin(world, i) <= dragged_share for i in others)
        )
        self.clear_polls = self.clear_polls + 1 if clear else 0
        if self.clear_polls >= CLEAR_POLLS:
            return True, "single"
        return None


# ---------------------------------------------------------------------------- actions


@dataclass
class _Run:
    """Bookkeeping of one action while it runs (possibly continued from another's snapshot)."""

    name: str
    wall_s: float = 0.0
    sim_s: float = 0.0


def _timed(backend, run: _Run, motion_maker) -> None:
    wall, sim = time.perf_counter(), backend.clock.now()
    run_motion(backend, motion_maker())
    run.wall_s += time.perf_counter() - wall
    run.sim_s += backend.clock.now() - sim


def _action_phases(backend, grasp: TcpPose, action: Action):
    """The motions of an action in order: (phase key, maker); the key names what two actions share."""
    durations = dict(zip(primitives.ACTION_PHASES, nominal_phase_durations_s(action)))
    angles = {"lift": 0.0, "helix": action.helix_angle_rad, "spin": action.spin_angle_rad}
    return [
        ((phase, angles[phase], durations[phase]), lambda make=make: make(backend.arm.tcp_pose()))
        for phase, make in primitives.action_phases(grasp, action, HELIX)
    ]


def _place(backend, stop_when_settled: bool, load_trace: list | None = None) -> tuple[tuple[bool, str] | None, float]:
    """Run the place motion under a `PlaceWatch`: (its verdict or None, share of the place run by then).
    Stopped at the verdict if asked; else it runs on, and its end delivers (the referee judges). With a
    `load_trace` list, every poll appends [share of the place run, wrist load N, gripper x m, y m] to it."""
    backend.arm.start_motion(primitives.place(backend.arm.tcp_pose(), PICK))
    watch = PlaceWatch()
    verdict, fraction = None, 1.0
    while True:
        # judged only after a step of the motion: a harness hanging still through the hold may have fallen
        # asleep, and the contacts of sleeping bodies are not computed
        backend.clock.sleep(POLL_S)
        progress = backend.arm.poll_motion()
        if progress.state is not MotionState.RUNNING:
            return verdict, fraction
        if load_trace is not None:
            tcp = backend.arm.tcp_pose()
            load_trace.append(
                [
                    round(progress.fraction, 3),
                    round(backend.wrist.read(0.2).force_magnitude_n, 3),
                    round(tcp.x_m, 4),
                    round(tcp.y_m, 4),
                ]
            )
        if verdict is None and (verdict := watch.update(backend.world)) is not None:
            fraction = progress.fraction
            if stop_when_settled:
                backend.arm.stop()
                return verdict, fraction


def _finish(backend, run: _Run, judge: str, measure: bool, trace_place: bool = False) -> dict:
    """Hold, then place and judge (see the module docstring); with `trace_place` the record keeps the wrist
    load through the place (`place_load`, see `_place`)."""
    wall = time.perf_counter()
    action_end_s = backend.clock.now()
    backend.clock.sleep(HOLD_S)
    hold_n = float(backend.wrist.read(0.2).force_magnitude_n)
    record = {
        "action": run.name,
        "hold_n": hold_n,
        "action_sim_s": run.sim_s,
        "action_wall_s": run.wall_s,
        "judge": judge,
    }
    place_start_s = backend.clock.now()
    trace = [] if trace_place else None
    verdict, fraction = _place(backend, stop_when_settled=judge == "settled", load_trace=trace)
    if trace_place:
        record["place_load"] = trace
    record["slipped_in"] = _slip_phase(backend.world.attempt, action_end_s - run.sim_s, action_end_s, place_start_s)
    if judge == "settled" and verdict is not None:
        success, outcome = verdict
        record.update(
            {
                "success": success,
                "outcome": outcome,
                "placed": None,
                "settled_at": round(fraction, 3),
                "peak_n": backend.world.attempt.peak_pull_n,
            }
        )
    else:
        backend.gripper.open()
        attempt = backend.referee.last_attempt()
        placed = backend.referee.last_placed_count()
        record.update(
            {
                "success": placed == 1 and attempt.outcome == "single",
                "placed": placed,
                "outcome": attempt.outcome,
                "peak_n": attempt.peak_pull_n,
                "settled_at": None,
            }
        )
        if measure:
            record["settled_success"] = record["success"] if verdict is None else verdict[0]
            record["settled_outcome"] = record["outcome"] if verdict is None else verdict[1]
            record["settled_at"] = None if verdict is None else round(fraction, 3)
    record["judge_wall_s"] = time.perf_counter() - wall
    return record


def _slip_phase(attempt, action_start_s: float, action_end_s: float, place_start_s: float) -> str | None:
    """The phase the grip slipped in, by the slip's time (None if it held). The lift is the first
    DIRECT_LIFT.paper_duration_s of every action; the hold lies between the action's end and the place."""
    if attempt is None or attempt.slipped_s is None:
        return None
    t = attempt.slipped_s
    if t <= action_start_s + DIRECT_LIFT.paper_duration_s:
        return "lift"
    if t <= action_end_s:
        return "helix or spin"
    return "hold" if t <= place_start_s else "place"


def run_action(
    backend, grasp: TcpPose, name: str, judge: str = "place", measure: bool = False, trace_place: bool = False
) -> dict:
    """One action from the current state (the gripper closed on one harness), judged as `judge` says.

    The record: action, success, outcome, placed (None when settled early), settled_at (share of the place
    run when it settled, None if it never did), slipped_in (lift, helix or spin, hold, place; None if the
    grip held), hold_n, peak_n, action_sim_s, action_wall_s, judge_wall_s;
    with `measure` (judge "place") also settled_success / settled_outcome from the same run; with
    `trace_place` the wrist load through the place (`place_load`)."""
    _check_judge(judge, measure)
    run = _Run(name)
    for _, maker in _action_phases(backend, grasp, action_by_name(name)):
        _timed(backend, run, maker)
    return _finish(backend, run, judge, measure, trace_place)


def _check_judge(judge: str, measure: bool) -> None:
    if judge not in JUDGES:
        raise ValueError(f"judge must be one of {', '.join(JUDGES)}, got {judge!r}")
    if measure and judge != "place":
        raise ValueError("measuring the settled judgement needs the full place (judge 'place')")


# an action that never ran to its judgement: the physics blew up, or the arm refused a motion of it (a waypoint
# outside the sim arm's reach box, or one the NEXTAGE planner finds no path to with `trajectory_source = "nextage"`)
UNJUDGED_OUTCOMES = ("diverged", "unreachable")


def unjudged_record(name: str, error: Exception) -> dict:
    outcome = "unreachable" if isinstance(error, Unreachable) else "diverged"
    return {
        "action": name,
        "success": False,
        "placed": 0,
        "outcome": outcome,
        "peak_n": float("nan"),
        "error": str(error),
    }


def run_actions(
    backend,
    grasp: TcpPose,
    names=None,
    judge: str = "place",
    share_prefixes: bool = True,
    measure: bool = False,
    trace_place: bool = False,
) -> list[dict]:
    """Every action in `names` (default: all of Table I) from the current state (the gripper closed on one
    harness), one record each in the order of `names`. A diverged physics state or a motion the arm cannot
    plan fails that action only (outcome "diverged" or "unreachable"). With `share_prefixes` the common phases
    run once (see the module docstring)."""
    _check_judge(judge, measure)
    names = list(names or [a.name for a in ACTIONS])
    saved = backend.snapshot()
    records: dict[str, dict] = {}
    if not share_prefixes:
        for name in names:
            backend.restore(saved)
            try:
                records[name] = run_action(backend, grasp, name, judge, measure, trace_place)
            except HalError as error:
                records[name] = unjudged_record(name, error)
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
                reached[keys[: k + 1]] = (backend.snapshot(), run.wall_s, run.sim_s)
            records[name] = _finish(backend, run, judge, measure, trace_place)
        except HalError as error:
            records[name] = unjudged_record(name, error)
    return [records[n] for n in names]


def wear_in(backend, max_picks: int, seed: int, actions) -> list[dict]:
    """0..`max_picks` picks (the number drawn from `seed`) run on a fresh pile, so that it becomes one a working
    cell meets after some picks of a run (lifted, dragged, fallen back): each an action drawn from `actions` at
    the best FGE grasp that holds one harness, placed in full (the referee parks what it delivered); then the bin
    comes to rest. Returns each pick's action, outcome and count delivered; stops early where no grasp holds one
    harness."""
    rng = np.random.default_rng([seed, 31])
    done = []
    for _ in range(int(rng.integers(0, max_picks + 1))):
        name = str(rng.choice(actions))
        pose = grasp_pile(backend, actions=(name,))
        if pose is None:
            break
        record = run_action(backend, pose, name, judge="place")
        done.append({"action": name, "outcome": record["outcome"], "placed": record["placed"]})
    backend.world.come_to_rest()
    return done


def full_label(records: list[dict]) -> str | None:
    """The cheapest action that succeeded (lowest complexity), or None when none did."""
    wins = [action_by_name(r["action"]) for r in records if r["success"]]
    return min(wins, key=lambda a: a.complexity).name if wins else None
