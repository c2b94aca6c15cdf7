"""`cell datagen`: fully labelled simulated ASP data into a data set folder (created, or continued)."""

from __future__ import annotations

import contextlib
import dataclasses
import signal
import sys

from cell.cli.exit_codes import EXIT_OK, EXIT_USAGE
from cell.datagen.protocol import DEFAULT_JUDGE, DEFAULT_OBJECTS, DEFAULT_SEED, DEFAULT_WEAR_IN_ACTIONS, JobSpec
from cell.datagen.run import run_datagen
from cell.progress import command_progress
from core.actions import ACTION_NAMES
from hal.sim.config import HARNESS_KINDS


def add_parser(commands) -> None:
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
    p.set_defaults(handler=handle)


def handle(args) -> int:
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
        with _stop_on_sigterm(), command_progress("scene") as progress:
            summary = run_datagen(job, args.out, workers=args.workers, ray_address=args.ray_address, progress=progress)
    except (ValueError, RuntimeError) as bad:
        print(f"datagen: {bad}", file=sys.stderr)
        return EXIT_USAGE
    print("\n".join(summary.lines()))
    return EXIT_OK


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
