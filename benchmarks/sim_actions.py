"""The paper's data collection (Table I) on the physics-simulated cell, at small scale.

    .venv/bin/python benchmarks/sim_actions.py [--objects 6 10 12 18] [--trials 2] [--seed 0]
        [--actions dl h hs f fs tf tfs] [--kind training] [--set key=value ...] [--judge settled|place] [--no-rtf]
        [--workers 2] [--out piles.jsonl] [--avoid-grasps-on connector] [--wear-in-picks K] [--trace-place]
    .venv/bin/python benchmarks/sim_actions.py --read piles.jsonl [...]

For every object count and trial: a fresh settled pile, one depth capture, the best FGE grasp (the next
one where the fingers close on nothing), approach, descend and close once, then a saved physics state;
every action of Table I starts from that same state (same pile, same grasp): lift, helix, spin, a 0.5 s
hold, place (phases two actions share run once, from a bit-identical snapshot). A success is a place
that delivered exactly one harness: by default judged as soon as it is settled (`cell.sim_protocol`, as the
data generator does), with `--judge place` by the referee's count at the end of the place. Prints what
the grasps held (connector, clip or cable), each action's success rate beside Table I (of 80 real
attempts) and its failures (the phase its grip slipped in, or the outcome), then the real-time factor of
a `tfs` action at 10 and 20 objects and the settle and capture times. `--set` overrides SimConfig
fields; `--workers` runs piles in parallel processes (same piles, same records); `--out` keeps every
pile's records. `--avoid-grasps-on connector` passes over grasps on an end (a reference only: the paper's
protocol, and the default here, takes the best FGE grasp whatever it holds). `--wear-in-picks K` first runs 0..K
picks (drawn per pile) on each fresh pile, as `cell datagen --wear-in-picks` does (`cell.sim_protocol.wear_in`); the
table still groups piles by the count filled, and `--out` records each pile's picks and the harnesses left.
`--trace-place` keeps the wrist load through every place in `--out` (`benchmarks/force_check_sim.py`).
`--read F.jsonl [...]` runs nothing: it prints the success and failure tables of earlier `--out` files, pooled.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import multiprocessing
import time
import typing
from pathlib import Path

from cell.datagen import DEFAULT_WEAR_IN_ACTIONS
from cell.sim_protocol import (
    BIN,
    CAMERA,
    HAND,
    JUDGES,
    UNJUDGED_OUTCOMES,
    grasp_pile,
    ready_pile,
    run_action,
    run_actions,
    wear_in,
)
from core.actions import ACTIONS
from hal.errors import HalError
from hal.sim import SimConfig, build_sim_backend
from hal.sim.world import HELD_PARTS


def pile_seed(seed: int, n_objects: int, trial: int) -> int:
    """The physics seed of one pile of the protocol (sim_render.py finds the same pile by it)."""
    return seed * 100_003 + n_objects * 1009 + trial


def run_pile(
    config: SimConfig,
    n: int,
    trial: int,
    seed: int,
    actions,
    judge: str = "settled",
    avoid_parts: tuple[str, ...] = (),
    wear_in_picks: int = 0,
    wear_in_actions=DEFAULT_WEAR_IN_ACTIONS,
    trace_place: bool = False,
) -> dict:
    """One pile of the protocol: its settle, best-first grasp and every action's record (or why it was skipped);
    with `wear_in_picks` K, first 0..K picks (drawn) on the fresh pile (`cell.sim_protocol.wear_in`); with
    `trace_place` each record keeps the wrist load through its place (`place_load`)."""
    physics_seed = pile_seed(seed, n, trial)
    pile = {"objects": n, "trial": trial, "pile_seed": physics_seed, "skipped_grasps": [], "records": []}
    try:
        backend = ready_pile(config, n, physics_seed)
        if wear_in_picks:
            pile["wear_in"] = wear_in(backend, wear_in_picks, physics_seed, wear_in_actions)
            pile["objects_left"] = backend.world.objects_in_bin()
    except HalError as error:
        return {**pile, "skipped": f"the pile did not settle or diverged in its wear-in ({error})"}
    grasp = grasp_pile(backend, pile["skipped_grasps"], avoid_parts, tuple(actions))
    if grasp is None:
        return {**pile, "skipped": "no grasp held one harness"}
    pile["grasp_on"] = backend.world.held_part()
    # a diverged physics state fails that action only, said so
    pile["records"] = run_actions(backend, grasp, actions, judge=judge, trace_place=trace_place)
    return pile


def _pile_task(args) -> dict:  # module level, for the process pool
    return run_pile(*args)


def collect(
    config: SimConfig,
    counts,
    trials: int,
    seed: int,
    actions,
    verbose: bool,
    judge: str = "settled",
    workers: int = 1,
    out: Path | None = None,
    avoid_parts: tuple[str, ...] = (),
    wear_in_picks: int = 0,
    wear_in_actions=DEFAULT_WEAR_IN_ACTIONS,
    trace_place: bool = False,
) -> dict:
    jobs = [
        (config, n, trial, seed, actions, judge, avoid_parts, wear_in_picks, tuple(wear_in_actions), trace_place)
        for n in counts
        for trial in range(trials)
    ]
    if workers > 1:
        # spawn: each worker starts clean (no copied MuJoCo state); piles come back in order
        pool = multiprocessing.get_context("spawn").Pool(min(workers, len(jobs)))
        piles = pool.imap(_pile_task, jobs)
    else:
        pool, piles = None, map(_pile_task, jobs)
    results = {n: {a: [] for a in actions} for n in counts}
    skipped: list[str] = []
    unjudged: list[str] = []  # actions the physics blew up in or the arm could not plan: out of the rates
    grasped_parts: list[str] = []
    with open(out, "a") if out else contextlib.nullcontext() as log:
        for pile in piles:
            n, trial = pile["objects"], pile["trial"]
            skipped += pile["skipped_grasps"]
            if log:
                log.write(json.dumps({**pile, "config": dataclasses.asdict(config)}) + "\n")
                log.flush()
            if "skipped" in pile:
                print(f"  {n} objects, trial {trial}: {pile['skipped']}, skipped", flush=True)
                continue
            grasped_parts.append(pile["grasp_on"])
            line = []
            for outcome in pile["records"]:
                name = outcome["action"]
                if outcome["outcome"] in UNJUDGED_OUTCOMES:
                    unjudged.append(f"{n} objects, trial {trial}, {name}: {outcome['outcome']}: {outcome['error']}")
                else:
                    results[n][name].append(outcome)
                line.append(f"{name}:{'ok' if outcome['success'] else outcome['outcome']}({outcome['peak_n']:.1f}N)")
            if verbose:
                print(f"  {n} objects, trial {trial}: " + " ".join(line), flush=True)
    if pool is not None:
        pool.close()
        pool.join()
    avoided = "".join(f", {skipped.count(p)} held a {p}" for p in avoid_parts)
    print(
        f"grasps passed over: {skipped.count('empty')} closed on nothing, {skipped.count('double')} on two "
        f"harnesses at once, {skipped.count('unreachable')} out of the arm's reach{avoided}; physics diverged or "
        f"the arm could not plan in {len(unjudged)} action(s), left out of the rates"
    )
    for line in unjudged:
        print("  not judged:", line)
    print("grasps held on: " + ", ".join(f"{p} {grasped_parts.count(p)}" for p in HELD_PARTS))
    return results


def read_results(paths) -> tuple[dict, list[str]]:
    """The results (objects -> action -> judged records) and the actions of earlier `--out` files, pooled."""
    piles = [json.loads(line) for path in paths for line in Path(path).read_text().splitlines() if line.strip()]
    found = {r["action"] for pile in piles for r in pile.get("records", [])}
    actions = [a.name for a in ACTIONS if a.name in found]
    results = {n: {a: [] for a in actions} for n in sorted({pile["objects"] for pile in piles})}
    for pile in piles:
        for record in pile.get("records", []):
            if record["outcome"] not in UNJUDGED_OUTCOMES:
                results[pile["objects"]][record["action"]].append(record)
    return results, actions


def format_table(results: dict, actions) -> str:
    header = f"{'objects':>8} " + " ".join(f"{a:>6}" for a in actions) + "  trials"
    lines = [header]
    totals = {a: [0, 0] for a in actions}
    for n, per_action in results.items():
        cells, trials = [], 0
        for a in actions:
            outcomes = per_action[a]
            wins = sum(o["success"] for o in outcomes)
            totals[a][0] += wins
            totals[a][1] += len(outcomes)
            trials = max(trials, len(outcomes))
            cells.append(f"{wins:>3}/{len(outcomes):<2}")
        lines.append(f"{n:>8} " + " ".join(cells) + f"  {trials}")
    lines.append(f"{'all':>8} " + " ".join(f"{100 * w / max(t, 1):5.0f}%" for w, t in totals.values()))
    paper = {a.name: a.paper_successes_of_80 for a in ACTIONS}
    lines.append(f"{'paper':>8} " + " ".join(f"{100 * paper[a] / 80:5.0f}%" for a in actions) + "  (of 80, Table I)")
    return "\n".join(lines)


SLIP_PHASES = ("lift", "helix or spin", "hold", "place")  # a record's slipped_in
FAILURE_KINDS = SLIP_PHASES + ("multiple", "dragged", "other")


def failure_kind(record: dict) -> str:
    """Why an action failed: the phase its grip slipped in, else its outcome."""
    if record.get("slipped_in"):
        return record["slipped_in"]
    return record["outcome"] if record["outcome"] in FAILURE_KINDS else "other"


def format_failures(results: dict, actions) -> str:
    """Failures of each action over all piles: slips by the phase they happened in, then the other outcomes."""
    lines = [f"{'failed':>18} " + " ".join(f"{a:>5}" for a in actions)]
    for kind in FAILURE_KINDS:
        counts = [
            sum(failure_kind(o) == kind for per_action in results.values() for o in per_action[a] if not o["success"])
            for a in actions
        ]
        label = f"slip {kind}" if kind in SLIP_PHASES else kind
        lines.append(f"{label:>18} " + " ".join(f"{c:>5}" for c in counts))
    return "\n".join(lines)


def real_time_factor(config: SimConfig, n_objects: int, seed: int) -> str:
    """Wall and simulated time of the bin's settling, one capture and one `tfs` action."""
    wall = time.perf_counter()
    backend = build_sim_backend(config, CAMERA, BIN, HAND, n_objects, seed)
    settle_wall = time.perf_counter() - wall
    backend.connect()
    backend.wrist.set_bias()
    wall = time.perf_counter()
    backend.camera.render_clean()
    capture_wall = time.perf_counter() - wall
    grasp = grasp_pile(backend, actions=("tfs",))
    if grasp is None:
        return f"{n_objects} objects: no grasp held"
    outcome = run_action(backend, grasp, "tfs")
    return (
        f"{n_objects} objects: settle {backend.world.settle_time_s:.2f} s sim in {settle_wall:.2f} s wall "
        f"(with build); ray-cast depth {capture_wall * 1000:.0f} ms; tfs action {outcome['action_sim_s']:.1f} s "
        f"sim in {outcome['action_wall_s']:.1f} s wall: real-time factor "
        f"{outcome['action_sim_s'] / outcome['action_wall_s']:.2f}"
    )


def parse_overrides(pairs: list[str]) -> dict:
    hints = typing.get_type_hints(SimConfig)
    changes = {}
    for pair in pairs:
        key, _, value = pair.partition("=")
        if key not in hints:
            raise SystemExit(f"--set {pair}: SimConfig has no field {key!r}")
        hint = hints[key]
        if hint is bool:
            changes[key] = value.lower() in ("1", "true", "yes")
        elif typing.get_origin(hint) is tuple:
            changes[key] = tuple(float(v) for v in value.split(","))
        else:
            changes[key] = hint(value)
    return changes


def add_avoid_grasps_argument(parser: argparse.ArgumentParser) -> None:
    """--avoid-grasps-on, shared with sim_render.py so that it finds the same grasp."""
    parser.add_argument(
        "--avoid-grasps-on",
        nargs="+",
        default=[],
        choices=HELD_PARTS,
        help="pass over FGE grasps that hold this part (a sim-only reference: the protocol "
        "takes the best grasp whatever it holds)",
    )


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, nargs="+", default=[6, 10, 12, 18])
    parser.add_argument("--trials", type=int, default=2, help="piles per object count")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--actions", nargs="+", default=[a.name for a in ACTIONS])
    parser.add_argument("--kind", default="training", help="harness kind: training, short, long")
    parser.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE", help="SimConfig overrides")
    parser.add_argument("--no-rtf", action="store_true", help="skip the real-time factor runs")
    parser.add_argument("--quiet", action="store_true", help="no per-trial lines")
    parser.add_argument("--workers", type=int, default=1, help="piles computed in parallel processes")
    parser.add_argument("--out", type=Path, help="append every pile's records to this JSON-lines file")
    parser.add_argument(
        "--judge",
        choices=JUDGES,
        default="settled",
        help="settled: stop each place once its outcome is settled (the data generator's); "
        "place: run every place to its end and count what was delivered",
    )
    add_avoid_grasps_argument(parser)
    parser.add_argument(
        "--wear-in-picks",
        type=int,
        default=0,
        metavar="K",
        help="first run 0..K picks (drawn per pile) on each fresh pile, as `cell datagen` does",
    )
    parser.add_argument(
        "--wear-in-actions", nargs="+", default=list(DEFAULT_WEAR_IN_ACTIONS), choices=[a.name for a in ACTIONS]
    )
    parser.add_argument(
        "--trace-place",
        action="store_true",
        help="keep the wrist load through every place in --out (benchmarks/force_check_sim.py "
        "scores a force check made on the way)",
    )
    parser.add_argument("--read", type=Path, nargs="+", help="print the tables of earlier --out files, pooled")
    args = parser.parse_args(argv)
    if args.read:
        results, actions = read_results(args.read)
        print(format_table(results, actions))
        print(format_failures(results, actions))
        return
    if args.wear_in_picks < 0:
        parser.error(f"--wear-in-picks must be >= 0, got {args.wear_in_picks}")
    config = dataclasses.replace(SimConfig(harness_kind=args.kind), **parse_overrides(args.set))
    started = time.perf_counter()
    results = collect(
        config,
        args.objects,
        args.trials,
        args.seed,
        args.actions,
        not args.quiet,
        args.judge,
        args.workers,
        args.out,
        tuple(args.avoid_grasps_on),
        args.wear_in_picks,
        args.wear_in_actions,
        args.trace_place,
    )
    print(format_table(results, args.actions))
    print(format_failures(results, args.actions))
    if not args.no_rtf:
        for n in (10, 20):
            print(real_time_factor(config, n, args.seed + 7))
    print(f"({time.perf_counter() - started:.0f} s wall, {args.workers} worker(s); the real-time factors on one core)")


if __name__ == "__main__":
    main()
